"""Health resource: a cheap liveness probe that never touches the engine."""

from fastapi import APIRouter, Request

router = APIRouter(tags=["health"])


@router.get("/health")
async def health(request: Request) -> dict:
    sessions = request.app.state.sessions.list()
    return {
        "status": "ok",
        "sessions": len(sessions),
        "running": sum(1 for s in sessions if s.state == "running"),
    }
