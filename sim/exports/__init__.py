"""Taught paths written for other programs and controllers (JSON, CSV, V+)."""
