"""The API's contract: GET /api/meta serves every registry (so the page hard-codes none), and every operation declares its response."""

from __future__ import annotations

import pytest

from app.store.downloads import EXPORT_FORMATS
from sim.algorithms import ALGORITHMS
from sim.config import RANGES, SENSOR_PRESETS, TeachConfig
from sim.metrics import PAPER_RESULT
from sim.parts.orientation import UP_AXIS_CHOICES
from sim.parts.units import UNITS_TO_MM
from sim.playback import PLAYBACK_MODES


@pytest.fixture(scope="module")
def meta(live_client):
    r = live_client.get("/api/meta")
    assert r.status_code == 200, r.text
    return r.json()


def test_meta_lists_every_registry_entry_with_a_summary(meta):
    assert [p["name"] for p in meta["sensor_presets"]] == list(SENSOR_PRESETS)
    assert [a["name"] for a in meta["algorithms"]] == list(ALGORITHMS)
    assert [m["name"] for m in meta["playback_modes"]] == list(PLAYBACK_MODES)
    assert [f["name"] for f in meta["export_formats"]] == list(EXPORT_FORMATS)
    assert [u["name"] for u in meta["upload"]["units"]] == list(UNITS_TO_MM)
    assert [a["name"] for a in meta["upload"]["up_axes"]] == list(UP_AXIS_CHOICES)
    for group in ("sensor_presets", "algorithms", "playback_modes", "export_formats"):
        assert all(item["summary"].strip() for item in meta[group]), group


def test_meta_ranges_are_the_engines_with_units(meta):
    for name, r in RANGES.items():
        assert meta["ranges"][name] == {"min": r.lo, "max": r.hi, "unit": r.unit, "meaning": r.meaning}
    assert meta["ranges"]["speed"]["min"] == 0 and meta["ranges"]["speed"]["max"] == 1000
    assert meta["ranges"]["playback.speed_pct"] == {"min": 1.0, "max": 100.0, "unit": "%", "meaning": meta["ranges"]["playback.speed_pct"]["meaning"]}


def test_meta_defaults_and_paper_figures(meta):
    d = TeachConfig().to_dict()
    assert meta["defaults"]["tool"] == d["tool"] and meta["defaults"]["path"] == d["path"]
    assert meta["defaults"]["speed"] == 1.0
    assert meta["upload"]["placement"] == {"x_mm": 400.0, "y_mm": 0.0, "yaw_deg": 0.0}
    assert meta["paper"] == PAPER_RESULT


def test_a_registered_entry_appears_in_meta(live_client, monkeypatch):
    # Registries are single lists: an algorithm appended to ALGORITHMS is served without touching the API.
    monkeypatch.setitem(ALGORITHMS, "dual_sensor_copy", ALGORITHMS["dual_sensor"])
    names = [a["name"] for a in live_client.get("/api/meta").json()["algorithms"]]
    assert names[-1] == "dual_sensor_copy"
