"""HTTP API: one router per resource, mounted under /api."""
