"""The V+ export (.v2): the program a Cobra runs, read as a robot programmer reads it, then run by the interpreter."""

import datetime as dt
import re

import numpy as np
import pytest

from sim.config import TeachConfig
from sim.exports.vplus.locations import ToolOffset, decompose, flange_location, pose_of_location, roll_of, trans6
from sim.exports.vplus.writer import to_vplus, vplus_name
from sim.teach import TeachSession

WHEN = dt.datetime(2026, 12, 14, 3, 0, tzinfo=dt.timezone.utc)


@pytest.fixture(scope="module")
def paper_doc():
    return TeachSession(TeachConfig()).run()


def test_trans_is_euler_zyz_and_the_scara_form_is_roll():
    for a in (0.0, 33.0, -120.0, 179.0):
        assert np.allclose(trans6(1, 2, 3, a, 180, 0), trans6(1, 2, 3, 0, 180, -a))
        assert decompose(flange_location([1, 2, 3, a]))[3:] == pytest.approx((0.0, 180.0, roll_of(a)), abs=1e-9)
        assert pose_of_location(trans6(1, 2, 3, 0, 180, roll_of(a)))[3] == pytest.approx(a, abs=1e-9)
    # The tool's x axis points away from sensor 2 (which is ahead, along the engine's yaw).
    assert np.allclose(flange_location([0, 0, 0, 0])[:3, 0], [-1, 0, 0])
    assert decompose(trans6(0, 0, 0, 10, 40, 20))[3:] == pytest.approx((10, 40, 20))


@pytest.mark.parametrize("name, expected", [("semi circle!", "semi_circle_"), ("3D part", "d_part"),
                                            ("日本語", "contour"), ("a" * 40, "a" * 15), ("p.1_x", "p.1_x")])
def test_program_names_are_vplus_names(name, expected):
    got = vplus_name(name)
    assert got == expected and re.fullmatch(r"[a-z][a-z0-9._]{0,14}", got)


def test_program_reads_like_one_for_a_cobra(paper_doc):
    text = to_vplus(paper_doc, "paper run", written=WHEN)
    lines = text.splitlines()
    n = len(paper_doc["knots"])
    assert lines[0] == ".PROGRAM paper_run()" and lines[-1] == ".END"
    header = "\n".join(line for line in lines if line.strip().startswith(";"))
    for words in ("part semicircle", "SDD 2.21 mm", "mm and degrees", "2026-12-14 03:00 UTC", "Euler Z-Y-Z",
                  "sensor 2 at x = -10.0 mm", "120.0 mm below the flange"):
        assert words in header
    code = [line.split(";")[0].strip() for line in lines if line.split(";")[0].strip()]
    assert code[1:5] == ["AUTO REAL i", f"AUTO LOC part.frame, kp[{n}]",
                         "TOOL TRANS(0.000, 0.000, 120.000, 0.000, 0.000, 0.000)",
                         "SET part.frame = TRANS(360.000, 0.000, 0.000, 0.000, 0.000, 0.000)"]
    locs = [line for line in code if line.startswith("SET kp[")]
    assert len(locs) == n and all(", 0.000, 180.000, " in line for line in locs)
    assert locs[0] == "SET kp[0] = TRANS(0.500, 0.000, 39.640, 0.000, 180.000, 0.000)"
    assert code[-10:] == ["RIGHTY", "SPEED 20", "APPRO part.frame:kp[0], 50", "SPEED 20 MMPS ALWAYS",
                          f"FOR i = 0 TO {n - 1}", "MOVES part.frame:kp[i]", "END", "SPEED 20", "DEPART 50", ".END"]


def test_playback_tool_is_the_tool_transform(paper_doc):
    text = to_vplus(paper_doc, "t", tool=ToolOffset(5.0, -3.0, 150.0, 30.0), speed_mmps=35, approach_pct=10)
    assert "TOOL TRANS(5.000, -3.000, 150.000, 0.000, 0.000, 30.000)" in text
    assert "SPEED 35 MMPS ALWAYS" in text and "SPEED 10" in text and "a playback tool" in text
    with pytest.raises(ValueError, match="tool.z_mm"):
        to_vplus(paper_doc, "t", tool=ToolOffset(0, 0, 900.0, 0))
