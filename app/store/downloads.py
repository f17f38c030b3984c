"""A stored program as a file in one of the export formats, with its media type and a file name safe to hand a browser.

EXPORT_FORMATS is the one list of formats (id, label, file name ending, media type, whether the path
can be fitted); the API's query, the CLI's choices and the page's menu are made from it.
"""

from __future__ import annotations

import re
import unicodedata
from dataclasses import dataclass
from typing import Any, Callable

from sim.config import ToolConfig
from sim.exports.fitted import path_for_export
from sim.exports.formats import to_csv, to_json
from sim.exports.part_frame import to_part_frame_csv
from sim.exports.ros2 import to_joint_trajectory
from sim.exports.urdf import to_urdf
from sim.exports.vplus.locations import ToolOffset
from sim.exports.vplus.writer import DEFAULT_APPROACH_PCT, DEFAULT_SPEED_MMPS, to_vplus


@dataclass(frozen=True)
class ExportOptions:
    """How to write the path: as taught or fitted, and the V+ and ROS settings (None: the format's default)."""

    path: str = "knots"
    tol_mm: float | None = None
    spacing_mm: float | None = None
    tool: ToolOffset | None = None  # V+: a playback tool instead of the teaching tool
    speed_mmps: float = DEFAULT_SPEED_MMPS
    approach_pct: float = DEFAULT_APPROACH_PCT
    speed_pct: float = 100.0  # ROS 2: the playback speed the timing is taken at


@dataclass(frozen=True)
class ExportFormat:
    id: str
    label: str
    ending: str  # after the program's name: ".v2", ".joint_trajectory.yaml"
    media_type: str
    fits_path: bool  # path=fitted applies
    description: str
    write: Callable[[dict[str, Any], str, ExportOptions], str]


def _tool_config(doc: dict[str, Any]) -> ToolConfig:
    t = (doc.get("params") or {}).get("tool") or {}
    keep = {k: t[k] for k in ("sdd_mm", "dx_mm", "sr_mm", "length_mm", "sensor_radius_mm") if k in t}
    return ToolConfig(**keep)


EXPORT_FORMATS: tuple[ExportFormat, ...] = (
    ExportFormat("json", "JSON", ".json", "application/json", True,
                 "the path document (contour-teach/path@1)", lambda d, n, o: to_json(d)),
    ExportFormat("csv", "CSV", ".csv", "text/csv; charset=utf-8", True,
                 "one row per knot, robot base frame, units in the header", lambda d, n, o: to_csv(d)),
    ExportFormat("part_csv", "CSV, part frame", ".part.csv", "text/csv; charset=utf-8", True,
                 "poses in the part's own frame (origin and axes in the header), for any robot",
                 lambda d, n, o: to_part_frame_csv(d)),
    ExportFormat("vplus", "V+ (.v2)", ".v2", "text/plain; charset=utf-8", True,
                 "a V+ program for the Adept Cobra: TOOL, work frame, TRANS locations, SPEED, APPRO/MOVES/DEPART",
                 lambda d, n, o: to_vplus(d, n, tool=o.tool, speed_mmps=o.speed_mmps, approach_pct=o.approach_pct)),
    ExportFormat("ros2", "ROS 2 trajectory", ".joint_trajectory.yaml", "application/yaml", True,
                 "trajectory_msgs/msg/JointTrajectory (rad, m, playback timing)",
                 lambda d, n, o: to_joint_trajectory(d, o.speed_pct, comment=n)),
    ExportFormat("urdf", "URDF", ".urdf", "application/xml", False,
                 "the Cobra s600 with this program's smart tool (for RViz and MoveIt)",
                 lambda d, n, o: to_urdf(tool=_tool_config(d), comment=n)),
)
FORMATS = tuple(f.id for f in EXPORT_FORMATS)
_BY_ID = {f.id: f for f in EXPORT_FORMATS}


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


def render(doc: dict[str, Any], fmt: str, name: str, options: ExportOptions = ExportOptions()) -> Download:
    """The document in `fmt` (one of FORMATS); ValueError names the formats, or says why the path cannot be fitted."""
    spec = _BY_ID.get(fmt)
    if spec is None:
        raise ValueError(f"format {fmt!r} is not one of {', '.join(FORMATS)}")
    fitted = spec.fits_path and options.path == "fitted"
    shaped = path_for_export(doc, options.path, options.tol_mm, options.spacing_mm) if spec.fits_path else doc
    text = spec.write(shaped, name, options)
    stem = f"{name}_fitted" if fitted else name
    return Download(text, spec.media_type, safe_filename(stem, spec.ending.lstrip(".")))


def content_disposition(filename: str) -> str:
    # safe_filename leaves nothing that needs quoting or RFC 5987 encoding.
    return f'attachment; filename="{filename}"'
