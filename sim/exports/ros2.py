"""A taught path as a ROS 2 trajectory_msgs/msg/JointTrajectory in YAML: SI units, joint names of the URDF, playback timing.

positions [rad, rad, m, rad] are the knots' joints (IK, in the taught elbow, for knots that carry
none); time_from_start is when the playback engine (joint mode, cubic segments at `speed_pct`)
would reach each knot, starting at home and approaching APPRO_MM above the first knot, as
sim/playback.py does, without the settling at each knot. `ros2 topic pub` or a FollowJointTrajectory
client takes the message as it is; frame_id is the URDF's base_link.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from sim.config import COBRA_S600, ToolConfig
from sim.kinematics import ik
from sim.motion import move_duration_s
from sim.path import Knot, knots_of
from sim.playback import APPRO_MM
from sim.robot import HOME_Q, JOINTS, joints_from_qpos, qpos_from_joints

FILE_EXTENSION = "yaml"
FRAME_ID = "base_link"


def knot_joints(doc: dict[str, Any]) -> list[np.ndarray]:
    """Every knot's joints [deg, deg, mm, deg]: as recorded, else by IK near the previous knot's."""
    tool_mm = float(((doc.get("params") or {}).get("tool") or {}).get("length_mm", ToolConfig().length_mm))
    q = np.array(HOME_Q, dtype=float)
    out = []
    for k in knots_of(doc):
        if k.joints is not None:  # Knot.from_dict has checked it holds four numbers
            q = np.array(k.joints, dtype=float)
        else:
            q = ik(np.array([k.x_mm, k.y_mm, k.z_mm + tool_mm, k.yaw_deg]), q, COBRA_S600)
        out.append(q)
    return out


def playback_times_s(doc: dict[str, Any], joints: list[np.ndarray], speed_pct: float = 100.0) -> list[float]:
    """When joint-mode playback reaches each knot [s] (cubic segments; settling left out)."""
    frac = float(speed_pct) / 100.0
    tool_mm = float(((doc.get("params") or {}).get("tool") or {}).get("length_mm", ToolConfig().length_mm))
    k0 = Knot.from_dict(doc["knots"][0], "knots[0]")
    above = ik(np.array([k0.x_mm, k0.y_mm, k0.z_mm + tool_mm + APPRO_MM, k0.yaw_deg]),
               np.array(HOME_Q, dtype=float), COBRA_S600)
    t = move_duration_s(qpos_from_joints(above) - qpos_from_joints(np.array(HOME_Q)), profile="cubic", speed_frac=frac)
    previous = above
    times = []
    for q in joints:
        t += move_duration_s(qpos_from_joints(q) - qpos_from_joints(previous), profile="cubic", speed_frac=frac)
        times.append(t)
        previous = q
    return times


def _stamp(t: float) -> str:
    ns_total = int(round(t * 1e9))
    return f"{{sec: {ns_total // 1_000_000_000}, nanosec: {ns_total % 1_000_000_000}}}"


def to_joint_trajectory(doc: dict[str, Any], speed_pct: float = 100.0, comment: str = "") -> str:
    """The YAML text of one JointTrajectory message (see the module docstring)."""
    joints = knot_joints(doc)
    times = playback_times_s(doc, joints, speed_pct)
    lines = ["# trajectory_msgs/msg/JointTrajectory, written by Contour Teach",
             f"# {len(joints)} points; SI units: positions [rad, rad, m, rad], time_from_start from playback "
             f"timing (joint mode, cubic segments, SPEED {speed_pct:g} %)"]
    if comment:
        lines.append("# " + "".join(c if c.isprintable() else "_" for c in comment))
    lines += ["header:", "  stamp: {sec: 0, nanosec: 0}", f"  frame_id: {FRAME_ID}",
              f"joint_names: [{', '.join(JOINTS)}]", "points:"]
    for q, t in zip(joints, times):
        si = qpos_from_joints(q)
        lines += [f"  - positions: [{', '.join(f'{v + 0.0:.9g}' for v in si)}]",
                  "    velocities: []", "    accelerations: []", "    effort: []",
                  f"    time_from_start: {_stamp(t)}"]
    return "\n".join(lines) + "\n"


def joints_of_points(points: list[dict[str, Any]]) -> list[np.ndarray]:
    """Back from a parsed message's points to joints [deg, deg, mm, deg] (for checking a file)."""
    return [joints_from_qpos(np.array(p["positions"], dtype=float)) for p in points]


def seconds(stamp: dict[str, Any]) -> float:
    return float(stamp["sec"]) + float(stamp["nanosec"]) * 1e-9


