"""Eq. 14-16 against a hand-computed example."""

import math

from sim.metrics import tracking_metrics


def test_hand_computed_example():
    w = [10.0, 12.0, 14.0, 13.0]
    z = [11.0, 12.0, 12.0, 14.0]
    s = [0.0, 2.0, 4.0, 6.0]
    # eps = [-1, 0, 2, -1]; eps^2 = [1, 0, 4, 1] -> mean 1.5; mean eps 0; std sqrt(6/4)
    m = tracking_metrics(w, z, s)
    assert m["n"] == 4
    assert m["mse_mm2"] == 1.5
    assert m["mean_mm"] == 0.0
    assert math.isclose(m["std_mm"], math.sqrt(1.5))
    assert math.isclose(m["rms_mm"], math.sqrt(1.5))
    assert m["max_abs_mm"] == 2.0
    assert m["span_mm"] == 6.0


def test_biased_example_separates_std_from_rms():
    m = tracking_metrics([3.0, 3.0], [1.0, 2.0], [0.0, 1.0])  # eps = [2, 1]
    assert m["mse_mm2"] == 2.5
    assert m["mean_mm"] == 1.5
    assert math.isclose(m["std_mm"], 0.5)


def test_empty():
    assert tracking_metrics([], [], [])["n"] == 0
