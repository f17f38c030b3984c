"""Proximity switches: switching at SR and SR - SDD over a flat plate under physics, hysteresis, noise, 24 V."""

import dataclasses

import numpy as np
import pytest

from sim.config import SENSOR_PRESETS, SensorPreset, TeachConfig, ToolConfig
from sim.sensors import ProximitySwitch
from sim.teach import TeachSession
from sim.parts.workpieces import plate_profile, profile_workpiece

PLATE_MM = 20.0


@pytest.fixture(scope="module")
def plate_session():
    return TeachSession(TeachConfig(), workpiece=profile_workpiece("plate", plate_profile(PLATE_MM, 0.0)))


def switch_heights(session, z_values):
    """Lower the tool over the plate; return the first height where each sensor reads on."""
    first = [None, None]
    for z in z_values:
        s = session.jog_to(400.0, 0.0, z, 0.0)
        for k in range(2):
            if s[k] and first[k] is None:
                first[k] = z
    return first


def test_rangefinders_measure_the_plate(plate_session):
    plate_session.jog_to(400.0, 0.0, PLATE_MM + 25.0, 0.0)
    d1, d2 = plate_session.ranges_mm()
    assert d1 == pytest.approx(25.0, abs=0.01)
    assert d2 == pytest.approx(25.0, abs=0.01)


def test_switching_at_sr_and_sr_minus_sdd(plate_session):
    tool = ToolConfig()
    zs = np.round(PLATE_MM + 17.0 - 0.1 * np.arange(60), 6)
    z1, z2 = switch_heights(plate_session, zs)
    # Each switches at the first 0.1 mm step at or inside its switching distance.
    assert tool.sr_mm - 0.1 - 1e-6 <= z1 - PLATE_MM <= tool.sr_mm + 1e-6
    assert tool.sr_mm - tool.sdd_mm - 0.1 - 1e-6 <= z2 - PLATE_MM <= tool.sr_mm - tool.sdd_mm + 1e-6
    s1, s2 = plate_session.jog_to(400.0, 0.0, PLATE_MM + 40.0, 0.0)
    assert (s1, s2) == (False, False)


def test_hysteresis_switch_off_later_than_on():
    preset = SensorPreset(name="h", hysteresis_frac=0.10, repeat_sigma_frac=0.0)
    sw = ProximitySwitch(15.0, preset, np.random.default_rng(0))
    assert not sw.read(15.2)
    assert sw.read(15.0)
    assert sw.volts == 24.0
    assert sw.read(16.4)  # inside the 10 % band: still on
    assert not sw.read(16.6)  # beyond 16.5: off
    assert sw.volts == 0.0
    assert not sw.read(15.5)  # coming back needs 15.0 again


def test_hysteresis_over_the_plate_under_physics():
    tool = ToolConfig(preset="inductive")
    preset = dataclasses.replace(SENSOR_PRESETS["inductive"], repeat_sigma_frac=0.0)
    s = TeachSession(TeachConfig(tool=tool), workpiece=profile_workpiece("plate", plate_profile(PLATE_MM, 0.0)))
    s.switches[0].preset = preset
    s.jog_to(400.0, 0.0, PLATE_MM + 14.0, 0.0)
    assert s.s1
    s.jog_to(400.0, 0.0, PLATE_MM + 16.0, 0.0)  # beyond SR but inside SR * 1.1
    assert s.s1
    s.jog_to(400.0, 0.0, PLATE_MM + 16.8, 0.0)
    assert not s.s1


def test_miss_reads_off():
    sw = ProximitySwitch(15.0, SENSOR_PRESETS["ideal"], np.random.default_rng(0))
    assert not sw.read(-1.0)


def test_noise_is_seeded():
    preset = SENSOR_PRESETS["inductive"]
    a = ProximitySwitch(15.0, preset, np.random.default_rng(5))
    b = ProximitySwitch(15.0, preset, np.random.default_rng(5))
    d = np.linspace(14.5, 15.5, 200)
    ra = [a.read(x) for x in d]
    rb = [b.read(x) for x in d]
    assert ra == rb
    # At exactly the nominal point the jitter decides: a different seed gives a different sequence.
    e = ProximitySwitch(15.0, preset, np.random.default_rng(6))
    f = ProximitySwitch(15.0, preset, np.random.default_rng(7))
    re_ = [(e.read(15.0), setattr(e, "state", False))[0] for _ in range(64)]
    rf_ = [(f.read(15.0), setattr(f, "state", False))[0] for _ in range(64)]
    assert 0 < sum(re_) < 64 and re_ != rf_


def test_out_of_range_tool_values_give_the_allowed_range():
    from sim.config import ConfigError

    with pytest.raises(ConfigError, match="allowed range 1 to 5"):
        ToolConfig(sdd_mm=0.5).validate()
    with pytest.raises(ConfigError, match="tool.sr_mm"):
        ToolConfig(sr_mm=100).validate()
    with pytest.raises(ConfigError, match="allowed"):
        ToolConfig(preset="magic").validate()
