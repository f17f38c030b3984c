"""The true contour under a teaching line, sampled for the viewer and the page's plots (mm, deg)."""

from __future__ import annotations

import math
from typing import Any

import numpy as np


def line_of(engine: Any, config: Any, workpiece: Any) -> tuple[tuple[float, float], float]:
    """Start [mm] and yaw [deg] of the line: the engine's once it exists, else the config's or the part's."""
    if engine is not None:
        return (float(engine.start_xy[0]), float(engine.start_xy[1])), float(engine.yaw_deg)
    path = config.path
    start = path.start_mm if path.start_mm is not None else workpiece.contour_start_mm
    yaw = path.yaw_deg if path.yaw_deg is not None else workpiece.yaw_deg
    return (float(start[0]), float(start[1])), float(yaw)


def true_contour_mm(workpiece: Any, start_mm: Any, yaw_deg: float, length_mm: float, n: int = 241) -> np.ndarray:
    """(n, 4) rows of s, x, y, z [mm]: distance along the line and the real surface (height_mm) under it."""
    s = np.linspace(0.0, float(length_mm), n)
    yaw = math.radians(float(yaw_deg))
    x = float(start_mm[0]) + s * math.cos(yaw)
    y = float(start_mm[1]) + s * math.sin(yaw)
    z = np.asarray(workpiece.height_mm(x, y), dtype=float).reshape(-1)
    rows = np.stack([s, x, y, z], axis=1)
    return rows[np.isfinite(rows).all(axis=1)]
