"""Playback: the taught knots replayed on the simulated arm under physics, like a V+ part program.

`joint` mode moves joint-space cubic segments knot to knot (like MOVE); `linear` mode moves the TCP
on straight lines (like MOVES), solving IK at every physics step. The arm comes to rest at each knot
and its TCP (from the simulated joints) is compared with the taught one: `deviation` gives the
largest and the rms distance [mm]. In `linear` mode `path_max_mm` is the largest distance of the TCP
from the straight segment while moving (sampled every frame).
"""

from __future__ import annotations

import math
from typing import Any, Callable

import numpy as np

from sim.config import COBRA_S600, PhysicsConfig, Placement, ToolConfig
from sim.kinematics import UnreachableError, fk, ik
from sim.motion import ArmDriver, PROFILES, move_duration_s
from sim.robot import build_scene, home_data, qpos_from_joints
from sim.parts.workpieces import Workpiece, make_builtin
from sim.errors import PlaybackError  # noqa: F401 (re-exported: raised here, imported from here)

# How playback moves between knots, with one line each (the API, the CLI and the page list these).
PLAYBACK_MODES: dict[str, str] = {
    "joint": "cubic joint-space segments between the knots (V+ MOVE)",
    "linear": "straight lines between the knots (V+ MOVES)",
}
APPRO_MM = 50.0




def workpiece_for(doc: dict[str, Any]) -> Workpiece:
    """The built-in part a path document was taught on, at its placement."""
    wp = doc.get("workpiece") or {}
    pl = wp.get("placement") or {}
    return make_builtin(wp.get("id", "semicircle"), Placement(**{k: float(v) for k, v in pl.items()}))


class PlaybackArm:
    """The simulated arm as a controller drives it: joint-interpolated moves and straight flange lines, under physics.

    Poses are the flange's [x_mm, y_mm, z_mm, yaw_deg]; a move comes to rest before it returns. This
    is what the playback engine and the V+ interpreter move the arm with."""

    def __init__(self, model, data, physics: PhysicsConfig = PhysicsConfig()):
        self.driver = ArmDriver(model, data, physics)

    def joints(self) -> np.ndarray:
        """Measured joints [j1_deg, j2_deg, j3_mm, j4_deg] (the controller's HERE)."""
        return self.driver.joints()

    @property
    def time_s(self) -> float:
        return float(self.driver.data.time)

    def move_joint(self, q_goal: np.ndarray, speed_frac: float = 1.0, min_duration_s: float = 0.0,
                   on_frame: Callable[[float], None] | None = None) -> None:
        """Joint-interpolated (MOVE): cubic joint segments at speed_frac of the joint limits, at least min_duration_s."""
        self.driver.move_joints(q_goal, on_frame, "cubic", speed_frac, min_duration_s)

    def move_line(self, start: np.ndarray, goal: np.ndarray, speed_frac: float = 1.0, min_duration_s: float = 0.0,
                  elbow: int | None = None, on_frame: Callable[[float], None] | None = None,
                  flange_of: Callable[[np.ndarray], np.ndarray] | None = None) -> None:
        """A straight line (MOVES) from pose `start` to `goal`: IK at every physics step along a cubic-timed
        segment, in one elbow. The poses are the flange's, or the TCP's with `flange_of` mapping a TCP pose
        to its flange pose. Timed by its joint-space extent at speed_frac (so no joint exceeds its limits),
        and no shorter than min_duration_s."""
        flange_of = flange_of or (lambda pose: pose)
        q0 = self.driver.joints()
        q1 = ik(flange_of(goal), q0, COBRA_S600, elbow)
        duration = max(min_duration_s, move_duration_s(qpos_from_joints(q1) - qpos_from_joints(q0), profile="cubic",
                                                       speed_frac=speed_frac))
        n = int(math.ceil(duration / self.driver.dt))
        s = PROFILES["cubic"](np.arange(1, n + 1) / n)
        ref = np.empty((n, 4))
        q = q0
        for i, si in enumerate(s):
            q = ik(flange_of(start + si * (goal - start)), q, COBRA_S600, elbow)
            ref[i] = qpos_from_joints(q)
        self.driver.track(ref, on_frame)


class PlaybackSession:
    """Replays a path document's knots; step() goes to the next knot, run() to the end."""

    def __init__(self, doc: dict[str, Any], workpiece: Workpiece | None = None, mode: str = "joint",
                 speed_pct: float = 100.0, on_frame: Callable[["PlaybackSession"], None] | None = None,
                 physics: PhysicsConfig = PhysicsConfig()):
        if mode not in PLAYBACK_MODES:
            raise PlaybackError(f"mode must be one of {tuple(PLAYBACK_MODES)}, not {mode!r}")
        if not 1.0 <= float(speed_pct) <= 100.0:
            raise PlaybackError(f"speed_pct {speed_pct!r} out of range; allowed 1 to 100")
        self.taught = list(doc.get("knots") or [])
        if not self.taught:
            raise PlaybackError("the program has no knots to play back")
        tool_d = (doc.get("params") or {}).get("tool") or {}
        self.tool = ToolConfig(**{k: tool_d[k] for k in ("sdd_mm", "dx_mm", "sr_mm", "preset", "length_mm",
                                                         "sensor_radius_mm") if k in tool_d})
        self.workpiece = workpiece if workpiece is not None else workpiece_for(doc)
        self.model = build_scene(self.workpiece.mesh, tool=self.tool, physics=physics)
        self.data = home_data(self.model)
        self.arm = PlaybackArm(self.model, self.data, physics)
        self.driver = self.arm.driver
        self.mode, self.speed_frac = mode, float(speed_pct) / 100.0
        self.on_frame = on_frame
        self.index = -1  # -1: not yet at the approach point above knot 0
        self.knots: list[dict[str, Any]] = []  # the played knots: taught and actual TCP, deviation
        self.phase = "approach"
        self.fault: str | None = None
        self._path_max = 0.0
        self._segment: tuple[np.ndarray, np.ndarray] | None = None

    @property
    def done(self) -> bool:
        return self.phase == "done"

    @property
    def progress(self) -> float:
        return min(1.0, (self.index + 1) / (len(self.taught) + 1)) if not self.done else 1.0

    @property
    def time_s(self) -> float:
        return float(self.data.time)

    def tcp_pose_mm(self) -> np.ndarray:
        flange = fk(self.driver.joints())
        return flange - np.array([0.0, 0.0, self.tool.length_mm, 0.0])

    def step(self) -> dict[str, Any] | None:
        if self.done:
            return None
        try:
            return self._step()
        except (UnreachableError, RuntimeError) as e:
            self.fault = str(e)
            self.phase = "done"
            return None

    def run(self) -> dict[str, Any]:
        while not self.done:
            self.step()
        return self.result()

    def deviation(self) -> dict[str, float] | None:
        if not self.knots:
            return None
        d = np.array([k["deviation_mm"] for k in self.knots])
        out = {"max_mm": float(d.max()), "rms_mm": float(math.sqrt(float(np.mean(d ** 2)))), "n": int(d.size)}
        if self.mode == "linear":
            out["path_max_mm"] = float(self._path_max)
        return out

    def result(self) -> dict[str, Any]:
        return {"mode": self.mode, "knots": self.knots, "deviation": self.deviation(), "fault": self.fault,
                "sim_time_s": self.time_s}

    # --- internals -----------------------------------------------------------------------------

    def _pose(self, k: dict[str, Any], up_mm: float = 0.0) -> np.ndarray:
        return np.array([k["x_mm"], k["y_mm"], k["z_mm"] + up_mm, k["yaw_deg"]])

    def _flange(self, tcp: np.ndarray) -> np.ndarray:
        return tcp + np.array([0.0, 0.0, self.tool.length_mm, 0.0])

    def _step(self) -> dict[str, Any] | None:
        if self.index == -1:  # APPRO: above the first knot
            q = ik(self._flange(self._pose(self.taught[0], APPRO_MM)), self.driver.joints(), COBRA_S600)
            self.driver.move_joints(q, self._frame_cb(), "cubic", self.speed_frac)
            self.index = 0
            self.phase = "playing"
            return None
        if self.index >= len(self.taught):  # DEPART
            tcp = self.tcp_pose_mm() + np.array([0.0, 0.0, APPRO_MM, 0.0])
            self.driver.move_joints(ik(self._flange(tcp), self.driver.joints(), COBRA_S600), self._frame_cb(),
                                    "cubic", self.speed_frac)
            self.phase = "done"
            return None
        k = self.taught[self.index]
        target = self._pose(k)
        if self.mode == "joint" or self.index == 0:
            q = ik(self._flange(target), self.driver.joints(), COBRA_S600)
            self.driver.move_joints(q, self._frame_cb(), "cubic", self.speed_frac)
        else:
            self._move_linear(self.tcp_pose_mm(), target)
        actual = self.tcp_pose_mm()
        dev = float(np.linalg.norm(actual[:3] - target[:3]))
        played = {"i": k.get("i", self.index), "taught": {"x_mm": target[0], "y_mm": target[1], "z_mm": target[2],
                                                       "yaw_deg": target[3]},
                  "x_mm": float(actual[0]), "y_mm": float(actual[1]), "z_mm": float(actual[2]),
                  "yaw_deg": float(actual[3]), "deviation_mm": dev, "t_s": self.time_s}
        self.knots.append(played)
        self.index += 1
        return played

    def _move_linear(self, start: np.ndarray, goal: np.ndarray) -> None:
        """A straight TCP line (MOVES)."""
        self._segment = (start[:3].copy(), goal[:3].copy())
        self.arm.move_line(start, goal, self.speed_frac, on_frame=self._frame_linear, flange_of=self._flange)
        self._segment = None

    def _frame_linear(self, t: float) -> None:
        a, b = self._segment
        p = self.tcp_pose_mm()[:3]
        ab = b - a
        u = float(np.clip(np.dot(p - a, ab) / max(float(np.dot(ab, ab)), 1e-12), 0.0, 1.0))
        self._path_max = max(self._path_max, float(np.linalg.norm(p - (a + u * ab))))
        if self.on_frame is not None:
            self.on_frame(self)

    def _frame_cb(self):
        if self.on_frame is None:
            return None
        return lambda _t: self.on_frame(self)
