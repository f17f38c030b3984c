"""Path documents out: JSON (the document itself) and CSV (one row per knot, units in the header); V+ is in vplus/."""

from __future__ import annotations

import csv
import io
import json
from typing import Any

CSV_COLUMNS = [
    ("i", "i"), ("s_mm", "s_mm"), ("x_mm", "x_mm"), ("y_mm", "y_mm"), ("z_mm", "z_mm"), ("yaw_deg", "yaw_deg"),
    ("j1_deg", None), ("j2_deg", None), ("j3_mm", None), ("j4_deg", None),
    ("s1", "s1"), ("s2", "s2"), ("mode", "mode"), ("slope_deg", "slope_deg"),
    ("surface_z_mm", "surface_z_mm"), ("truth_z_mm", "truth_z_mm"), ("error_mm", "error_mm"),
]


def to_json(doc: dict[str, Any]) -> str:
    """The path document as JSON (NaN is not JSON: refuse it rather than write a file nobody can read)."""
    return json.dumps(doc, indent=2, allow_nan=False)


def _safe_cell(v: Any) -> Any:
    """Spreadsheets run cells that begin with = + - @ as formulas; numbers are kept, text is quoted."""
    if isinstance(v, bool):
        return int(v)
    if isinstance(v, (int, float)):
        return v
    text = str(v)
    if text[:1] in ("=", "+", "-", "@", "\t", "\r"):
        return "'" + text
    return text


def to_csv(doc: dict[str, Any]) -> str:
    """One header line whose names carry their units, then one row per knot."""
    out = io.StringIO()
    w = csv.writer(out, lineterminator="\n")
    w.writerow([name for name, _ in CSV_COLUMNS])
    for k in doc["knots"]:
        row = []
        for name, key in CSV_COLUMNS:
            if key is None:
                v = k["joints"][["j1_deg", "j2_deg", "j3_mm", "j4_deg"].index(name)]
            else:
                v = k[key]
            if isinstance(v, float):
                v = round(v, 4) + 0.0  # + 0.0 turns -0.0 into 0.0
            row.append(_safe_cell(v))
        w.writerow(row)
    return out.getvalue()
