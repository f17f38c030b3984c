"""The one place an error becomes an HTTP answer: a table from error class to status, installed as exception handlers.

Routes raise the engine's (or the app's) typed errors and never pick a status themselves; Starlette
looks an exception up along its class's MRO, so the most specific class in the table wins.
"""

from __future__ import annotations

from fastapi import FastAPI, Request
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse

from app.sessions.manager import SessionError
from sim.errors import ConfigError, MeshError, MeshFormatUnsupported, MeshInvalid, MeshTooLarge, PartOutOfReach

# error class -> HTTP status. A new error kind gets one row here.
STATUS: dict[type[Exception], int] = {
    ConfigError: 422,
    MeshError: 422,
    MeshInvalid: 422,
    PartOutOfReach: 422,
    MeshFormatUnsupported: 415,
    MeshTooLarge: 413,
}


def _message(exc: Exception) -> str:
    # ConfigError's str() carries the field name in front of its message; the others hold one message.
    return str(exc) if isinstance(exc, ConfigError) else getattr(exc, "message", None) or str(exc)


async def _answer(_: Request, exc: Exception) -> JSONResponse:
    status = next(STATUS[cls] for cls in type(exc).__mro__ if cls in STATUS)
    return JSONResponse({"detail": _message(exc)}, status_code=status)


async def _session_error(_: Request, exc: SessionError) -> JSONResponse:
    return JSONResponse({"detail": exc.message}, status_code=exc.status)


async def _validation_error(_: Request, exc: RequestValidationError) -> JSONResponse:
    # FastAPI's list of errors, plus one sentence a person can read ("path.length_mm: ...").
    errors = exc.errors()
    words = "; ".join(
        f"{'.'.join(str(p) for p in e.get('loc', ()) if p != 'body') or 'body'}: {e.get('msg', 'invalid')}"
        for e in errors
    )
    safe = [{k: v for k, v in e.items() if k in ("loc", "msg", "type")} for e in errors]
    return JSONResponse({"detail": words, "errors": safe}, status_code=422)


def install(app: FastAPI) -> None:
    """Register the table's handlers (and the request-validation wording) on `app`."""
    for cls in STATUS:
        app.add_exception_handler(cls, _answer)
    app.add_exception_handler(SessionError, _session_error)
    app.add_exception_handler(RequestValidationError, _validation_error)
