"""A sliding-window rate limiter per key (client address, user name), in memory, bounded in size."""

from __future__ import annotations

import math
import threading
import time
from collections import OrderedDict, deque


class RateLimited(Exception):
    """Too many attempts (429); `headers` carries Retry-After."""

    def __init__(self, message: str, wait_s: float):
        super().__init__(message)
        self.headers = {"Retry-After": str(max(1, math.ceil(wait_s)))}


class RateLimiter:
    """At most `limit` events per `window_s` for each key; `retry_after(key)` says how long to wait."""

    def __init__(self, limit: int, window_s: float = 60.0, max_keys: int = 10_000):
        self.limit = limit
        self.window_s = window_s
        self.max_keys = max_keys  # an attacker cycling keys forgets the oldest, not the memory
        self._hits: OrderedDict[str, deque[float]] = OrderedDict()
        self._lock = threading.Lock()

    def hit(self, key: str) -> float:
        """Count one event; 0 if allowed, else the seconds until the next one would be (and it is not counted)."""
        now = time.monotonic()
        with self._lock:
            hits = self._hits.pop(key, None) or deque()
            while hits and hits[0] <= now - self.window_s:
                hits.popleft()
            wait = 0.0
            if len(hits) >= self.limit:
                wait = max(0.001, hits[0] + self.window_s - now)
            else:
                hits.append(now)
            self._hits[key] = hits
            while len(self._hits) > self.max_keys:
                self._hits.popitem(last=False)
        return wait
