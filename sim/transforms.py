"""Drive transforms (Eq. 9-13): D(i+1), the composition P(i+1) = P(i) D(i+1), and T4 for inverse kinematics.

Frames. C_workobject places the path frame in the robot base frame: origin at the contour start
(x, y on the table, z = 0), x along the direction of travel (yaw theta about Z). P(i) is the TCP
pose in that frame. For a SCARA the drive transform reduces to one rotation about Z and one
translation (paper, Eq. 11): D = Rz(dtheta) * Trans(forward, 0, up) expressed in P(i)'s own frame.
On a straight line dtheta = 0, and in the base frame the step is dx = forward cos(theta),
dy = forward sin(theta), dz = up. toolT is the flange -> TCP transform; T4 = C P D toolT^-1 is the
flange pose handed to IK. All lengths in mm, angles in degrees.
"""

from __future__ import annotations

import math

import numpy as np


def rot_z(deg: float) -> np.ndarray:
    c, s = math.cos(math.radians(deg)), math.sin(math.radians(deg))
    m = np.eye(4)
    m[:2, :2] = [[c, -s], [s, c]]
    return m


def trans(x: float, y: float, z: float) -> np.ndarray:
    m = np.eye(4)
    m[:3, 3] = (x, y, z)
    return m


def drive_transform(forward_mm: float, up_mm: float, dtheta_deg: float = 0.0) -> np.ndarray:
    """D(i+1) of Eq. 11 for a SCARA: turn dtheta about Z, then move forward along the tool x and up."""
    return rot_z(dtheta_deg) @ trans(forward_mm, 0.0, up_mm)


def travel_drive(bearing_deg: float, forward_mm: float, up_mm: float, turn_deg: float = 0.0) -> np.ndarray:
    """D(i+1) for a tool turned bearing_deg about the TCP from the direction of travel: move forward along
    the line (not the tool's x) and up, then turn by turn_deg. P Rz(-b) Trans Rz(b + turn) keeps the TCP on
    the line whatever the bearing; with bearing and turn 0 it is exactly drive_transform(forward, up)."""
    return rot_z(-bearing_deg) @ trans(forward_mm, 0.0, up_mm) @ rot_z(bearing_deg + turn_deg)


def workobject_frame(start_xy_mm: tuple[float, float], yaw_deg: float) -> np.ndarray:
    """C_workobject: the path frame in the base frame."""
    return trans(start_xy_mm[0], start_xy_mm[1], 0.0) @ rot_z(yaw_deg)


def tool_transform(tool_length_mm: float) -> np.ndarray:
    """toolT: flange -> TCP (the TCP is sensor 1's face, straight below the J4 axis)."""
    return trans(0.0, 0.0, -tool_length_mm)


def tcp_of_flange(flange_pose: np.ndarray, tool_t: np.ndarray) -> np.ndarray:
    """The TCP pose [x_mm, y_mm, z_mm, yaw_deg] of a flange pose: toolT applied (Eq. 9), the yaw kept unwrapped."""
    m = trans(*flange_pose[:3]) @ rot_z(flange_pose[3]) @ tool_t
    return np.array([m[0, 3], m[1, 3], m[2, 3], flange_pose[3] + math.degrees(math.atan2(tool_t[1, 0], tool_t[0, 0]))])


def flange_of_tcp(tcp_pose: np.ndarray, tool_t: np.ndarray) -> np.ndarray:
    """The flange pose that puts the TCP at tcp_pose (the inverse of tcp_of_flange)."""
    return tcp_of_flange(tcp_pose, np.linalg.inv(tool_t))


def compose(p_i: np.ndarray, d_next: np.ndarray) -> np.ndarray:
    """Eq. 10: P(i+1) = P(i) D(i+1)."""
    return p_i @ d_next


def t4(c_wo: np.ndarray, p_i: np.ndarray, d_next: np.ndarray, tool_t: np.ndarray) -> np.ndarray:
    """Eq. 9: T4(i+1) = C_workobject P(i) D(i+1) toolT^-1, the flange pose for IK."""
    return c_wo @ p_i @ d_next @ np.linalg.inv(tool_t)


def pose_of(m: np.ndarray) -> np.ndarray:
    """[x_mm, y_mm, z_mm, yaw_deg] of a homogeneous transform whose rotation is about Z."""
    return np.array([m[0, 3], m[1, 3], m[2, 3], math.degrees(math.atan2(m[1, 0], m[0, 0]))])
