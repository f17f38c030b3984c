"""Per-user storage quotas on programs and uploaded parts: count (→ 429) and bytes (→ 413), settable."""

from __future__ import annotations

from app.auth.roles import Principal


class QuotaExceeded(Exception):
    """The caller already has as many programs or parts as their quota allows (429)."""


class StorageQuotaExceeded(QuotaExceeded):
    """Storing this would pass the caller's quota of bytes (413)."""


def _mb(n: int) -> str:
    return f"{n / 1e6:.1f} MB"


def _check(what: str, who: Principal, count: int, used: int, adding: int, max_count: int, max_mb: float,
           setting: str, hint: str) -> None:
    if count >= max_count:
        raise QuotaExceeded(f"{who.name} has {count} {what}, the most one user may keep "
                            f"(CONTOUR_TEACH_QUOTA_{setting}S={max_count}); {hint}")
    max_bytes = int(max_mb * 1e6)
    if used + adding > max_bytes:
        raise StorageQuotaExceeded(f"{who.name}'s {what} take {_mb(used)}; this one ({_mb(adding)}) would pass the "
                                   f"quota of {_mb(max_bytes)} (CONTOUR_TEACH_QUOTA_{setting}_MB); {hint}")


def check_program_quota(settings, store, who: Principal, adding_bytes: int) -> None:
    count, used = store.usage(who.user_id)
    _check("programs", who, count, used, adding_bytes, settings.quota_programs, settings.quota_program_mb,
           "PROGRAM", "delete some of your programs first, or ask an admin to raise the quota")


def check_part_quota(settings, library, who: Principal, adding_bytes: int) -> None:
    count, used = library.usage(who.user_id)
    _check("uploaded parts", who, count, used, adding_bytes, settings.quota_parts, settings.quota_part_mb,
           "PART", "delete some of your parts first, or ask an admin to raise the quota")
