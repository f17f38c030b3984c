"""Teaching on a user's mesh: ground truth by ray agrees with the exact semicircle, a groove is seen into."""

import io

import numpy as np
import pytest
import trimesh

from sim.config import Placement, TeachConfig
from sim.teach import TeachSession
from sim.parts.mesh_loading import load_user_mesh
from sim.parts.user_workpiece import fit_warnings, workpiece_from_mesh
from sim.parts.workpieces import extrude_profile, make_builtin

GROOVE_DEPTH_MM = 10.0


def upload(mesh, placement=Placement(), file_type="stl"):
    buf = io.BytesIO()
    mesh.export(buf, file_type=file_type)
    loaded = load_user_mesh(buf.getvalue(), file_type)
    return workpiece_from_mesh(loaded, placement, workpiece_id="user", name="user part")


def groove_block():
    """A block 60 x 40 x 30 mm with a 20 mm wide, 10 mm deep groove across the path."""
    u = np.array([0.0, 20.0, 20.0, 40.0, 40.0, 60.0])
    h = np.array([30.0, 30.0, 30.0 - GROOVE_DEPTH_MM, 30.0 - GROOVE_DEPTH_MM, 30.0, 30.0])
    return extrude_profile(u, h, 40.0)


def test_ray_truth_matches_the_exact_semicircle():
    builtin = make_builtin("semicircle")
    user = upload(builtin.mesh.copy(), Placement(x_mm=400.0, y_mm=0.0, yaw_deg=0.0))
    x = np.linspace(360.5, 439.5, 400)
    y = np.zeros_like(x)
    np.testing.assert_allclose(user.height_mm(x, y), builtin.height_mm(x, y), atol=0.01)
    # off the part the sensors see the table
    assert user.height_mm(300.0, 0.0) == 0.0


def test_teaching_a_user_semicircle_equals_the_builtin():
    user = upload(make_builtin("semicircle").mesh.copy())
    doc_user = TeachSession(TeachConfig(), workpiece=user).run()
    doc_builtin = TeachSession(TeachConfig()).run()
    assert doc_user["fault"] is None
    assert len(doc_user["knots"]) == len(doc_builtin["knots"])
    assert doc_user["metrics"]["mse_mm2"] == pytest.approx(doc_builtin["metrics"]["mse_mm2"], abs=0.05)


def test_concave_groove_depth_within_the_methods_error():
    part = upload(groove_block())
    cfg = TeachConfig.from_dict({"path": {"length_mm": part.length_mm}})
    doc = TeachSession(cfg, workpiece=part).run()
    assert doc["fault"] is None
    knots = doc["knots"]
    truth = np.array([k["truth_z_mm"] for k in knots])
    traced = np.array([k["surface_z_mm"] for k in knots])
    # the rays see into the groove: the truth reports its full depth
    assert truth.max() - truth.min() == pytest.approx(GROOVE_DEPTH_MM, abs=1e-6)
    # the method, stepping SDD at a time, reports the depth to within one step
    sdd = cfg.tool.sdd_mm
    assert abs((traced.max() - traced.min()) - GROOVE_DEPTH_MM) <= sdd
    # and the bottom it traced is the groove's bottom to within one step
    assert abs(traced.min() - truth.min()) <= sdd


def test_out_of_reach_placement_warns_by_how_much_and_where_it_fits():
    buf = io.BytesIO()
    trimesh.creation.box(extents=[120.0, 40.0, 20.0]).export(buf, file_type="stl")
    loaded = load_user_mesh(buf.getvalue(), "stl")
    far = workpiece_from_mesh(loaded, Placement(x_mm=550.0, y_mm=0.0), workpiece_id="user", name="user part")
    (warning,) = fit_warnings(far, loaded)
    # the far corners at hypot(610, 20) are 10.3 mm beyond 600; 1 mm inside needs the centre at
    # x <= sqrt(599^2 - 20^2) - 60 = 538.67, tried every 0.5 mm
    assert "10.3 mm beyond" in warning and "x_mm=538.5, y_mm=0.0" in warning
    near = workpiece_from_mesh(loaded, Placement(x_mm=400.0, y_mm=0.0), workpiece_id="user", name="user part")
    assert fit_warnings(near, loaded) == []
