"""A stored program as a file: JSON, CSV or V+ text with its media type and a file name safe to hand a browser."""

from __future__ import annotations

import re
import unicodedata
from dataclasses import dataclass
from typing import Any

from sim.exports.formats import to_csv, to_json
from sim.exports.vplus.writer import FILE_EXTENSION as VPLUS_EXTENSION, to_vplus

FORMATS = ("json", "csv", "vplus")
_EXTENSION = {"json": "json", "csv": "csv", "vplus": VPLUS_EXTENSION}  # .v2: V+ program files on Adept controllers
_MEDIA = {"json": "application/json", "csv": "text/csv; charset=utf-8", "vplus": "text/plain; charset=utf-8"}


@dataclass(frozen=True)
class Download:
    """One rendered export."""

    text: str
    media_type: str
    filename: str


def safe_filename(name: str, extension: str, fallback: str = "program") -> str:
    """ASCII letters, digits, '-', '_' and inner dots only: no path separator, quote or control character."""
    ascii_name = unicodedata.normalize("NFKD", name).encode("ascii", "ignore").decode("ascii")
    stem = re.sub(r"[^A-Za-z0-9._-]+", "_", ascii_name)
    stem = re.sub(r"\.{2,}", ".", stem).strip("._-")[:100] or fallback
    return f"{stem}.{extension}"


def render(doc: dict[str, Any], fmt: str, name: str) -> Download:
    """The document in `fmt` (json | csv | vplus); ValueError names the formats for anything else."""
    if fmt not in FORMATS:
        raise ValueError(f"format {fmt!r} is not one of {', '.join(FORMATS)}")
    if fmt == "json":
        text = to_json(doc)
    elif fmt == "csv":
        text = to_csv(doc)  # blank cells where an imported knot carries only the pose
    else:
        text = to_vplus(doc, program=name)
    return Download(text, _MEDIA[fmt], safe_filename(name, _EXTENSION[fmt]))


def content_disposition(filename: str) -> str:
    # safe_filename leaves nothing that needs quoting or RFC 5987 encoding.
    return f'attachment; filename="{filename}"'
