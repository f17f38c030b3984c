"""Whether a placed part's footprint lies inside the annulus the arm reaches (the robot configuration's figures)."""

from __future__ import annotations

import math

import numpy as np

from sim.config import COBRA_S600, RobotConfig
from sim.errors import PartOutOfReach


def reach_problem(bounds_mm, robot: RobotConfig = COBRA_S600) -> str | None:
    """A sentence if the X-Y footprint of placed `bounds_mm` leaves robot.inner_reach_mm..robot.reach_mm about the base, else None."""
    b = np.asarray(bounds_mm, dtype=np.float64).reshape(2, -1)
    (x0, y0), (x1, y1) = b[0, :2], b[1, :2]
    far = max(math.hypot(x, y) for x in (x0, x1) for y in (y0, y1))
    # nearest point of the rectangle to the base (0 when the base is inside the footprint)
    near = math.hypot(max(x0, 0.0, -x1), max(y0, 0.0, -y1))
    if far > robot.reach_mm:
        return (
            f"part of the footprint is {far:.1f} mm from the robot base, beyond the arm's reach of {robot.reach_mm:.0f} mm: "
            "move the part closer to the base"
        )
    if near < robot.inner_reach_mm:
        return (
            f"part of the footprint comes within {near:.1f} mm of the robot base, inside the {robot.inner_reach_mm:.1f} mm "
            "the arm cannot reach (J2 limit): move the part away from the base"
        )
    return None


def check_reach(bounds_mm, robot: RobotConfig = COBRA_S600) -> None:
    """PartOutOfReach (saying where and which way to move it) unless the footprint is within reach."""
    problem = reach_problem(bounds_mm, robot)
    if problem is not None:
        raise PartOutOfReach(problem)
