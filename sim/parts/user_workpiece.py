"""A user's mesh as a Workpiece: placed on the table, ground truth by vertical rays, a default line across it."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from sim.config import Placement
from sim.errors import MeshFormatUnsupported
from sim.parts.mesh_formats import FILE_TYPES
from sim.parts.mesh_loading import LoadedMesh, load_user_mesh
from sim.parts.mesh_placement import place_on_table
from sim.parts.rays import VerticalRays
from sim.parts.reach import check_reach
from sim.parts.workpieces import Workpiece


def workpiece_from_mesh(loaded: LoadedMesh, placement: Placement, *, workpiece_id: str, name: str) -> Workpiece:
    """Place a validated mesh on the table; PartOutOfReach when the placed part is out of reach.

    The true height w(x, y) is the highest hit of a vertical ray on the placed mesh; where the ray
    misses the part the sensors see the table, so the truth there is 0."""
    placed = place_on_table(loaded.mesh, placement.x_mm, placement.y_mm, placement.yaw_deg)
    check_reach(placed.bounds)
    rays = VerticalRays(placed)

    def height_fn(x, y):
        x, y = np.broadcast_arrays(np.asarray(x, dtype=float), np.asarray(y, dtype=float))
        z = rays.heights_mm(np.column_stack([x.ravel(), y.ravel()])).reshape(x.shape)
        z = np.where(np.isnan(z), 0.0, z)
        return z if z.shape else float(z)

    lo, hi = placed.bounds
    # Default line: along X through the footprint's centre, from edge to edge.
    yc = float((lo[1] + hi[1]) / 2.0)
    return Workpiece(id=workpiece_id, name=name, mesh=placed, placement=placement,
                     contour_start_mm=(float(lo[0]), yc), yaw_deg=0.0, length_mm=float(hi[0] - lo[0]),
                     height_fn=height_fn, kind="upload")


def workpiece_from_file(path: Path, *, units: str = "mm", placement: Placement = Placement()) -> Workpiece:
    """A local mesh file (the CLI's --workpiece path/to/part.stl); the type comes from the extension."""
    file_type = path.suffix.lower().lstrip(".")
    if file_type not in FILE_TYPES:
        raise MeshFormatUnsupported(f"{path.name}: unknown mesh type {path.suffix!r}; use one of "
                                    f"{', '.join('.' + t for t in FILE_TYPES)}")
    loaded = load_user_mesh(path.read_bytes(), file_type, units=units)
    return workpiece_from_mesh(loaded, placement, workpiece_id=loaded.sha256[:12], name=path.stem)
