"""Stored programs and parts: the database, path documents and the files users download."""
