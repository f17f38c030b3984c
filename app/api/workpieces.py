"""Workpieces resource: the built-in parts and uploaded meshes a session can teach on (bounds in mm)."""

from __future__ import annotations

import math
from collections.abc import AsyncGenerator
from pathlib import PurePosixPath
from typing import Any

from fastapi import APIRouter, HTTPException, Request, Response
from pydantic import BaseModel, ConfigDict, Field
from sqlmodel import Session as DbSession
from sqlmodel import func, select
from starlette.concurrency import run_in_threadpool
from starlette.datastructures import UploadFile
from starlette.formparsers import MultiPartException, MultiPartParser

from app.api.viewer import ViewParam
from app.store.documents import DocumentError, clean_name
from app.store.downloads import content_disposition, safe_filename
from app.sessions.manager import LIVE_STATES
from app.store.database import Program
from sim.config import ConfigError, Placement
from app.viewer.view_ids import DEFAULT_VIEW
from sim.parts.mesh_formats import FILE_TYPES
from sim.parts.mesh_loading import UNITS_TO_MM, load_user_mesh

router = APIRouter(prefix="/workpieces", tags=["workpieces"])

# Room for the form fields and multipart boundaries on top of the file itself [bytes].
_FORM_OVERHEAD_BYTES = 64 * 1024
_FIELDS = ("file", "name", "units", "x_mm", "y_mm", "yaw_deg", "file_type")
# Placement bounds of the form fields (the engine's Placement adds the 250-550 mm radius rule).
_PLACEMENT_RANGES = {"x_mm": (-600.0, 600.0, 400.0), "y_mm": (-600.0, 600.0, 0.0), "yaw_deg": (-360.0, 360.0, 0.0)}

_UPLOAD_BODY = {
    "requestBody": {
        "required": True,
        "content": {
            "multipart/form-data": {
                "schema": {
                    "type": "object",
                    "required": ["file"],
                    "properties": {
                        "file": {"type": "string", "format": "binary", "description": "STL, OBJ, PLY or GLB"},
                        "name": {"type": "string", "description": "1 to 200 characters; empty = the file's name"},
                        "units": {"type": "string", "enum": list(UNITS_TO_MM), "default": "mm"},
                        "file_type": {"type": "string", "enum": list(FILE_TYPES),
                                      "description": "empty = from the uploaded file name's extension"},
                        "x_mm": {"type": "number", "default": 400, "description": "part centre x on the table [mm]"},
                        "y_mm": {"type": "number", "default": 0, "description": "part centre y on the table [mm]"},
                        "yaw_deg": {"type": "number", "default": 0, "description": "part rotation about Z [deg]"},
                    },
                }
            }
        },
    }
}


def _bounds_mm(workpiece: Any) -> list[list[float]]:
    """[[xmin, ymin, zmin], [xmax, ymax, zmax]] in mm, as plain floats for JSON."""
    return [[float(v) for v in row] for row in workpiece.bounds_mm]


def _row(wp: Any) -> dict[str, Any]:
    return {
        "id": wp.id,
        "name": wp.name,
        "kind": wp.kind,
        "bounds_mm": _bounds_mm(wp),
        # The default teaching line, so a form can show what an empty start/yaw/length means.
        "contour_start_mm": [float(v) for v in wp.contour_start_mm],
        "yaw_deg": float(wp.yaw_deg),
        "length_mm": float(wp.length_mm),
    }


def _detail(request: Request, wp: Any) -> dict[str, Any]:
    out = {**_row(wp), "faces": int(len(wp.mesh.faces)),
           "placement": {"x_mm": wp.placement.x_mm, "y_mm": wp.placement.y_mm, "yaw_deg": wp.placement.yaw_deg},
           "warnings": []}
    record = request.app.state.library.records.get(wp.id)
    if record is not None:
        out.update(warnings=record["warnings"], source=record["source"], created_at=record["created_at"])
    return out


def _find(request: Request, workpiece_id: str) -> Any:
    wp = request.app.state.workpieces.get(workpiece_id)
    if wp is not None:
        return wp
    tomb = request.app.state.library.tombstone(workpiece_id)
    if tomb is not None:
        raise HTTPException(410, f"workpiece {workpiece_id!r} ({tomb['name']}) was deleted; programs taught on it "
                                 "keep their path documents; upload the part again to teach on it")
    raise HTTPException(404, f"no workpiece with id {workpiece_id!r}; GET /api/workpieces lists them")


@router.get("")
def list_workpieces(request: Request) -> list[dict[str, Any]]:
    """Built-ins first, then uploads in the order they came."""
    return [_row(wp) for wp in request.app.state.workpieces.listings()]  # no mesh is read to list them


# --- upload -----------------------------------------------------------------------------------------


class _TooLarge(Exception):
    pass


async def _limited(request: Request, limit: int) -> AsyncGenerator[bytes, None]:
    """The body as it arrives, refused the moment it passes `limit` bytes (whatever Content-Length said)."""
    seen = 0
    async for chunk in request.stream():
        seen += len(chunk)
        if seen > limit:
            raise _TooLarge()
        yield chunk


def _number(form: dict[str, Any], field: str) -> float:
    lo, hi, default = _PLACEMENT_RANGES[field]
    raw = form.get(field)
    if raw is None or (isinstance(raw, str) and not raw.strip()):
        return default
    try:
        value = float(raw)
    except (TypeError, ValueError):
        raise HTTPException(422, f"{field}: {str(raw)[:40]!r} is not a number; give a number from {lo:g} to {hi:g}") from None
    if not math.isfinite(value) or not lo <= value <= hi:
        raise HTTPException(422, f"{field}: {str(raw)[:40]!r} is out of range; give a finite number from {lo:g} to {hi:g}")
    return value


def _file_type(form: dict[str, Any], upload: UploadFile) -> str:
    declared = form.get("file_type")
    if isinstance(declared, str) and declared.strip():
        kind = declared.strip().lower().lstrip(".")
        if kind not in FILE_TYPES:
            raise HTTPException(415, f"file_type {declared[:20]!r} is not supported: give one of {', '.join(FILE_TYPES)}")
        return kind
    # The user's file name is only looked up in the whitelist, never used as a path or passed on.
    base = PurePosixPath((upload.filename or "").replace("\\", "/")).name
    ext = base.rsplit(".", 1)[-1].lower() if "." in base else ""
    if ext not in FILE_TYPES:
        shown = f"'.{ext[:10]}'" if ext else "no extension"
        raise HTTPException(415, f"the file has {shown}; upload an .stl, .obj, .ply or .glb file "
                                 "(archives are not accepted), or set file_type")
    return ext


def _name(form: dict[str, Any], upload: UploadFile) -> str:
    raw = form.get("name")
    if not (isinstance(raw, str) and raw.strip()):
        stem = PurePosixPath((upload.filename or "").replace("\\", "/")).name.rsplit(".", 1)[0]
        raw = stem or "uploaded part"
    try:
        return clean_name(raw, "name")
    except DocumentError as exc:
        raise HTTPException(422, str(exc)) from None


@router.post("", status_code=201, openapi_extra=_UPLOAD_BODY)
async def upload(request: Request) -> dict[str, Any]:
    """Upload a part as multipart/form-data (see the request body); 201 with its id, faces, placed bounds and warnings.

    413 over `max_upload_mb`; 415 for a type outside STL/OBJ/PLY/GLB or an archive; 422 for anything
    wrong with the content (empty, garbage, NaN/inf, too many faces, too small or large, out of reach)
    or a bad placement field. A refused upload writes nothing.
    """
    settings = request.app.state.settings
    max_bytes = int(settings.max_upload_mb * 1_000_000)
    limit = max_bytes + _FORM_OVERHEAD_BYTES
    too_big = f"the upload is over the limit of {settings.max_upload_mb:g} MB: decimate the mesh or export it as binary STL"
    declared = request.headers.get("content-length", "")
    if declared.isdigit() and int(declared) > limit:
        raise HTTPException(413, too_big)  # refused before reading a byte
    ctype = request.headers.get("content-type", "")
    if not ctype.startswith("multipart/form-data"):
        raise HTTPException(415, "send the part as multipart/form-data with the mesh in the field 'file'")
    parser = MultiPartParser(request.headers, _limited(request, limit), max_files=1, max_fields=len(_FIELDS),
                             max_part_size=64 * 1024)
    try:
        form_data = await parser.parse()
    except _TooLarge:
        raise HTTPException(413, too_big) from None
    except (MultiPartException, KeyError, ValueError) as exc:
        why = exc.message if isinstance(exc, MultiPartException) else "no multipart boundary"
        raise HTTPException(422, f"the form could not be read ({why}); send at most one file in 'file' "
                                 f"and only the fields {', '.join(_FIELDS)}") from None
    try:
        form = {k: v for k, v in form_data.multi_items()}
        unknown = sorted(set(form) - set(_FIELDS))
        if unknown:
            raise HTTPException(422, f"unknown form field {unknown[0][:40]!r}; allowed: {', '.join(_FIELDS)}")
        upload_file = form.get("file")
        if not isinstance(upload_file, UploadFile):
            raise HTTPException(422, "file: missing; send the mesh as a file in the form field 'file'")
        file_type = _file_type(form, upload_file)
        units = str(form.get("units") or "mm").strip()
        if units not in UNITS_TO_MM:
            raise HTTPException(422, f"units: {units[:20]!r} is not known; give 'mm' (default) or 'm'")
        name = _name(form, upload_file)
        x, y, yaw = (_number(form, f) for f in ("x_mm", "y_mm", "yaw_deg"))
        try:
            placement = Placement(x_mm=x, y_mm=y, yaw_deg=yaw).validate()
        except ConfigError as exc:
            raise HTTPException(422, f"x_mm, y_mm: {exc}") from None
        data = await upload_file.read(max_bytes + 1)
    finally:
        await form_data.close()

    def build():
        loaded = load_user_mesh(data, file_type, units=units, max_faces=settings.max_faces, max_bytes=max_bytes)
        return request.app.state.library.add(loaded, placement, name)

    # Parsing, placing, the ray grid and the file writes are CPU and disk work: off the event loop.
    # A refused mesh raises the engine's MeshError kind, which app/api/errors.py answers.
    workpiece, record = await run_in_threadpool(build)
    request.app.state.workpieces[workpiece.id] = workpiece
    return {"id": workpiece.id, "name": workpiece.name, "faces": record["faces"],
            "bounds_mm": _bounds_mm(workpiece), "warnings": record["warnings"], **{
                k: v for k, v in _row(workpiece).items() if k not in ("id", "name", "bounds_mm")}}


# --- one part -------------------------------------------------------------------------------------


@router.get("/{workpiece_id}")
def get_workpiece(workpiece_id: str, request: Request) -> dict[str, Any]:
    """Details of a part: bounds, faces, placement, default line; 410 for a deleted upload."""
    return _detail(request, _find(request, workpiece_id))


@router.get("/{workpiece_id}/mesh", response_class=Response,
            responses={200: {"content": {"model/stl": {}}, "description": "binary STL of the placed part [mm]"}})
def download_mesh(workpiece_id: str, request: Request) -> Response:
    """The part as placed on the table, world millimetres, binary STL."""
    wp = _find(request, workpiece_id)
    data = wp.mesh.export(file_type="stl")
    return Response(data, media_type="model/stl",
                    headers={"Content-Disposition": content_disposition(safe_filename(wp.name, "stl", "workpiece"))})


@router.delete("/{workpiece_id}")
def delete_workpiece(workpiece_id: str, request: Request) -> dict[str, Any]:
    """Delete an uploaded part (its mesh files go); built-ins cannot be deleted (409).

    Programs taught on the part are kept: each holds its full path document (knots, metrics and the
    workpiece's description), so it can still be listed, downloaded and exported. The part's id is
    marked as deleted (GET /api/workpieces/{id} answers 410 naming it), and the answer says how many
    programs refer to it. A session still created, running or paused on the part must be stopped first (409).
    """
    catalogue = request.app.state.workpieces
    if workpiece_id in catalogue.builtins:
        name = catalogue.builtins[workpiece_id].name
        raise HTTPException(409, f"{name!r} is a built-in part and cannot be deleted; only uploaded parts can")
    if workpiece_id not in catalogue:
        _find(request, workpiece_id)  # 410 for one deleted before, else 404 (no mesh is read to delete one)
    live = [s.id for s in request.app.state.sessions.list()
            if s.config.workpiece_id == workpiece_id and s.state in LIVE_STATES]
    if live:
        raise HTTPException(409, f"session {live[0][:8]} is still using this part; stop or delete it first")
    store = request.app.state.store
    with DbSession(store.engine) as db:
        kept = int(db.exec(select(func.count()).select_from(Program).where(Program.workpiece_id == workpiece_id)).one())
    tomb = request.app.state.library.delete(workpiece_id, kept)
    request.app.state.viewer.forget_workpiece(workpiece_id)  # its mesh leaves every page's view
    catalogue.evict(workpiece_id)  # last: the memory goes back once the views let go too
    return {"id": workpiece_id, "name": tomb["name"], "deleted": True, "programs_kept": kept}


class PreviewIn(BaseModel):
    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)
    start_mm: tuple[float, float] | None = Field(None, description="line start x, y [mm]; empty = the part's own")
    end_mm: tuple[float, float] | None = Field(None, description="line end x, y [mm]; empty = the part's own")


@router.post("/{workpiece_id}/preview")
def preview(workpiece_id: str, request: Request, body: PreviewIn | None = None,
            view: ViewParam = DEFAULT_VIEW) -> dict[str, Any]:
    """Show the part (and the line to teach) in one page's 3D view (`view`) without a session; clicks on it become picks."""
    wp = _find(request, workpiece_id)
    body = body or PreviewIn()
    request.app.state.viewer.preview(view, wp, body.start_mm, body.end_mm)
    return {"id": wp.id, "previewing": True}
