"""Playback sessions: a stored program replayed by sim.playback in the session manager, watched like a teaching run."""

from __future__ import annotations

import math
from typing import Any, Callable

import numpy as np

from sim.config import TeachConfig
from sim.metrics import tracking_metrics
from sim.playback import PLAYBACK_MODES, PlaybackSession
from sim.robot import SENSOR_SITES
from sim.parts.workpieces import make_builtin

PLAYBACK_FORMAT = "contour-teach/playback@1"


class PlaybackRefused(ValueError):
    """A program that cannot be played back here (API: 422); the message says why."""


def playback_document(doc: dict[str, Any], lookup: Callable[[str], Any]) -> tuple[dict[str, Any], TeachConfig, Any]:
    """The document with its part spelled out (id and placement), its teaching parameters checked, and
    the part to play it on: a built-in placed as taught, or the uploaded part from the catalogue."""
    params = dict(doc.get("params") or {})
    wp = doc.get("workpiece") or {}
    wid = wp.get("id") or params.get("workpiece_id") or "semicircle"
    known = lookup(wid)
    if known is None:
        raise PlaybackRefused(f"the program was taught on workpiece {wid!r}, which is not here (deleted, or "
                              "from another installation); upload the part again and teach it, or export "
                              "this program's knots")
    placement = wp.get("placement") or params.get("placement") or {}
    params.update(workpiece_id=wid, placement=placement)
    config = TeachConfig.from_dict(params)  # ConfigError (422) names a bad field
    p = config.placement
    if getattr(known, "kind", "builtin") == "upload":
        workpiece = known  # placed at upload, like when it was taught
        placed = {**wp, "id": wid}
    else:
        workpiece = make_builtin(wid, p)
        placed = {**wp, "id": wid, "placement": {"x_mm": p.x_mm, "y_mm": p.y_mm, "yaw_deg": p.yaw_deg}}
    return {**doc, "workpiece": placed}, config, workpiece


class ViewedPlayback(PlaybackSession):
    """PlaybackSession with what the session manager and the viewer read from a teaching engine.

    Played knots also carry the fields of a taught one, for the played path: `surface_z_mm` (actual
    TCP z minus SR), `truth_z_mm` (the part under the actual TCP), `error_mm`, `s_mm` and `mode`,
    so the page's plots and the viewer's trace work unchanged and the run has metrics of its own.
    """

    def __init__(self, doc: dict[str, Any], config: TeachConfig, mode: str, speed_pct: float,
                 on_frame: Callable[[Any], None] | None = None, workpiece: Any = None):
        super().__init__(doc, workpiece=workpiece, mode=mode, speed_pct=speed_pct, on_frame=on_frame,
                         physics=config.physics)
        self.start_xy, self.yaw_deg = self.workpiece.line_of(config.path.start_mm, config.path.yaw_deg)
        self._switch_mm = (self.tool.sr_mm, self.tool.sr_mm - self.tool.sdd_mm)  # sensor 1, sensor 2 switch distances
        self._sensor_ids = [self.model.sensor(f"range{k}").id for k in (1, 2)]
        self._site_ids = [self.model.site(s).id for s in SENSOR_SITES]

    def step(self) -> dict[str, Any] | None:
        played = super().step()
        if played is not None:  # filled in before the manager copies the list
            taught = self.taught[self.index - 1]
            yaw = math.radians(self.yaw_deg)
            s_mm = ((played["x_mm"] - self.start_xy[0]) * math.cos(yaw)
                    + (played["y_mm"] - self.start_xy[1]) * math.sin(yaw))
            surface = played["z_mm"] - self.tool.sr_mm
            truth = float(self.workpiece.height_mm(played["x_mm"], played["y_mm"]))
            played.update(s_mm=s_mm, surface_z_mm=surface, truth_z_mm=truth, error_mm=truth - surface,
                          mode=taught.get("mode", "playback"))
        return played

    def _ranges_mm(self) -> list[float]:
        return [float(self.data.sensordata[self.model.sensor_adr[sid]]) * 1000.0 for sid in self._sensor_ids]

    @property
    def s1(self) -> bool:
        d = self._ranges_mm()[0]
        return 0.0 <= d <= self._switch_mm[0]

    @property
    def s2(self) -> bool:
        d = self._ranges_mm()[1]
        return 0.0 <= d <= self._switch_mm[1]

    def beams_mm(self) -> list[tuple[np.ndarray, np.ndarray, bool]]:
        """Both sensor beams like the teaching engine's: start, end (hit or switch distance) [mm], on."""
        out = []
        for dist, switch, site in zip(self._ranges_mm(), self._switch_mm, self._site_ids):
            start = self.data.site_xpos[site] * 1000.0
            direction = self.data.site_xmat[site].reshape(3, 3)[:, 2]
            length = dist if 0.0 <= dist <= 2.0 * self.tool.sr_mm else switch
            out.append((start, start + direction * length, 0.0 <= dist <= switch))
        return out

    def document(self) -> dict[str, Any]:
        """The run's result: the played knots, their metrics against the part and the knot deviation."""
        k = self.knots
        return {
            "format": PLAYBACK_FORMAT,
            "mode": self.mode,
            "knots": k,
            "metrics": tracking_metrics([q["truth_z_mm"] for q in k], [q["surface_z_mm"] for q in k],
                                        [q["s_mm"] for q in k]),
            "deviation": self.deviation(),
            "fault": self.fault,
            "sim_time_s": self.time_s,
        }


def start_playback(manager: Any, program_id: str, doc: dict[str, Any], mode: str, speed: float,
                   speed_pct: float) -> Any:
    """Register and start a `playback` session of the manager; returns the ManagedSession."""
    if mode not in PLAYBACK_MODES:
        raise PlaybackRefused(f"mode must be one of {tuple(PLAYBACK_MODES)}, not {mode!r}")
    if not doc.get("knots"):
        raise PlaybackRefused("the program has no knots to play back")
    played_doc, config, workpiece = playback_document(doc, manager.lookup_workpiece)
    params = {"program_id": program_id, "mode": mode, "speed_pct": speed_pct}

    def engine_factory(on_frame: Callable[[Any], None]) -> ViewedPlayback:
        return ViewedPlayback(played_doc, config, mode, speed_pct, on_frame=on_frame, workpiece=workpiece)

    session = manager.add(params, config, workpiece, speed, kind="playback", engine_factory=engine_factory)
    return manager.start(session.id)
