"""Does a placed part fit the arm: its footprint within reach, its top low enough for the tool; if not, by how much and what to change."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from sim.config import COBRA_S600, PLACEMENT_RADIUS_MM, RobotConfig, ToolConfig

# The arm cannot reach closer to its base than this [mm]: J2's +-150 deg folds link 2 back to
# 162.6 mm from J1 on the s600; 165 keeps a margin for the sensors' offset.
R_MIN_MM = 165.0
# A suggested placement keeps this much inside the limits it was computed for [mm].
_ADVICE_MARGIN_MM = 1.0


def reach_mm(robot: RobotConfig = COBRA_S600) -> float:
    """The arm's outer reach about its base [mm]: both links stretched."""
    return robot.link1_mm + robot.link2_mm


def tcp_top_mm(robot: RobotConfig = COBRA_S600, tool: ToolConfig = ToolConfig()) -> float:
    """The highest the TCP (sensor 1's face) gets above the table [mm]: quill fully up, minus the tool."""
    return robot.flange_top_z_mm - tool.length_mm


def highest_surface_mm(robot: RobotConfig = COBRA_S600, tool: ToolConfig = ToolConfig()) -> float:
    """The highest surface the tool can still feel [mm]: sensor 1 switches SR below its face."""
    return tcp_top_mm(robot, tool) - tool.sr_mm


def height_problem(height_mm: float, *, flat_height_mm: float | None = None, robot: RobotConfig = COBRA_S600,
                   tool: ToolConfig = ToolConfig()) -> str | None:
    """A warning when a part `height_mm` tall is over what the tool can feel, else None.

    flat_height_mm: the part's height laid on its largest side, named in the advice when it is lower.
    """
    limit = highest_surface_mm(robot, tool)
    if height_mm <= limit:
        return None
    advice = "turn it so a lower side is up, or teach a shorter part"
    if flat_height_mm is not None and flat_height_mm < height_mm - 1e-6:
        advice = f"lay it flat (up_axis=auto would make it {flat_height_mm:.1f} mm tall)"
        if flat_height_mm > limit:
            advice += ", though that is still too tall"
    return (f"the part is {height_mm:.1f} mm tall, {height_mm - limit:.1f} mm over the {limit:.0f} mm the tool can "
            f"feel: the TCP reaches at most {tcp_top_mm(robot, tool):.0f} mm above the table (quill up) and sensor 1 "
            f"switches {tool.sr_mm:g} mm below it; {advice}")


def _extremes(bounds_mm) -> tuple[float, float]:
    """Farthest and nearest distance [mm] of the X-Y footprint rectangle from the robot base."""
    b = np.asarray(bounds_mm, dtype=np.float64).reshape(2, -1)
    (x0, y0), (x1, y1) = b[0, :2], b[1, :2]
    far = max(math.hypot(x, y) for x in (x0, x1) for y in (y0, y1))
    # nearest point of the rectangle to the base (0 when the base is inside the footprint)
    near = math.hypot(max(x0, 0.0, -x1), max(y0, 0.0, -y1))
    return far, near


@dataclass(frozen=True)
class ReachProblem:
    """Part of the footprint is out of the arm's reach: what is wrong, and a centre that fits (if one does along the same bearing)."""

    message: str
    suggested_xy_mm: tuple[float, float] | None


def reach_problem(bounds_mm, centre_xy_mm=None, *, r_min_mm: float = R_MIN_MM,
                  r_max_mm: float | None = None) -> ReachProblem | None:
    """None when the placed footprint lies in the annulus r_min_mm..r_max_mm about the base.

    Otherwise the distance it is out by, and where to move the centre: along its bearing from the
    base, the nearest centre whose whole footprint is in reach (none when the footprint is too big).
    """
    r_max = reach_mm() if r_max_mm is None else float(r_max_mm)
    far, near = _extremes(bounds_mm)
    if far <= r_max and near >= r_min_mm:
        return None
    b = np.asarray(bounds_mm, dtype=np.float64).reshape(2, -1)[:, :2]
    centre = b.mean(axis=0) if centre_xy_mm is None else np.asarray(centre_xy_mm, dtype=np.float64)
    suggestion = _fitting_centre(b, centre, r_min_mm, r_max)
    if suggestion is None:
        fix = "the footprint is too big for the arm's ring at any distance: turn it (yaw_deg) or teach a smaller part"
    else:
        fix = f"place its centre at x_mm={suggestion[0]:.1f}, y_mm={suggestion[1]:.1f}"
    if far > r_max:
        return ReachProblem(f"part of the footprint is {far:.1f} mm from the robot base, {far - r_max:.1f} mm beyond "
                            f"the arm's reach of {r_max:.0f} mm: move it closer to the base ({fix})", suggestion)
    return ReachProblem(f"part of the footprint comes within {near:.1f} mm of the robot base, {r_min_mm - near:.1f} mm "
                        f"inside the {r_min_mm:.0f} mm the arm cannot reach (J2 limit): move it away from the base ({fix})",
                        suggestion)


def _fitting_centre(b: np.ndarray, centre: np.ndarray, r_min: float, r_max: float) -> tuple[float, float] | None:
    """The centre nearest the given one, on its bearing from the base, whose footprint is all in reach.

    Only centres a Placement accepts (PLACEMENT_RADIUS_MM from the base) are tried."""
    r_c = float(np.hypot(*centre))
    u = centre / r_c if r_c > 1e-9 else np.array([1.0, 0.0])
    half = (b[1] - b[0]) / 2.0
    lo_r, hi_r = r_min + _ADVICE_MARGIN_MM, r_max - _ADVICE_MARGIN_MM

    def extremes(r: float) -> tuple[float, float]:
        c = u * r
        return _extremes(np.array([c - half, c + half]))

    # only centres a Placement accepts; 0.5 mm apart is finer than anyone places a part by hand
    rs = np.arange(PLACEMENT_RADIUS_MM[0], PLACEMENT_RADIUS_MM[1] + 1e-9, 0.5)
    ok = [r for r in rs if extremes(r)[0] <= hi_r and extremes(r)[1] >= lo_r]
    if not ok:
        return None
    r = min(ok, key=lambda v: abs(v - r_c))
    return (float(u[0] * r), float(u[1] * r))
