"""Drive transforms (Eq. 9-13): composition against the direct pose."""

import math

import numpy as np

from sim.transforms import compose, drive_transform, pose_of, t4, tool_transform, trans, workobject_frame


def test_composition_equals_direct_pose():
    c = workobject_frame((360.0, 20.0), 30.0)
    p = trans(0.5, 0.0, 75.0)
    steps = [(2.21, -2.21), (2.21, 0.0), (2.21, 2.21), (2.21, 2.21), (2.21, -2.21)]
    for fwd, up in steps:
        p = compose(p, drive_transform(fwd, up))
    s = 0.5 + sum(f for f, _ in steps)
    z = 75.0 + sum(u for _, u in steps)
    yaw = math.radians(30.0)
    direct = np.array([360.0 + s * math.cos(yaw), 20.0 + s * math.sin(yaw), z])
    np.testing.assert_allclose((c @ p)[:3, 3], direct, atol=1e-12)
    # Eq. 11 in the base frame: dx = step cos(theta), dy = step sin(theta)
    d_world = c[:3, :3] @ drive_transform(2.21, 1.0)[:3, 3]
    np.testing.assert_allclose(d_world, [2.21 * math.cos(yaw), 2.21 * math.sin(yaw), 1.0], atol=1e-12)


def test_t4_is_the_flange_above_the_tcp():
    c = workobject_frame((400.0, 0.0), -45.0)
    p = trans(10.0, 0.0, 50.0)
    d = drive_transform(2.0, 1.0)
    tool = tool_transform(120.0)
    flange = t4(c, p, d, tool)
    tcp = c @ compose(p, d)
    np.testing.assert_allclose(flange @ tool, tcp, atol=1e-12)
    assert pose_of(flange)[2] == tcp[2, 3] + 120.0
    assert math.isclose(pose_of(flange)[3], -45.0)


def test_rotation_in_drive_turns_later_steps():
    p = compose(trans(0, 0, 0), drive_transform(0.0, 0.0, 90.0))
    p = compose(p, drive_transform(5.0, 0.0))
    np.testing.assert_allclose(p[:3, 3], [0.0, 5.0, 0.0], atol=1e-12)
