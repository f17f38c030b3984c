"""Viewer resource: each page's 3D view (what it shows, its camera) and the points clicked on a part in it (mm)."""

from __future__ import annotations

from typing import Annotated, Literal

from fastapi import APIRouter, Depends, Path, Query, Request
from pydantic import BaseModel, ConfigDict, Field

from app.auth.roles import require_role
from app.viewer.view_ids import DEFAULT_VIEW, VIEW_ID_HELP, VIEW_PATTERN

router = APIRouter(prefix="/viewer", tags=["viewer"])

# Every route that draws into a view names it; without one it is the default view (a bare /viser/ page).
ViewParam = Annotated[str, Query(pattern=VIEW_PATTERN, description=VIEW_ID_HELP)]


class Pick(BaseModel):
    seq: int = Field(description="sequence number, increasing over all views")
    workpiece_id: str
    x_mm: float
    y_mm: float
    z_mm: float


class Picks(BaseModel):
    items: list[Pick] = Field(description="clicks in this view after `after`, oldest first")
    last: int = Field(description="the newest sequence number: ask after it next time")


class CameraOut(BaseModel):
    position_mm: list[float]
    look_at_mm: list[float]


class ViewState(BaseModel):
    """What the server draws into one page's view."""

    view: str
    session_id: str | None = Field(description="the session shown; null while a part is previewed")
    workpiece_id: str | None
    clients: int = Field(description="browsers connected to this view")
    preset: Literal["3d", "side", "top"]
    follow: bool = Field(description="the camera follows the tool")
    knots_drawn: int
    frames_sent: int = Field(description="session frames drawn into this view's browsers")
    camera: CameraOut | None = Field(description="the framing the server last set (the user may orbit away)")


class CameraIn(BaseModel):
    model_config = ConfigDict(extra="forbid")
    preset: Literal["3d", "side", "top"] | None = Field(
        None, description="frame the work again: 3d (oblique), side (level with the path), top")
    follow: bool | None = Field(None, description="keep the tool in the middle of the view while the session runs")


@router.get("/picks", response_model=Picks, dependencies=[Depends(require_role("viewer"))])
def picks(request: Request, view: ViewParam = DEFAULT_VIEW,
          after: Annotated[int, Query(ge=0, le=2**53)] = 0) -> Picks:
    """Clicks on a part in this view since sequence number `after` (oldest first)."""
    viewer = request.app.state.viewer
    last = viewer.pick_seq
    return Picks(items=viewer.picks_after(view, after), last=last)


@router.get("/views/{view_id}", response_model=ViewState, dependencies=[Depends(require_role("viewer"))])
def view_state(view_id: Annotated[str, Path(pattern=VIEW_PATTERN, description=VIEW_ID_HELP)],
               request: Request) -> ViewState:
    """What one page's view shows: its session or previewed part, its camera, its connected browsers."""
    return ViewState(**request.app.state.viewer.describe(view_id))


@router.post("/camera", response_model=ViewState, dependencies=[Depends(require_role("viewer"))])
def camera(body: CameraIn, request: Request, view: ViewParam = DEFAULT_VIEW) -> ViewState:
    """Set this view's camera: a preset frames the part and its line again; `follow` tracks the tool."""
    viewer = request.app.state.viewer
    viewer.set_camera(view, preset=body.preset, follow=body.follow)
    return ViewState(**viewer.describe(view))
