"""Viewer resource: points the user clicked on a part in the 3D view, for the page's line fields (mm)."""

from __future__ import annotations

from typing import Annotated, Any

from fastapi import APIRouter, Depends, Query, Request

from app.api.responses import RESPONSE, Picks
from app.auth.roles import require_role

router = APIRouter(prefix="/viewer", tags=["viewer"])


@router.get("/picks", dependencies=[Depends(require_role("viewer"))], response_model=Picks, **RESPONSE)
def picks(request: Request, after: Annotated[int, Query(ge=0, le=2**53)] = 0) -> dict[str, Any]:
    """Clicks on a part since sequence number `after` (oldest first); `last` is the newest seq to ask after next time."""
    viewer = request.app.state.viewer
    last = viewer.pick_seq
    return {"items": viewer.picks_after(after), "last": last}
