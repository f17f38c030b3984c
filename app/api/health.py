"""Health resource: a cheap, public liveness probe that never touches the engine and tells nothing private."""

from fastapi import APIRouter, Depends

from app.api.responses import RESPONSE, Health
from app.auth.roles import public

router = APIRouter(tags=["health"])


@router.get("/health", dependencies=[Depends(public)], response_model=Health, **RESPONSE)
async def health() -> dict:
    """Public (Docker's HEALTHCHECK, load balancers): says the app answers, and nothing about its users or work."""
    return {"status": "ok"}
