"""Surface scans: parallel lines across a part, centred on the teaching line, as one point cloud."""

import numpy as np
import pytest

from sim.config import TeachConfig
from sim.scan import scan, to_ply


def test_three_lines_across_the_semicircle():
    result = scan(TeachConfig(), lines=3, spacing_mm=10.0)
    assert [r["offset_mm"] for r in result["lines"]] == [-10.0, 0.0, 10.0]
    pts = np.array(result["points_mm"])
    assert len(pts) == sum(r["metrics"]["n"] for r in result["lines"])
    assert sorted(set(np.round(pts[:, 1], 3))) == [-10.0, 0.0, 10.0]
    # the part is an extrusion across the path: every line traces the same contour (to the arm's 1 um settling)
    mse = [r["metrics"]["mse_mm2"] for r in result["lines"]]
    assert mse == pytest.approx([mse[1]] * 3, abs=1e-3)
    assert result["metrics"]["n"] == len(pts)
    ply = to_ply(result["points_mm"])
    assert f"element vertex {len(pts)}" in ply and ply.count("\n") == len(pts) + 8


def test_scan_refuses_bad_counts():
    with pytest.raises(ValueError, match="lines"):
        scan(TeachConfig(), lines=0, spacing_mm=5.0)
    with pytest.raises(ValueError, match="spacing"):
        scan(TeachConfig(), lines=3, spacing_mm=0.0)


def test_cli_scan(tmp_path, capsys):
    from app.cli import main

    out = tmp_path / "s.ply"
    assert main(["scan", "--workpiece", "ramp", "--lines", "2", "--spacing-mm", "20", "--ply", str(out)]) == 0
    assert out.read_text().startswith("ply\n")
    assert "all  72 points" in capsys.readouterr().out
