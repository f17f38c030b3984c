"""The frames exports state poses in: the taught line's work frame and the part's own frame, read from a path document.

Work frame (the V+ program's `part.frame`): origin where the contour starts, on the table (z = 0), x
along the taught line. Part frame (the part-frame CSV): the part's placement, origin at its centre on
the table, x along its length. Both are rotations about Z and a translation in the robot base frame.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from sim.path import Knot
from sim.transforms import rot_z, trans


@dataclass(frozen=True)
class PlanarFrame:
    """A frame on the table: origin (x, y) [mm] in the robot base frame, turned yaw [deg] about Z; `source` says where it came from."""

    x_mm: float
    y_mm: float
    yaw_deg: float
    source: str

    def matrix(self) -> np.ndarray:
        return trans(self.x_mm, self.y_mm, 0.0) @ rot_z(self.yaw_deg)

    def to_local(self, x_mm: float, y_mm: float, z_mm: float, yaw_deg: float) -> tuple[float, float, float, float]:
        """A base-frame pose in this frame."""
        c, s = math.cos(math.radians(self.yaw_deg)), math.sin(math.radians(self.yaw_deg))
        dx, dy = x_mm - self.x_mm, y_mm - self.y_mm
        return c * dx + s * dy, -s * dx + c * dy, z_mm, yaw_deg - self.yaw_deg

    def to_base(self, x_mm: float, y_mm: float, z_mm: float, yaw_deg: float) -> tuple[float, float, float, float]:
        """A pose in this frame, in the robot base frame."""
        c, s = math.cos(math.radians(self.yaw_deg)), math.sin(math.radians(self.yaw_deg))
        return self.x_mm + c * x_mm - s * y_mm, self.y_mm + s * x_mm + c * y_mm, z_mm, yaw_deg + self.yaw_deg


def _pair(v: Any) -> tuple[float, float] | None:
    if isinstance(v, (list, tuple)) and len(v) == 2 and all(isinstance(c, (int, float)) for c in v):
        return float(v[0]), float(v[1])
    return None


def _number(v: Any) -> float | None:
    return float(v) if isinstance(v, (int, float)) and not isinstance(v, bool) else None


def work_frame(doc: dict[str, Any]) -> PlanarFrame:
    """The taught line's frame: the path parameters' start and yaw (resolved when taught), else the
    workpiece's contour start and yaw, else the first knot on the table and the direction to the last."""
    path = ((doc.get("params") or {}).get("path")) or {}
    wp = doc.get("workpiece") or {}
    start = _pair(path.get("start_mm")) or _pair(wp.get("contour_start_mm"))
    yaw = _number(path.get("yaw_deg"))
    if yaw is None:
        yaw = _number(wp.get("yaw_deg"))
    if start is not None and yaw is not None:
        return PlanarFrame(start[0], start[1], yaw, "the taught line (start and direction)")
    knots = doc["knots"]
    first, last = Knot.from_dict(knots[0], "knots[0]"), Knot.from_dict(knots[-1], f"knots[{len(knots) - 1}]")
    if start is None:
        start = (float(first.x_mm), float(first.y_mm))
    if yaw is None:
        dx, dy = float(last.x_mm) - start[0], float(last.y_mm) - start[1]
        yaw = math.degrees(math.atan2(dy, dx)) if math.hypot(dx, dy) > 1e-6 else float(first.yaw_deg)
    return PlanarFrame(start[0], start[1], yaw, "the knots (the document names no taught line)")


def part_frame(doc: dict[str, Any]) -> PlanarFrame:
    """The part's placement (centre on the table, its yaw), else the robot base frame."""
    wp = doc.get("workpiece") or {}
    pl = wp.get("placement") or (doc.get("params") or {}).get("placement") or {}
    x, y, yaw = (_number(pl.get(k)) for k in ("x_mm", "y_mm", "yaw_deg"))
    if x is None or y is None:
        return PlanarFrame(0.0, 0.0, 0.0, "the robot base frame (the document names no part placement)")
    return PlanarFrame(x, y, yaw or 0.0, f"the part {wp.get('id') or '?'}'s placement (centre on the table)")
