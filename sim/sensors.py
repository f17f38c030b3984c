"""Rangefinder distance -> digital proximity switch (switching point, hysteresis, seeded repeatability noise, 24 V / 0 V)."""

from __future__ import annotations

import numpy as np

from sim.config import SensorPreset

ON_VOLTS, OFF_VOLTS = 24.0, 0.0


class ProximitySwitch:
    """A digital proximity sensor looking down.

    switch_mm: nominal switching distance (on when the surface is at or nearer than it);
    preset: hysteresis (it switches off only beyond switch_mm * (1 + hysteresis)) and the 1-sigma
    jitter of the switching point, drawn afresh at each read from `rng` so a seed repeats a run.
    A rangefinder miss (-1: nothing under the beam) reads as off, never as a distance.
    """

    def __init__(self, switch_mm: float, preset: SensorPreset, rng: np.random.Generator):
        self.switch_mm = float(switch_mm)
        self.preset = preset
        self.rng = rng
        self.state = False

    def read(self, distance_mm: float) -> bool:
        """Update and return the output for a measured distance [mm] (negative = no surface)."""
        point = self.switch_mm
        if self.preset.repeat_sigma_frac > 0.0:
            point *= 1.0 + self.preset.repeat_sigma_frac * float(self.rng.standard_normal())
        if distance_mm < 0.0:
            self.state = False
        elif self.state:
            self.state = distance_mm <= point * (1.0 + self.preset.hysteresis_frac)
        else:
            self.state = distance_mm <= point
        return self.state

    @property
    def volts(self) -> float:
        return ON_VOLTS if self.state else OFF_VOLTS
