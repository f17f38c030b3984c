"""Workpieces: the built-in contours and users' meshes, placed on the table, with their ground truth."""
