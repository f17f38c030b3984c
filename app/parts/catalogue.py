"""The parts the app serves: built-ins always, uploads loaded when used and kept in a cache bounded by faces."""

from __future__ import annotations

import ctypes
import ctypes.util
import gc
import logging
import threading
from collections import OrderedDict
from collections.abc import Iterator
from dataclasses import dataclass
from typing import Any

from app.parts.library import WorkpieceLibrary
from sim.parts.workpieces import Workpiece

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class PartListing:
    """A part as the list of parts shows it, without its mesh (mm, deg)."""

    id: str
    name: str
    kind: str
    bounds_mm: list
    contour_start_mm: list
    yaw_deg: float
    length_mm: float


def _release_freed_memory() -> None:
    """Hand freed heap pages back to the OS after a big part goes (glibc keeps them otherwise).

    numpy's large arrays of a 400k-face part (~150 MB) come from malloc; after they are freed glibc
    keeps the pages mapped, so RSS would stay at its peak although nothing uses them. A part's
    handles (viewer nodes, click callbacks) form reference cycles: collect them first."""
    gc.collect()
    name = ctypes.util.find_library("c")
    try:
        ctypes.CDLL(name).malloc_trim(0)
    except (OSError, AttributeError, TypeError):
        pass  # not glibc: nothing to ask


class PartCatalogue:
    """Built-in parts (small, always here) and uploaded ones, read from the library when first used.

    Uploads stay cached, least recently used first out, while their faces together stay under
    `cache_faces`; a session or a view that holds a part keeps it alive on its own, so evicting it
    here only drops the catalogue's reference. The list of parts comes from the sidecars alone.
    """

    def __init__(self, builtins: dict[str, Workpiece], library: WorkpieceLibrary, cache_faces: int):
        self.builtins = dict(builtins)
        self.library = library
        self.cache_faces = int(cache_faces)
        self._cache: OrderedDict[str, Workpiece] = OrderedDict()
        self._lock = threading.Lock()
        self._loading: dict[str, threading.Lock] = {}
        self.loads = 0  # meshes read from disk, for the tests and benchmarks

    # --- lookups ---------------------------------------------------------------------------------

    def get(self, wid: str, default: Any = None) -> Workpiece | Any:
        """The part, loading an upload from disk on a cache miss; `default` for an unknown or broken id."""
        if wid in self.builtins:
            return self.builtins[wid]
        if wid not in self.library.records:
            return default
        with self._lock:
            if wid in self._cache:
                self._cache.move_to_end(wid)
                return self._cache[wid]
            gate = self._loading.setdefault(wid, threading.Lock())
        with gate:  # one load per part however many requests ask at once
            with self._lock:
                if wid in self._cache:
                    return self._cache[wid]
            try:
                workpiece = self.library.load(wid)
            except (OSError, ValueError, KeyError, TypeError) as exc:
                log.error("uploaded workpiece %s not loaded: %s", wid, exc)
                return default
            finally:
                with self._lock:
                    self._loading.pop(wid, None)
            self.loads += 1
            if wid in self.library.records:  # not deleted while it loaded
                self.put(workpiece)
            return workpiece

    def __getitem__(self, wid: str) -> Workpiece:
        found = self.get(wid)
        if found is None:
            raise KeyError(wid)
        return found

    def __contains__(self, wid: object) -> bool:
        return wid in self.builtins or wid in self.library.records

    def __iter__(self) -> Iterator[str]:
        return iter([*self.builtins, *self.library.records])

    def listings(self) -> list[Any]:
        """Built-ins first, then uploads in the order they came; no mesh is read for this."""
        out: list[Any] = list(self.builtins.values())
        for wid, record in list(self.library.records.items()):
            listing = record.get("listing")
            if listing is None:  # an old sidecar: read the part once, which stores its listing
                if self.get(wid) is None:
                    continue
                listing = record["listing"]
            out.append(PartListing(id=wid, name=str(record["name"]), kind="upload", **listing))
        return out

    def cached_ids(self) -> list[str]:
        with self._lock:
            return list(self._cache)

    # --- changes ---------------------------------------------------------------------------------

    def put(self, workpiece: Workpiece) -> None:
        """Cache an upload (just made, or just read), evicting the least recently used past the face budget."""
        with self._lock:
            self._cache[workpiece.id] = workpiece
            self._cache.move_to_end(workpiece.id)
            evicted = False
            while len(self._cache) > 1 and sum(len(w.mesh.faces) for w in self._cache.values()) > self.cache_faces:
                del self._cache[next(iter(self._cache))]
                evicted = True
        if evicted:
            _release_freed_memory()

    def __setitem__(self, wid: str, workpiece: Workpiece) -> None:
        self.put(workpiece)

    def evict(self, wid: str) -> None:
        """Drop an upload from the cache (it was deleted); its memory goes once nothing else holds it."""
        with self._lock:
            self._cache.pop(wid, None)  # not returned: a reference held here would keep the pages in use
        _release_freed_memory()
