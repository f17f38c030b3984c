"""Health resource: a cheap liveness probe that never touches the engine."""

from fastapi import APIRouter

from app.api.deps import ManagerDep

router = APIRouter(tags=["health"])


@router.get("/health")
async def health(manager: ManagerDep) -> dict:
    sessions = manager.list()
    return {
        "status": "ok",
        "sessions": len(sessions),
        "running": sum(1 for s in sessions if s.state == "running"),
    }
