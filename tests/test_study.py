"""Parameter study: one run per (SDD, DX); on the semicircle a shorter sensor spacing tracks closer."""

from sim.config import TeachConfig
from sim.study import best, sweep


def test_sweep_over_dx_on_the_semicircle():
    rows = sweep(TeachConfig(), [2.21], [5.0, 10.0, 20.0])
    assert [r["dx_mm"] for r in rows] == [5.0, 10.0, 20.0]
    assert all(r["fault"] is None and r["n"] == 36 for r in rows)
    mse = [r["mse_mm2"] for r in rows]
    # the leading sensor sees the steep wall DX ahead: the error grows with DX
    assert mse[0] < mse[1] < mse[2]
    assert best(rows)["dx_mm"] == 5.0
    assert rows[1]["sensitivity"] == 2.21 / 10.0


def test_cli_study_prints_the_grid(capsys):
    from app.cli import main

    assert main(["study", "--workpiece", "ramp", "--sdd-mm", "2,4", "--dx-mm", "10"]) == 0
    out = capsys.readouterr().out
    assert out.count("\n") >= 4 and "best: SDD" in out
