"""The MuJoCo scene: steps 1 s under random targets with no warnings; constants match the compiled model."""

import math

import mujoco
import numpy as np

from sim.config import COBRA_S600, TeachConfig
from sim.kinematics import fk
from sim.robot import JOINTS, TCP_SITE, build_scene, home_data, joints_from_qpos
from sim.parts.workpieces import make_builtin


def test_scene_steps_one_second_under_random_targets_without_warnings():
    model = build_scene(make_builtin("semicircle").mesh)
    data = home_data(model)
    rng = np.random.default_rng(0)
    lo, hi = model.actuator_ctrlrange[:, 0], model.actuator_ctrlrange[:, 1]
    for _ in range(10):
        data.ctrl[:] = lo + (hi - lo) * rng.random(4)
        mujoco.mj_step(model, data, nstep=int(0.1 / model.opt.timestep))
    assert data.time >= 1.0 - 1e-9
    assert all(int(w.number) == 0 for w in data.warning), [int(w.number) for w in data.warning]
    assert np.all(np.isfinite(data.qpos))


def test_joint_ranges_match_the_cobra_figures():
    model = build_scene()
    lims = COBRA_S600.joint_limits()
    for name, (lo, hi), unit in zip(JOINTS, lims, ("deg", "deg", "mm", "deg")):
        r = model.joint(name).range
        scale = math.degrees(1) if unit == "deg" else 1000.0
        np.testing.assert_allclose(r * scale, [lo, hi], atol=1e-3)


def test_analytic_fk_matches_the_mujoco_tcp():
    model = build_scene()
    data = home_data(model)
    rng = np.random.default_rng(3)
    tool_len = TeachConfig().tool.length_mm
    for _ in range(20):
        data.qpos[:4] = model.jnt_range[:4, 0] + (model.jnt_range[:4, 1] - model.jnt_range[:4, 0]) * rng.random(4)
        mujoco.mj_kinematics(model, data)
        flange = fk(joints_from_qpos(data.qpos))
        np.testing.assert_allclose(data.site(TCP_SITE).xpos * 1000.0, flange[:3] - [0, 0, tool_len], atol=1e-6)


def test_home_keyframe_exists():
    model = build_scene()
    assert model.key("home").id == 0
