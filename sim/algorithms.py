"""Teaching algorithms: from the two digital sensor outputs to the next move (Table 1 first; pluggable)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol


@dataclass(frozen=True)
class Move:
    """One step of the follow phase, in the path frame: forward along travel, up (negative = down) [mm]."""

    mode: str  # descend | flat | ascend
    forward_mm: float
    up_mm: float


class Algorithm(Protocol):
    """Decides the next move from the sensors read at rest."""

    def next_move(self, s1: bool, s2: bool, step_mm: float) -> Move: ...


class DualSensorLogic:
    """The paper's Table 1.

    S1=0, S2=0 -> descend (down step, forward step)
    S1=1, S2=0 -> flat    (forward step)
    S1=1, S2=1 -> ascend  (up step, forward step)
    S1=0, S2=1 -> ascend. The paper leaves it undefined; the leading sensor 2 seeing the part nearer
    than the trailing sensor 1 means the contour rises ahead, so climbing is the safe answer.
    """

    def next_move(self, s1: bool, s2: bool, step_mm: float) -> Move:
        if s2:
            return Move("ascend", step_mm, step_mm)
        if s1:
            return Move("flat", step_mm, 0.0)
        return Move("descend", step_mm, -step_mm)


ALGORITHMS: dict[str, type] = {"dual_sensor": DualSensorLogic}


def make_algorithm(name: str) -> Algorithm:
    return ALGORITHMS[name]()
