"""Contour Teach web layer: FastAPI app, session manager, viser viewer (imports sim, never the reverse)."""
