"""Tracking error (Eq. 14-16) and friends, in mm."""

from __future__ import annotations

import numpy as np


def tracking_metrics(truth_z_mm, traced_z_mm, s_mm) -> dict[str, float | int]:
    """eps_i = w_i - z_i (Eq. 14). mse_mm2 is Eq. 15 (mean of eps^2). std_mm is Eq. 16 read as the
    population standard deviation of eps about its mean (the paper's formula subtracts the Eq. 15
    value, which mixes mm^2 and mm; we take the standard reading)."""
    w = np.asarray(truth_z_mm, dtype=float)
    z = np.asarray(traced_z_mm, dtype=float)
    s = np.asarray(s_mm, dtype=float)
    if w.size == 0:
        return {"n": 0, "mse_mm2": float("nan"), "std_mm": float("nan"), "mean_mm": float("nan"),
                "rms_mm": float("nan"), "max_abs_mm": float("nan"), "span_mm": 0.0}
    eps = w - z
    mse = float(np.mean(eps ** 2))
    return {
        "n": int(eps.size),
        "mse_mm2": mse,
        "std_mm": float(np.std(eps)),
        "mean_mm": float(np.mean(eps)),
        "rms_mm": float(np.sqrt(mse)),
        "max_abs_mm": float(np.max(np.abs(eps))),
        "span_mm": float(np.max(s) - np.min(s)),
    }


def knot_metrics(knots) -> dict[str, float | int]:
    """tracking_metrics of sim.path.Knot objects: truth w_i, traced z_i and s along the line."""
    return tracking_metrics([k.truth_z_mm for k in knots], [k.surface_z_mm for k in knots], [k.s_mm for k in knots])


PAPER_RESULT = {"n": 35, "mse_mm2": 13.7015, "std_mm": 4.1247, "span_mm": 80.0, "sdd_mm": 2.21}
