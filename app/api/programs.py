"""Programs resource: save a finished teaching run, list, rename, delete, import, download and play back."""

from __future__ import annotations

from typing import Annotated, Any, Literal

from fastapi import APIRouter, Depends, Query, Request, Response
from pydantic import BaseModel, ConfigDict, Field
from starlette.concurrency import run_in_threadpool

from app.api.deps import ManagerDep as Manager
from app.api.deps import SettingsDep, StoreDep
from app.api.errors import BodyTooLarge
from app.api.sessions import Speed
from app.auth.roles import NOT_FOUND, Principal, require_role
from app.hardening.quotas import check_program_quota
from app.sessions.manager import InvalidTransition, json_safe
from app.sessions.playback_runs import start_playback
from app.store.database import Program, document_size
from app.store.documents import MAX_DOCUMENT_BYTES, DocumentError, check_document, clean_name, default_name, parse_document
from app.store.downloads import EXPORT_FORMATS, content_disposition, render
from sim.playback import PLAYBACK_MODES

router = APIRouter(prefix="/programs", tags=["programs"])

_STRICT = ConfigDict(extra="forbid", allow_inf_nan=False)
MAX_PAGE = 200


class SaveIn(BaseModel):
    """POST /api/programs: the finished session to keep, and what to call it."""

    model_config = _STRICT
    session_id: str = Field(min_length=1, max_length=64)
    name: str | None = Field(None, description="1 to 200 characters; empty = part and knot count")


class RenameIn(BaseModel):
    model_config = _STRICT
    name: str


class PlaybackIn(BaseModel):
    """POST /api/programs/{id}/playback."""

    model_config = _STRICT
    speed: Speed = 1.0
    mode: Literal[tuple(PLAYBACK_MODES)] = Field(
        "joint", description="; ".join(f"{name}: {summary}" for name, summary in PLAYBACK_MODES.items()))
    speed_pct: float = Field(100.0, ge=1, le=100, description="the arm's programmed speed, like V+ SPEED [% of the joint maxima]")


DOCUMENT_TOO_LARGE = f"the document is over {MAX_DOCUMENT_BYTES} bytes; that many are accepted at most"
Operator = Annotated[Principal, Depends(require_role("operator"))]


def program_owner(conn) -> str | None | object:
    """The owner id of the program in the path (NOT_FOUND if there is none: the route answers 404)."""
    exists, owner = conn.app.state.store.owner_of(conn.path_params.get("program_id", ""))
    return owner if exists else NOT_FOUND


OwnerOnly = [Depends(require_role("operator", owner_of=program_owner))]


def _detail(program: Program) -> dict[str, Any]:
    doc = program.document
    return {**program.summary(), "params": doc.get("params"), "workpiece": doc.get("workpiece"),
            "metrics": doc.get("metrics"), "knots": doc["knots"]}


@router.post("", status_code=201)
def save(who: Operator, body: SaveIn, store: StoreDep, manager: Manager, settings: SettingsDep) -> dict[str, Any]:
    """Keep a finished teaching session (state "done") as a program."""
    session = manager.get(body.session_id)  # SessionNotFound → 404
    if session.kind != "teach":
        raise InvalidTransition(f"session {session.id!r} is a {session.kind} session; only a teaching session is saved as a program")
    if session.state != "done" or session.document is None:
        hint = ("wait until its state is \"done\"" if session.state in ("created", "running", "paused")
                else "only a finished run has a program; teach it again")
        raise InvalidTransition(f"session {session.id!r} is {session.state}, not done; {hint}")
    try:
        doc = check_document(json_safe(session.document))
    except DocumentError as exc:  # e.g. a run that recorded no knot
        raise InvalidTransition(f"session {session.id!r} has no program to save: {exc}") from None
    name = clean_name(body.name, "name") if body.name is not None and body.name.strip() else default_name(doc)
    check_program_quota(settings, store, who, document_size(doc))
    return _detail(store.add(name, doc, session_id=session.id, owner_id=who.user_id))


# The body is read by hand (see below), so tell OpenAPI what it is.
_DOCUMENT_BODY = {"requestBody": {"required": True, "description": "a path document (contour-teach/path@1)",
                                  "content": {"application/json": {"schema": {"type": "object"}}}}}


@router.post("/import", status_code=201, openapi_extra=_DOCUMENT_BODY)
async def import_document(who: Operator, request: Request, store: StoreDep, settings: SettingsDep,
                          name: Annotated[str | None, Query(description="program name; empty = part and knot count")] = None
                          ) -> dict[str, Any]:
    """Store a path document sent as the JSON body (as downloaded, or from `contour-teach teach --out`)."""
    declared = request.headers.get("content-length")
    if declared is not None and declared.isdigit() and int(declared) > MAX_DOCUMENT_BYTES:
        raise BodyTooLarge(f"the document is {declared} bytes; at most {MAX_DOCUMENT_BYTES} are accepted")
    # Read the body ourselves (not a pydantic model): json would accept NaN, and a model would turn
    # a bad document into a list of type errors instead of one sentence about the path document.
    chunks, size = [], 0
    async for chunk in request.stream():
        size += len(chunk)
        if size > MAX_DOCUMENT_BYTES:
            raise BodyTooLarge(DOCUMENT_TOO_LARGE)
        chunks.append(chunk)
    doc = parse_document(b"".join(chunks))
    label = clean_name(name, "name") if name is not None and name.strip() else default_name(doc)
    # The store is synchronous (a short transaction); keep the event loop free while it runs.

    def keep() -> Program:
        check_program_quota(settings, store, who, document_size(doc))
        return store.add(label, doc, None, who.user_id)

    program = await run_in_threadpool(keep)
    return _detail(program)


@router.get("", dependencies=[Depends(require_role("viewer"))])
def list_programs(store: StoreDep, offset: Annotated[int, Query(ge=0, le=10**9)] = 0,
                  limit: Annotated[int, Query(ge=1, le=MAX_PAGE)] = 50) -> dict[str, Any]:
    """Newest first, without knots: {"items", "total", "offset", "limit"}."""
    rows, total = store.page(offset, limit)
    return {"items": [p.summary() for p in rows], "total": total, "offset": offset, "limit": limit}


@router.get("/{program_id}", dependencies=[Depends(require_role("viewer"))])
def get_program(program_id: str, store: StoreDep) -> dict[str, Any]:
    return _detail(store.get(program_id))


@router.patch("/{program_id}", dependencies=OwnerOnly)
def rename(program_id: str, body: RenameIn, store: StoreDep) -> dict[str, Any]:
    return store.rename(program_id, clean_name(body.name, "name")).summary()


@router.delete("/{program_id}", status_code=204, dependencies=OwnerOnly)
def delete(program_id: str, store: StoreDep) -> Response:
    store.delete(program_id)
    return Response(status_code=204)


@router.get("/{program_id}/export", dependencies=[Depends(require_role("viewer"))])
def export(program_id: str, store: StoreDep,
           format: Annotated[Literal[tuple(EXPORT_FORMATS)], Query(description="; ".join(
               f"{f.name}: {f.summary}" for f in EXPORT_FORMATS.values()))] = "json") -> Response:
    """The program as a download: the path document, one CSV row per knot, or a V+ program."""
    program = store.get(program_id)
    download = render(program.document, format, program.name)
    return Response(download.text, media_type=download.media_type,
                    headers={"Content-Disposition": content_disposition(download.filename)})


@router.post("/{program_id}/playback", status_code=201, dependencies=[Depends(require_role("operator"))])
def playback(program_id: str, store: StoreDep, manager: Manager, body: PlaybackIn | None = None) -> dict[str, Any]:
    """Replay the program on the simulated arm: a session of kind "playback", watched at /api/sessions/{id}."""
    body = body or PlaybackIn()
    program = store.get(program_id)
    session = start_playback(manager, program.id, program.document, body.mode, body.speed, body.speed_pct)
    return session.detail()
