"""HTTP routers, one per resource, mounted under /api."""
