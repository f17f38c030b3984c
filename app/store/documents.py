"""Untrusted path documents and program names: parse and check them, with messages that say what to fix."""

from __future__ import annotations

import json
import math
import unicodedata
from typing import Any

from sim.config import ConfigError, TeachConfig
from sim.teach import PATH_FORMAT

MAX_DOCUMENT_BYTES = 8 * 1024 * 1024  # a 36-knot run is ~40 kB; 8 MB is thousands of knots
MAX_KNOTS = 20_000
MAX_NAME_CHARS = 200
MAX_DEPTH = 32  # the document is a few levels deep; deeper is an attack on the parser, not a path
POSE_FIELDS = ("x_mm", "y_mm", "z_mm", "yaw_deg")
# Generous bounds around the Cobra's reach (600 mm) and stroke: past them a knot is no pose at all,
# and a 300-digit coordinate would only come back out in a V+ file.
POSE_RANGES = {"x_mm": (-1000.0, 1000.0), "y_mm": (-1000.0, 1000.0), "z_mm": (-500.0, 1000.0),
               "yaw_deg": (-1080.0, 1080.0)}
# Bidirectional overrides and isolates: not category Cc, but they make a name display as something
# else ("gpj.exe" shown as "exe.jpg"), so they go with the control characters.
_BIDI = {chr(c) for c in (*range(0x202A, 0x202F), *range(0x2066, 0x206A))}


class DocumentError(ValueError):
    """A document or name we refuse; the message names the field and how to fix it (API: 422)."""


def clean_name(name: Any, field: str = "name") -> str:
    """User text for a program name: control characters removed, trimmed, 1 to 200 characters."""
    if not isinstance(name, str):
        raise DocumentError(f"{field}: give a string of 1 to {MAX_NAME_CHARS} characters")
    cleaned = "".join(c for c in name if unicodedata.category(c) != "Cc" and c not in _BIDI).strip()
    if not cleaned:
        raise DocumentError(f"{field}: is empty (after removing control characters); give 1 to {MAX_NAME_CHARS} characters")
    if len(cleaned) > MAX_NAME_CHARS:
        raise DocumentError(f"{field}: is {len(cleaned)} characters long; give at most {MAX_NAME_CHARS}")
    return cleaned


def _reject_constant(word: str) -> Any:
    raise DocumentError(f"the body contains {word}, which is not JSON; write a finite number (or null) instead")


def parse_document(raw: bytes) -> dict[str, Any]:
    """Bytes to a checked path document (Python's json would accept NaN and Infinity: we do not)."""
    if len(raw) > MAX_DOCUMENT_BYTES:
        raise DocumentError(f"the document is {len(raw)} bytes; at most {MAX_DOCUMENT_BYTES} are accepted")
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise DocumentError(f"the body is not UTF-8 text (byte {exc.start}); send the path document as JSON") from None
    try:
        data = json.loads(text, parse_constant=_reject_constant)
    except json.JSONDecodeError as exc:
        raise DocumentError(f"the body is not valid JSON: {exc.msg} at line {exc.lineno} column {exc.colno}") from None
    except RecursionError:
        raise DocumentError(f"the body nests too deeply; a path document is at most {MAX_DEPTH} levels deep") from None
    return check_document(data)


def _check_finite(value: Any, where: str, depth: int = 0) -> None:
    """Every number finite (1e999 parses to inf), nesting bounded: what we store can be exported again."""
    if depth > MAX_DEPTH:
        raise DocumentError(f"{where}: nests deeper than {MAX_DEPTH} levels")
    if isinstance(value, float) and not math.isfinite(value):
        raise DocumentError(f"{where}: {value} is not a finite number; write a finite number (or null)")
    if isinstance(value, dict):
        for k, v in value.items():
            _check_finite(v, f"{where}.{k}", depth + 1)
    elif isinstance(value, list):
        for i, v in enumerate(value):
            _check_finite(v, f"{where}[{i}]", depth + 1)


def _is_number(v: Any) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def check_document(data: Any) -> dict[str, Any]:
    """A path document we can store, export and play back, or DocumentError saying what is wrong."""
    if not isinstance(data, dict):
        raise DocumentError(f"the body must be a JSON object (a path document {{\"format\": \"{PATH_FORMAT}\", ...}}), "
                            f"not {type(data).__name__}")
    fmt = data.get("format")
    if fmt != PATH_FORMAT:
        raise DocumentError(f"format: is {fmt!r}; a path document says \"format\": \"{PATH_FORMAT}\" "
                            "(as written by `contour-teach teach --out` or a JSON download)")
    _check_finite(data, "document")
    knots = data.get("knots")
    if not isinstance(knots, list) or not knots:
        raise DocumentError("knots: give a non-empty list of knot objects, each with x_mm, y_mm, z_mm and yaw_deg")
    if len(knots) > MAX_KNOTS:
        raise DocumentError(f"knots: {len(knots)} knots; at most {MAX_KNOTS} are accepted")
    for i, knot in enumerate(knots):
        if not isinstance(knot, dict):
            raise DocumentError(f"knots[{i}]: must be an object with x_mm, y_mm, z_mm and yaw_deg")
        for name in POSE_FIELDS:
            if not _is_number(knot.get(name)):
                raise DocumentError(f"knots[{i}].{name}: is {knot.get(name)!r}; give a finite number "
                                    f"({'degrees' if name.endswith('_deg') else 'millimetres'})")
            lo, hi = POSE_RANGES[name]
            if not lo <= knot[name] <= hi:
                raise DocumentError(f"knots[{i}].{name}: {knot[name]!r} is outside {lo:g} to {hi:g} "
                                    f"({'degrees' if name.endswith('_deg') else 'mm'}), beyond any pose of the arm")
        joints = knot.get("joints")
        if joints is not None and (not isinstance(joints, list) or len(joints) != 4
                                   or not all(_is_number(v) for v in joints)):
            raise DocumentError(f"knots[{i}].joints: give four numbers [j1_deg, j2_deg, j3_mm, j4_deg] "
                                "(or leave it out)")
        for name in ("drive", "t4"):
            m = knot.get(name)
            if m is not None and (not isinstance(m, list) or len(m) != 4
                                  or not all(isinstance(r, list) and len(r) == 4 and all(_is_number(v) for v in r)
                                             for r in m)):
                raise DocumentError(f"knots[{i}].{name}: give a 4 x 4 matrix of numbers (or leave it out)")
    for part in ("params", "workpiece", "metrics"):
        if part in data and not isinstance(data[part], dict):
            raise DocumentError(f"{part}: must be an object (or left out)")
    for part in ("tool", "path", "placement"):
        if part in (data.get("params") or {}) and not isinstance(data["params"][part], dict):
            raise DocumentError(f"params.{part}: must be an object (or left out)")
    if data.get("params") is not None:
        try:
            TeachConfig.from_dict(data["params"])  # the engine owns the limits and says them
        except ConfigError as exc:
            raise DocumentError(f"params.{exc}") from None
        except (TypeError, ValueError) as exc:
            raise DocumentError(f"params: not the teaching parameters of a path document ({exc})") from None
    return data


def default_name(doc: dict[str, Any]) -> str:
    """A name for a program nobody named: its part and knot count."""
    wp = (doc.get("workpiece") or {}).get("id") or (doc.get("params") or {}).get("workpiece_id") or "path"
    n = len(doc["knots"])
    return clean_name(f"{wp}, {n} knot{'' if n == 1 else 's'}")
