"""Page view ids: the one pattern the page, the proxy, the API and the viewer agree on (no viser import)."""

from __future__ import annotations

import re

# A page makes its own id (crypto.randomUUID without dashes, or any 8-64 of these characters).
VIEW_ID_RE = re.compile(r"^[A-Za-z0-9_-]{8,64}$")
DEFAULT_VIEW = "default"  # a bare /viser/ page without a view id: follows the session started last
VIEW_PATTERN = r"^(default|[A-Za-z0-9_-]{8,64})$"  # either, for the API's parameter checks
VIEW_ID_HELP = "the page's view id: 8 to 64 letters, digits, '-' or '_' (or 'default')"


def check_view_id(view_id: str) -> str:
    """`view_id` if it is one (ValueError saying what a view id is otherwise)."""
    if view_id != DEFAULT_VIEW and not VIEW_ID_RE.match(view_id or ""):
        raise ValueError(f"view: {str(view_id)[:70]!r} is not a view id; give {VIEW_ID_HELP}")
    return view_id
