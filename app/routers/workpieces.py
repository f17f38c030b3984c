"""Workpieces resource: the built-in parts a session can teach on (bounds in mm)."""

from __future__ import annotations

from typing import Any

from fastapi import APIRouter, Request

router = APIRouter(prefix="/workpieces", tags=["workpieces"])


def _bounds_mm(workpiece: Any) -> list[list[float]]:
    """[[xmin, ymin, zmin], [xmax, ymax, zmax]] in mm, as plain floats for JSON."""
    return [[float(v) for v in row] for row in workpiece.bounds_mm]


@router.get("")
def list_workpieces(request: Request) -> list[dict[str, Any]]:
    return [
        {
            "id": wp.id,
            "name": wp.name,
            "bounds_mm": _bounds_mm(wp),
            # The default teaching line, so a form can show what an empty start/yaw/length means.
            "contour_start_mm": [float(v) for v in wp.contour_start_mm],
            "yaw_deg": float(wp.yaw_deg),
            "length_mm": float(wp.length_mm),
        }
        for wp in request.app.state.workpieces.values()
    ]
