"""Parameter studies: the tracking error over a grid of SDD and DX (the paper's future work: best SDD/DX per contour)."""

from __future__ import annotations

import dataclasses
from typing import Any, Callable, Iterable

from sim.config import TeachConfig
from sim.teach import TeachSession


def sweep(base: TeachConfig, sdd_values_mm: Iterable[float], dx_values_mm: Iterable[float],
          workpiece=None, on_result: Callable[[dict[str, Any]], None] | None = None) -> list[dict[str, Any]]:
    """One teaching run per (SDD, DX); each row: sdd_mm, dx_mm, sensitivity (SDD/DX), metrics, moves, fault."""
    rows = []
    for sdd in sdd_values_mm:
        for dx in dx_values_mm:
            tool = dataclasses.replace(base.tool, sdd_mm=float(sdd), dx_mm=float(dx))
            cfg = dataclasses.replace(base, tool=tool).validate()
            session = TeachSession(cfg, workpiece=workpiece)
            doc = session.run()
            row = {"sdd_mm": float(sdd), "dx_mm": float(dx), "sensitivity": float(sdd) / float(dx),
                   **{k: doc["metrics"][k] for k in ("n", "mse_mm2", "std_mm", "max_abs_mm")},
                   "moves": session.moves, "sim_time_s": doc["sim_time_s"],
                   "fault": doc["fault"]["kind"] if doc["fault"] else None}
            rows.append(row)
            if on_result is not None:
                on_result(row)
    return rows


def best(rows: list[dict[str, Any]]) -> dict[str, Any] | None:
    """The fault-free row with the smallest mean of eps^2."""
    ok = [r for r in rows if r["fault"] is None and r["n"] > 0]
    return min(ok, key=lambda r: r["mse_mm2"]) if ok else None
