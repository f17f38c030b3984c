"""Path documents out: JSON (the document itself), CSV (one row per knot, units in the header) and V+."""

from __future__ import annotations

import csv
import io
import json
import math
from typing import Any

from sim.path import CSV_COLUMNS, JOINT_NAMES, Knot, PathDocument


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


def _csv_value(knot: Knot, column: str) -> Any:
    """The knot's value for a CSV column; blank where the knot lacks it (an imported knot may carry only the pose)."""
    if column in JOINT_NAMES:
        return "" if knot.joints is None else knot.joints[JOINT_NAMES.index(column)]
    v = getattr(knot, column)
    return "" if v is None else v


def to_csv(doc: dict[str, Any] | PathDocument) -> str:
    """One header line whose names carry their units (Knot's csv fields), then one row per knot."""
    knots = doc.knots if isinstance(doc, PathDocument) else [Knot.from_dict(k, f"knots[{i}]")
                                                              for i, k in enumerate(doc["knots"])]
    out = io.StringIO()
    w = csv.writer(out, lineterminator="\n")
    w.writerow(CSV_COLUMNS)
    for k in knots:
        row = []
        for column in CSV_COLUMNS:
            v = _csv_value(k, column)
            if isinstance(v, float):
                v = round(v, 4) + 0.0  # + 0.0 turns -0.0 into 0.0
            row.append(_safe_cell(v))
        w.writerow(row)
    return out.getvalue()


def vplus_name(name: str) -> str:
    """A V+ program name: lower-case ASCII letters, digits, '.' and '_', starting with a letter, 15 chars."""
    cleaned = "".join(c if (c.isascii() and c.isalnum()) or c in "._" else "_" for c in name.lower())
    cleaned = cleaned.lstrip("._0123456789") or "contour"
    return cleaned[:15]


def vplus_comment(text: str) -> str:
    """Text safe on a V+ comment line: printable ASCII only, no line breaks."""
    return "".join(c if c.isascii() and c.isprintable() else "_" for c in str(text))[:60]


def _fixed(v: float, digits: int = 3) -> str:
    """A number for the controller: fixed decimals, and never "-0.000" for a value that rounds to zero."""
    r = round(float(v), digits)
    return f"{(r if r != 0 else 0.0):.{digits}f}"


def to_vplus(doc: dict[str, Any], program: str = "contour", speed_pct: float = 20.0,
             appro_mm: float = 50.0) -> str:
    """A V+ program: the knots as TRANS locations, SPEED, APPRO, a MOVES loop and DEPART (GUIDE §7).

    TRANS(x, y, z, yaw, pitch, roll): the tool points down (pitch 180) with the taught yaw."""
    knots = doc["knots"]
    n = len(knots)
    if n == 0:
        raise ValueError("a V+ program needs at least one knot")
    name = vplus_name(program)
    tool = (doc.get("params") or {}).get("tool") or {}
    lines = [
        f".PROGRAM {name}()",
        f"    ; taught by Contour Teach: {n} knots, SDD {float(tool.get('sdd_mm', math.nan)):.2f} mm, "
        f"workpiece {vplus_comment((doc.get('workpiece') or {}).get('id') or '?')}",
        "    ; locations: x, y, z, yaw, pitch, roll in mm and degrees, robot base frame",
        f"    SPEED {speed_pct:g} ALWAYS",
    ]
    for idx, k in enumerate(knots, start=1):
        x, y, z, yaw = (_fixed(k[f]) for f in ("x_mm", "y_mm", "z_mm", "yaw_deg"))
        lines.append(f"    SET kp[{idx}] = TRANS({x}, {y}, {z}, {yaw}, 180, 0)")
    lines += [
        f"    APPRO kp[1], {appro_mm:g}",
        f"    FOR i = 1 TO {n}",
        "        MOVES kp[i]",
        "    END",
        f"    DEPART {appro_mm:g}",
        ".END",
        "",
    ]
    return "\n".join(lines)
