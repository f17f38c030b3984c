"""Put a mesh on the table: turned about +Z, lowest point on the table, footprint centred on a point (mm, deg)."""

from __future__ import annotations

import math

import numpy as np
import trimesh


def place_on_table(mesh: trimesh.Trimesh, x_mm: float, y_mm: float, yaw_deg: float) -> trimesh.Trimesh:
    """A copy rotated by `yaw_deg` about +Z, lowest point on the table (z = 0), X-Y bbox centre at (x_mm, y_mm)."""
    placed = mesh.copy()
    yaw = math.radians(float(yaw_deg))
    c, s = math.cos(yaw), math.sin(yaw)
    rot = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    v = np.asarray(placed.vertices, dtype=np.float64) @ rot.T
    lo, hi = v.min(axis=0), v.max(axis=0)
    v += np.array([x_mm - (lo[0] + hi[0]) / 2.0, y_mm - (lo[1] + hi[1]) / 2.0, -lo[2]])
    placed.vertices = v
    return placed
