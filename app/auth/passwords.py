"""Password hashing with Argon2id (argon2-cffi), at OWASP's minimum cost so a login stays ~40 ms and 19 MiB."""

from __future__ import annotations

import threading

from argon2 import PasswordHasher
from argon2.exceptions import InvalidHashError, VerificationError

# OWASP Password Storage Cheat Sheet, Argon2id minimum: m = 19 MiB, t = 2, p = 1.
_HASHER = PasswordHasher(time_cost=2, memory_cost=19_456, parallelism=1)
# Each hash holds 19 MiB for ~40 ms; at most two at once, so a burst of logins cannot take the memory.
_SLOTS = threading.BoundedSemaphore(2)
# Verified against when the user does not exist, so an unknown name takes as long as a wrong password.
_DUMMY_HASH = _HASHER.hash("not a password of anybody")

MIN_PASSWORD_CHARS = 8
MAX_PASSWORD_CHARS = 256


class PasswordRefused(ValueError):
    """A password too short or too long to be set (the message says the bounds)."""


def check_new(password: str) -> str:
    if not isinstance(password, str) or not MIN_PASSWORD_CHARS <= len(password) <= MAX_PASSWORD_CHARS:
        raise PasswordRefused(f"a password has {MIN_PASSWORD_CHARS} to {MAX_PASSWORD_CHARS} characters")
    return password


def hash_password(password: str) -> str:
    with _SLOTS:
        return _HASHER.hash(check_new(password))


def verify_password(stored_hash: str | None, password: str) -> bool:
    """True if `password` matches; a missing user (stored_hash None) costs the same time and is False."""
    if not isinstance(password, str) or len(password) > MAX_PASSWORD_CHARS:
        return False
    with _SLOTS:
        try:
            return _HASHER.verify(stored_hash or _DUMMY_HASH, password) and stored_hash is not None
        except (VerificationError, InvalidHashError):
            return False
