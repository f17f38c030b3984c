"""Users resource (admins only): list, add and remove accounts; the CLI's `contour-teach user` does the same."""

from __future__ import annotations

from typing import Annotated, Any, Literal

from fastapi import APIRouter, Depends, HTTPException, Request, Response
from pydantic import BaseModel, ConfigDict, Field
from starlette.concurrency import run_in_threadpool

from app.auth.accounts import AccountError
from app.auth.passwords import MAX_PASSWORD_CHARS, MIN_PASSWORD_CHARS, PasswordRefused
from app.auth.roles import ROLES, Principal, require_role

router = APIRouter(prefix="/users", tags=["users"])

Admin = Annotated[Principal, Depends(require_role("admin"))]


class UserIn(BaseModel):
    model_config = ConfigDict(extra="forbid")
    name: str = Field(min_length=1, max_length=32, description="a-z 0-9 . _ -")
    role: Literal[ROLES] = Field(description="viewer: read and watch; operator: teach, upload, save; admin: everything")
    password: str = Field(min_length=MIN_PASSWORD_CHARS, max_length=MAX_PASSWORD_CHARS)


@router.get("")
def list_users(request: Request, _: Admin) -> list[dict[str, Any]]:
    return [u.summary() for u in request.app.state.accounts.users()]


@router.post("", status_code=201)
async def add_user(body: UserIn, request: Request, _: Admin) -> dict[str, Any]:
    try:
        user = await run_in_threadpool(request.app.state.accounts.add_user, body.name, body.role, body.password)
    except (AccountError, PasswordRefused) as exc:
        raise HTTPException(409 if "exists" in str(exc) else 422, str(exc)) from None
    return user.summary()


@router.delete("/{name}", status_code=204)
def remove_user(name: str, request: Request, who: Admin) -> Response:
    """Remove an account with its keys and logins; what it owns stays (admins manage it)."""
    accounts = request.app.state.accounts
    try:
        user = accounts.user(name)
    except AccountError as exc:
        raise HTTPException(404, str(exc)) from None
    admins = [u for u in accounts.users() if u.role == "admin"]
    if user.role == "admin" and len(admins) == 1 and len(accounts.users()) > 1:
        raise HTTPException(409, f"{user.name} is the last admin; make another admin first")
    accounts.remove_user(user.name)
    return Response(status_code=204)
