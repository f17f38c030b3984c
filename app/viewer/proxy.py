"""Same-origin access to the loopback viser server: its client page at /viser/, its websocket at /viser."""

from __future__ import annotations

import asyncio
import importlib.util
import logging
from pathlib import Path

import websockets
from fastapi import APIRouter, Depends, WebSocket, WebSocketDisconnect
from fastapi.responses import FileResponse, RedirectResponse
from websockets.exceptions import ConnectionClosed

from app.auth.roles import public, require_role

log = logging.getLogger(__name__)

router = APIRouter(include_in_schema=False)

# viser ships its built client as one self-contained index.html (scripts and styles inlined);
# found by spec, not import, so that app/viewer/scene.py stays the only module importing viser.
_VISER_CLIENT = Path(importlib.util.find_spec("viser").origin).parent / "client" / "build" / "index.html"
# viser sends whole scenes (meshes) in one message; match its own 50 MB limit with room to spare.
WS_MAX_SIZE = 64 * 1024 * 1024


@router.get("/viser", dependencies=[Depends(public)])
def viser_redirect() -> RedirectResponse:
    # The client derives its websocket URL from the page URL minus the trailing slash: /viser/ → ws://…/viser.
    return RedirectResponse("/viser/")


@router.get("/viser/", dependencies=[Depends(public)])  # the client page holds no data; its websocket does
def viser_client() -> FileResponse:
    return FileResponse(_VISER_CLIENT, media_type="text/html; charset=utf-8")


@router.websocket("/viser", dependencies=[Depends(require_role("viewer"))])
async def viser_socket(ws: WebSocket) -> None:
    """Pipe frames both ways between the browser and viser on 127.0.0.1, keeping viser's subprotocol."""
    port = ws.app.state.viewer.port
    offered = [p.strip() for p in ws.headers.get("sec-websocket-protocol", "").split(",") if p.strip()]
    protocol = next((p for p in offered if p.startswith("viser-v")), None)
    try:
        upstream = await websockets.connect(
            f"ws://127.0.0.1:{port}",
            subprotocols=[protocol] if protocol else None,
            max_size=WS_MAX_SIZE,
            compression=None,
            open_timeout=5,
        )
    except (OSError, asyncio.TimeoutError, websockets.InvalidHandshake) as exc:
        log.warning("viser upstream unavailable: %s", exc)
        await ws.close(code=1011, reason="viewer unavailable")
        return
    await ws.accept(subprotocol=upstream.subprotocol)

    async def browser_to_viser() -> None:
        while True:
            msg = await ws.receive()
            if msg["type"] == "websocket.disconnect":
                return
            if msg.get("bytes") is not None:
                await upstream.send(msg["bytes"])
            elif msg.get("text") is not None:
                await upstream.send(msg["text"])

    async def viser_to_browser() -> None:
        async for data in upstream:
            if isinstance(data, bytes):
                await ws.send_bytes(data)
            else:
                await ws.send_text(data)

    tasks = [asyncio.create_task(browser_to_viser()), asyncio.create_task(viser_to_browser())]
    try:
        await asyncio.wait(tasks, return_when=asyncio.FIRST_COMPLETED)
    except (WebSocketDisconnect, ConnectionClosed):
        pass
    finally:
        for task in tasks:
            task.cancel()
        await asyncio.gather(*tasks, return_exceptions=True)
        await upstream.close()
        try:
            await ws.close()
        except (RuntimeError, WebSocketDisconnect):
            pass  # already closed by the browser
