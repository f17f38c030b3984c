"""Health resource: a cheap liveness probe that never touches the engine."""

from fastapi import APIRouter

from app.api.deps import ManagerDep
from app.api.responses import RESPONSE, Health

router = APIRouter(tags=["health"])


@router.get("/health", response_model=Health, **RESPONSE)
async def health(manager: ManagerDep) -> dict:
    sessions = manager.list()
    return {
        "status": "ok",
        "sessions": len(sessions),
        "running": sum(1 for s in sessions if s.state == "running"),
    }
