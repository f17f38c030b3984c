"""Shared helpers of the API tests: run a session to its end through the real app."""

from __future__ import annotations

import time


def wait_done(client, sid: str, timeout_s: float = 60.0) -> dict:
    """Poll GET /api/sessions/{sid} until it is done, failed or stopped; its detail."""
    deadline = time.monotonic() + timeout_s
    d = {"state": "unknown"}
    while time.monotonic() < deadline:
        d = client.get(f"/api/sessions/{sid}").json()
        if d["state"] in ("done", "failed", "stopped"):
            return d
        time.sleep(0.02)
    raise AssertionError(f"session {sid} never finished; last {d['state']}")


def teach(client, **body) -> dict:
    """Create and start a session at speed 0 with `body`; its detail once done (asserts it succeeded)."""
    r = client.post("/api/sessions", json={"speed": 0, **body})
    assert r.status_code == 201, r.text
    sid = r.json()["id"]
    assert client.post(f"/api/sessions/{sid}/start").status_code == 200
    done = wait_done(client, sid)
    assert done["state"] == "done", done["error"]
    return done
