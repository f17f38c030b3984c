"""A stored program as a file: JSON, CSV or V+ text with its media type and a file name safe to hand a browser."""

from __future__ import annotations

import re
import unicodedata
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from sim.exports.formats import to_csv, to_json
from sim.exports.vplus.writer import FILE_EXTENSION as VPLUS_EXTENSION, to_vplus

@dataclass(frozen=True)
class ExportFormat:
    """One download format: its name in ?format=, the page's link text, a one-line summary, file extension, media type and writer."""

    name: str
    label: str
    summary: str
    extension: str
    media_type: str
    write: Callable[[dict[str, Any], str], str]  # (path document, program name) -> file text


# The one list of download formats (GET /api/programs/{id}/export, /api/meta and the page read it):
# add a format by appending an ExportFormat here.
EXPORT_FORMATS: dict[str, ExportFormat] = {
    f.name: f
    for f in (
        ExportFormat("json", "JSON", "the path document (import it again, or give it to contour-teach export)", "json",
                     "application/json", lambda doc, name: to_json(doc)),
        # blank cells where an imported knot carries only the pose
        ExportFormat("csv", "CSV", "one row per knot: pose, joints, s, heights and error", "csv",
                     "text/csv; charset=utf-8", lambda doc, name: to_csv(doc)),
        # .v2: V+ program files on Adept controllers
        ExportFormat("vplus", "V+", "a V+ program for the Adept controller", VPLUS_EXTENSION,
                     "text/plain; charset=utf-8", lambda doc, name: to_vplus(doc, program=name)),
    )
}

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
    """The document in `fmt` (a key of EXPORT_FORMATS); ValueError names the formats for anything else."""
    if fmt not in EXPORT_FORMATS:
        raise ValueError(f"format {fmt!r} is not one of {', '.join(EXPORT_FORMATS)}")
    export = EXPORT_FORMATS[fmt]
    return Download(export.write(doc, name), export.media_type, safe_filename(name, export.extension))


def content_disposition(filename: str) -> str:
    # safe_filename leaves nothing that needs quoting or RFC 5987 encoding.
    return f'attachment; filename="{filename}"'
