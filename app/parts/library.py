"""Uploaded workpieces on disk: `<data_dir>/workpieces/<id>.stl` + `<id>.json`, written atomically; meshes read when used."""

from __future__ import annotations

import json
import logging
import os
import re
import tempfile
import time
import uuid
from pathlib import Path
from typing import Any

import numpy as np

from sim.config import Placement
from sim.parts.mesh_loading import LoadedMesh, load_user_mesh
from sim.parts.user_workpiece import workpiece_from_mesh
from sim.parts.workpieces import Workpiece

log = logging.getLogger(__name__)

# Ids are ours, never the user's: "up-" + 12 hex digits. Only ids matching this ever become a path.
ID_RE = re.compile(r"^up-[0-9a-f]{12}$")
# No face cap on our own files at start-up beyond what was accepted at upload time.
_RELOAD_MAX_FACES = 10_000_000


def new_id() -> str:
    return "up-" + uuid.uuid4().hex[:12]


def _write_atomic(path: Path, data: bytes) -> None:
    """Temp file in the same folder, fsync, os.replace: a reader sees the old file or the whole new one."""
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=".tmp-", suffix=path.suffix)
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except FileNotFoundError:
            pass
        raise


def listing_of(workpiece: Workpiece) -> dict[str, Any]:
    """What the list of parts shows of a placed part (bounds and default line, mm and deg), kept in its sidecar."""
    return {"bounds_mm": workpiece.bounds_mm, "contour_start_mm": [float(v) for v in workpiece.contour_start_mm],
            "yaw_deg": float(workpiece.yaw_deg), "length_mm": float(workpiece.length_mm)}


class WorkpieceLibrary:
    """The uploaded parts of one data dir.

    Each part is two files: the validated mesh in millimetres *before* placement (binary STL) and a
    JSON sidecar (name, placement, source type, warnings). The sidecar is written last, so it is the
    commit mark: a mesh without its sidecar (a crash mid-upload) is ignored and cleaned up at
    start-up. A deleted part leaves a tombstone `deleted/<id>.json` so that its id keeps meaning
    "deleted" (programs taught on it still refer to it).
    """

    def __init__(self, data_dir: Path):
        self.dir = Path(data_dir) / "workpieces"
        self.deleted_dir = self.dir / "deleted"
        self.dir.mkdir(parents=True, exist_ok=True)
        self.deleted_dir.mkdir(exist_ok=True)
        self.records: dict[str, dict[str, Any]] = {}

    # --- start-up -------------------------------------------------------------------------------

    def load_records(self) -> None:
        """Read every committed part's sidecar (not its mesh: start-up must not grow with the parts stored)."""
        for tmp in self.dir.glob(".tmp-*"):
            tmp.unlink(missing_ok=True)  # a write that never reached os.replace
        for sidecar in sorted(self.dir.glob("up-*.json")):
            wid = sidecar.stem
            if not ID_RE.match(wid):
                continue
            try:
                record = json.loads(sidecar.read_text("utf-8"))
                if not self.mesh_path(wid).is_file():
                    raise OSError("its mesh file is missing")
                self.records[wid] = record
            except (OSError, ValueError) as exc:
                log.error("uploaded workpiece %s not listed: %s", wid, exc)
        for mesh in self.dir.glob("up-*.stl"):
            if mesh.stem not in self.records and not (self.dir / f"{mesh.stem}.json").exists():
                mesh.unlink(missing_ok=True)  # an upload that crashed before its sidecar

    def load(self, wid: str) -> Workpiece:
        """The part rebuilt from its files (parse, place, ray grid: ~1 s for 400k faces); OSError/ValueError if broken."""
        record = self.records[wid]
        loaded = load_user_mesh(self.mesh_path(wid).read_bytes(), "stl", units="mm", max_faces=_RELOAD_MAX_FACES)
        p = record["placement"]
        placement = Placement(x_mm=float(p["x_mm"]), y_mm=float(p["y_mm"]), yaw_deg=float(p["yaw_deg"]))
        workpiece = workpiece_from_mesh(loaded, placement, workpiece_id=wid, name=str(record["name"]))
        if "listing" not in record:  # a sidecar from before listings were stored: add it once
            record["listing"] = listing_of(workpiece)
            _write_atomic(self._sidecar(wid), json.dumps(record, indent=1).encode("utf-8"))
        return workpiece

    # --- files ----------------------------------------------------------------------------------

    def mesh_path(self, wid: str) -> Path:
        if not ID_RE.match(wid):
            raise ValueError(f"not an uploaded workpiece id: {wid!r}")
        return self.dir / f"{wid}.stl"

    def _sidecar(self, wid: str) -> Path:
        return self.dir / f"{self.mesh_path(wid).stem}.json"

    # --- changes --------------------------------------------------------------------------------

    def add(self, loaded: LoadedMesh, placement: Placement, name: str) -> tuple[Workpiece, dict[str, Any]]:
        """Place, persist and return the new part; PartOutOfReach if placed out of reach, and then nothing is written."""
        wid = new_id()
        # The stored STL holds float32 vertices: round to float32 now, so the part taught right after
        # the upload is bit-for-bit the part rebuilt from the file after a restart.
        mesh = loaded.mesh.copy()
        mesh.vertices = np.asarray(mesh.vertices, dtype=np.float32).astype(np.float64)
        loaded = LoadedMesh(mesh=mesh, faces=len(mesh.faces), bounds_mm=loaded.bounds_mm, sha256=loaded.sha256,
                            file_type=loaded.file_type, units=loaded.units, warnings=list(loaded.warnings))
        workpiece = workpiece_from_mesh(loaded, placement, workpiece_id=wid, name=name)  # reach check first
        record = {
            "id": wid,
            "name": name,
            "placement": {"x_mm": placement.x_mm, "y_mm": placement.y_mm, "yaw_deg": placement.yaw_deg},
            "source": {"file_type": loaded.file_type, "units": loaded.units, "sha256": loaded.sha256},
            "faces": int(len(mesh.faces)),
            "warnings": list(loaded.warnings),
            "created_at": time.time(),
            "listing": listing_of(workpiece),  # so the list of parts never needs the mesh
        }
        stl = mesh.export(file_type="stl")
        try:
            _write_atomic(self.mesh_path(wid), stl)
            _write_atomic(self._sidecar(wid), json.dumps(record, indent=1).encode("utf-8"))
        except BaseException:
            self.mesh_path(wid).unlink(missing_ok=True)
            raise
        self.records[wid] = record
        return workpiece, record

    def delete(self, wid: str, programs_kept: int) -> dict[str, Any]:
        """Remove the part's files (sidecar first: the uncommit), leaving a tombstone with its name."""
        record = self.records.pop(wid)
        tomb = {"id": wid, "name": record["name"], "deleted_at": time.time(), "programs_kept": programs_kept}
        _write_atomic(self.deleted_dir / f"{self.mesh_path(wid).stem}.json", json.dumps(tomb).encode("utf-8"))
        self._sidecar(wid).unlink(missing_ok=True)
        self.mesh_path(wid).unlink(missing_ok=True)
        return tomb

    def tombstone(self, wid: str) -> dict[str, Any] | None:
        """The record of a deleted part, or None."""
        if not ID_RE.match(wid):
            return None
        path = self.deleted_dir / f"{wid}.json"
        try:
            return json.loads(path.read_text("utf-8"))
        except (OSError, ValueError):
            return None


__all__ = ["ID_RE", "WorkpieceLibrary", "listing_of", "new_id"]
