"""Runs a parsed V+ program on an arm: the simulated Cobra under physics (PlaybackArm), or kinematics only (to import it).

Semantics of the subset (V+ Language Reference, as far as a 4-axis SCARA needs it):
- a location is a 4x4 transform of the TCP in the robot base frame; the flange is location : TOOL^-1,
  and its z axis must point straight down (pitch 180) or the arm cannot take it;
- MOVE / APPRO / DEPART are joint-interpolated, MOVES / APPROS / DEPARTS straight lines of the TCP;
  APPRO loc, d goes to d mm back along the tool's z from loc; DEPART d leaves the current destination so;
- LEFTY / RIGHTY choose the elbow of the next joint-interpolated motion (RIGHTY: J2 >= 0); a straight
  line keeps the elbow it starts in;
- SPEED v sets a percentage of the joint speed limits, SPEED v MMPS the TCP's peak speed [mm/s] (a
  second value, the rotation percentage, scales the joint limits); without ALWAYS for the next motion only;
- every motion ends at rest; what was reached is the measured joints (HERE) through FK and TOOL.
The monitor speed, blending of consecutive motions and any I/O are not modelled.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np

from sim.config import COBRA_S600, RobotConfig
from sim.errors import JointLimitError, SettleTimeout, UnreachableError, VplusError
from sim.exports.vplus.locations import decompose, flange_location, pose_of_location, trans6
from sim.exports.vplus.parser import (Assign, Binary, Break, Compose, Config, Declare, Expr, For, LocExpr, Motion, Null,
                                      Num, Program, SetLoc, Speed, Statement, Tool, Trans, Unary, Var)
from sim.kinematics import fk, ik, limit_violation, wrap_deg
from sim.motion import PROFILE_PEAKS, move_duration_s
from sim.path import Knot
from sim.robot import qpos_from_joints
from sim.transforms import trans

MAX_STATEMENTS = 1_000_000
MAX_MOTIONS = 20_000
MAX_MOTION_S = 120.0
MAX_MMPS = 10_000.0
_CUBIC_PEAK = PROFILE_PEAKS["cubic"][0]  # peak / mean speed of the cubic profile the arm follows


class Arm(Protocol):
    """What the interpreter moves: flange poses [x_mm, y_mm, z_mm, yaw_deg], joints [deg, deg, mm, deg]."""

    def joints(self) -> np.ndarray: ...

    @property
    def time_s(self) -> float: ...

    def move_joint(self, q_goal: np.ndarray, speed_frac: float = 1.0, min_duration_s: float = 0.0) -> None: ...

    def move_line(self, start: np.ndarray, goal: np.ndarray, speed_frac: float = 1.0, min_duration_s: float = 0.0,
                  elbow: int | None = None, flange_of: Any = None) -> None: ...


class KinematicArm:
    """An arm without physics: joints jump to each goal; a straight line is checked every millimetre for limits."""

    def __init__(self, q_start: np.ndarray, robot: RobotConfig = COBRA_S600, max_samples: int = 2_000_000):
        self.q = np.asarray(q_start, dtype=float).copy()
        self.robot = robot
        self._t = 0.0
        self.samples_left = max_samples  # IK solutions along straight lines: bounds the time a program can take

    def joints(self) -> np.ndarray:
        return self.q.copy()

    @property
    def time_s(self) -> float:
        return self._t

    def move_joint(self, q_goal, speed_frac=1.0, min_duration_s=0.0) -> None:
        self._t += max(min_duration_s, move_duration_s(qpos_from_joints(q_goal) - qpos_from_joints(self.q),
                                                       self.robot, "cubic", speed_frac))
        self.q = np.asarray(q_goal, dtype=float).copy()

    def move_line(self, start, goal, speed_frac=1.0, min_duration_s=0.0, elbow=None, flange_of=None) -> None:
        flange_of = flange_of or (lambda pose: pose)
        n = max(1, math.ceil(float(np.linalg.norm(goal[:3] - start[:3]))))  # the reach bounds it (~1200)
        self.samples_left -= n
        if self.samples_left < 0:
            raise VplusError(0, "limit", "the straight lines add up to more than this run checks; split the program")
        q = self.q
        for u in np.arange(1, n + 1) / n:
            q = ik(flange_of(start + u * (goal - start)), q, self.robot, elbow)
        self.move_joint(q, speed_frac, min_duration_s)


@dataclass
class Reached:
    """One motion's destination and where the arm came to rest: TCP poses in the base frame [mm, deg]."""

    line: int
    verb: str
    target: list[float]  # TRANS(x, y, z, yaw, pitch, roll) of the TCP location commanded
    target_pose: list[float]  # the TCP [x_mm, y_mm, z_mm, yaw_deg]
    reached_pose: list[float]
    joints: list[float]
    deviation_mm: float
    t_s: float

    def to_dict(self) -> dict[str, Any]:
        return {"line": self.line, "verb": self.verb, "target": self.target, "target_pose": self.target_pose,
                "reached_pose": self.reached_pose, "joints": self.joints, "deviation_mm": self.deviation_mm,
                "t_s": self.t_s}


@dataclass
class RunReport:
    """What a run did: every motion's destination and rest pose, and the fault that stopped it (None: it ran to .END)."""

    program: str
    reached: list[Reached] = field(default_factory=list)
    fault: VplusError | None = None
    sim_time_s: float = 0.0

    def deviation(self, verbs: tuple[str, ...] | None = None) -> dict[str, float] | None:
        """Largest and rms distance of the rest poses from their locations [mm], and the J3 range [mm]."""
        rows = [r for r in self.reached if verbs is None or r.verb in verbs]
        if not rows:
            return None
        d = np.array([r.deviation_mm for r in rows])
        j3 = [r.joints[2] for r in rows]
        return {"n": int(d.size), "max_mm": float(d.max()), "rms_mm": float(math.sqrt(float(np.mean(d ** 2)))),
                "j3_min_mm": float(min(j3)), "j3_max_mm": float(max(j3))}

    def from_knots(self, knots: list[Knot]) -> dict[str, float] | None:
        """Each taught knot's distance from the path the arm took (the polyline through the MOVE/MOVES rest
        poses) [mm]: the deviation of what ran from what was taught, fitted or not."""
        pts = np.array([r.reached_pose[:3] for r in self.reached if r.verb in ("MOVE", "MOVES")])
        if len(pts) == 0 or not knots:
            return None
        a, ab = pts[:-1], np.diff(pts, axis=0)
        d = []
        for k in knots:
            q = np.array([k.x_mm, k.y_mm, k.z_mm], dtype=float)
            if len(pts) == 1:
                d.append(float(np.linalg.norm(q - pts[0])))
                continue
            u = np.clip(np.einsum("ij,ij->i", q - a, ab) / np.maximum(np.einsum("ij,ij->i", ab, ab), 1e-12), 0, 1)
            d.append(float(np.min(np.linalg.norm(a + u[:, None] * ab - q, axis=1))))
        arr = np.array(d)
        return {"n": int(arr.size), "max_mm": float(arr.max()), "rms_mm": float(math.sqrt(float(np.mean(arr ** 2))))}

    def to_dict(self) -> dict[str, Any]:
        return {"program": self.program, "reached": [r.to_dict() for r in self.reached],
                "deviation": self.deviation(), "fault": None if self.fault is None else str(self.fault),
                "sim_time_s": self.sim_time_s}


@dataclass
class _SpeedSetting:
    value: float = 100.0
    rotation: float | None = None
    mmps: bool = False


class Interpreter:
    """Executes one Program on an Arm; run() returns the RunReport (its `fault` says where and why it stopped)."""

    def __init__(self, program: Program, arm: Arm, robot: RobotConfig = COBRA_S600,
                 max_statements: int = MAX_STATEMENTS, max_motions: int = MAX_MOTIONS):
        self.program, self.arm, self.robot = program, arm, robot
        self.max_statements, self.max_motions = max_statements, max_motions
        self.kinds: dict[str, str] = {}  # name -> REAL | LOC
        self.sizes: dict[str, int | None] = {}
        self.values: dict[str, Any] = {}  # scalars, or dict index -> value for arrays
        self.tool = np.eye(4)
        self.speed = _SpeedSetting()
        self.next_speed: _SpeedSetting | None = None
        self.elbow_request: int | None = None
        self.destination: np.ndarray | None = None  # the TCP location of the last motion (V+ DEST)
        self.report = RunReport(program.name)
        self._executed = 0

    def run(self) -> RunReport:
        try:
            self._block(self.program.body)
        except VplusError as exc:
            self.report.fault = exc
        self.report.sim_time_s = float(self.arm.time_s)
        return self.report

    # --- statements ---------------------------------------------------------------------------

    def _block(self, body: list[Statement]) -> None:
        for stmt in body:
            self._executed += 1
            if self._executed > self.max_statements:
                raise VplusError(stmt.line, "limit", f"over {self.max_statements} statements executed; "
                                 "is a FOR loop endless?")
            self._statement(stmt)

    def _statement(self, stmt: Statement) -> None:
        line = stmt.line
        if isinstance(stmt, Declare):
            for name, size in stmt.names:
                if name in self.kinds and self.kinds[name] != stmt.kind:
                    raise VplusError(line, "syntax", f"{name} is already declared as {self.kinds[name]}")
                self.kinds[name], self.sizes[name] = stmt.kind, size
        elif isinstance(stmt, SetLoc):
            self._store(stmt.target, self._location(stmt.value, line), "LOC", line)
        elif isinstance(stmt, Assign):
            self._store(stmt.target, self._real(stmt.value, line), "REAL", line)
        elif isinstance(stmt, Tool):
            self.tool = self._location(stmt.value, line)
        elif isinstance(stmt, Speed):
            setting = self._speed(stmt)
            if stmt.always:
                self.speed, self.next_speed = setting, None
            else:
                self.next_speed = setting
        elif isinstance(stmt, Config):
            self.elbow_request = 1 if stmt.elbow == "RIGHTY" else -1
        elif isinstance(stmt, Break):
            pass  # every motion already ends at rest
        elif isinstance(stmt, For):
            self._for(stmt)
        elif isinstance(stmt, Motion):
            self._motion(stmt)
        else:  # the parser makes nothing else
            raise VplusError(line, "unknown statement", f"{type(stmt).__name__}")

    def _for(self, stmt: For) -> None:
        start, stop = self._real(stmt.start, stmt.line), self._real(stmt.stop, stmt.line)
        step = 1.0 if stmt.step is None else self._real(stmt.step, stmt.line)
        if step == 0:
            raise VplusError(stmt.line, "syntax", "FOR ... STEP 0 never ends")
        v = start
        while (v <= stop + 1e-9) if step > 0 else (v >= stop - 1e-9):
            self._store(stmt.var, v, "REAL", stmt.line)
            self._block(stmt.body)
            v += step

    def _speed(self, stmt: Speed) -> _SpeedSetting:
        value = self._real(stmt.value, stmt.line)
        rotation = None if stmt.rotation is None else self._real(stmt.rotation, stmt.line)
        hi = MAX_MMPS if stmt.mmps else 100.0
        if not 0 < value <= hi:
            raise VplusError(stmt.line, "limit", f"SPEED {value:g}{' MMPS' if stmt.mmps else ''}: give more than 0 "
                             f"and at most {hi:g}{' mm/s' if stmt.mmps else ' %'}")
        if rotation is not None and not 0 < rotation <= 100:
            raise VplusError(stmt.line, "limit", f"rotation speed {rotation:g}: give a percentage above 0, at most 100")
        return _SpeedSetting(value, rotation, stmt.mmps)

    # --- motions ------------------------------------------------------------------------------

    def _motion(self, stmt: Motion) -> None:
        line = stmt.line
        if len(self.report.reached) >= self.max_motions:
            raise VplusError(line, "limit", f"over {self.max_motions} motions; split the program")
        q_now = self.arm.joints()
        here = flange_location(fk(q_now, self.robot)) @ self.tool
        if stmt.verb in ("DEPART", "DEPARTS"):
            base = self.destination if self.destination is not None else here
            target = base @ trans(0.0, 0.0, -self._real(stmt.distance, line))
        else:
            target = self._location(stmt.location, line)
            if stmt.verb in ("APPRO", "APPROS"):
                target = target @ trans(0.0, 0.0, -self._real(stmt.distance, line))
        tool_inv = np.linalg.inv(self.tool)
        try:
            goal = pose_of_location(target @ tool_inv)
        except UnreachableError as exc:
            raise VplusError(line, "unreachable", f"{_shown(target)}: {exc}") from None
        q_start = np.array(fk(q_now, self.robot))
        goal[3] = q_start[3] + wrap_deg(goal[3] - q_start[3])  # the short way round, as J4 would turn
        speed = self.next_speed or self.speed
        self.next_speed = None
        elbow = self._current_elbow(q_now) if stmt.straight else self.elbow_request
        try:
            q_goal = ik(goal, q_now, self.robot, elbow)
            min_s = self._min_duration_s(speed, np.linalg.norm(target[:3, 3] - here[:3, 3]), line)
            frac = self._speed_frac(speed)
            if stmt.straight:
                # The TCP moves on the straight line (its yaw turning evenly); IK needs the flange under it.
                try:
                    tcp_start, tcp_goal = pose_of_location(here), pose_of_location(target)
                except UnreachableError:
                    raise VplusError(line, "unreachable", f"{_shown(target)}: a straight line with a tilted TOOL is "
                                     "not in the subset this interpreter runs; use MOVE") from None
                tcp_goal[3] = tcp_start[3] + wrap_deg(tcp_goal[3] - tcp_start[3])

                # TOOL turns about z by a constant: the flange's yaw is the TCP's plus it (no wrap mid-line).
                yaw_offset = wrap_deg(goal[3] - tcp_goal[3])

                def flange_of(tcp_pose: np.ndarray) -> np.ndarray:
                    pose = pose_of_location(flange_location(tcp_pose) @ tool_inv)
                    pose[3] = tcp_pose[3] + yaw_offset
                    return pose

                self.arm.move_line(tcp_start, tcp_goal, frac, min_s, elbow, flange_of=flange_of)
            else:
                self.arm.move_joint(q_goal, frac, min_s)
        except JointLimitError as exc:
            raise VplusError(line, "joint limit", f"{_shown(target)}: {exc}") from None
        except UnreachableError as exc:
            raise VplusError(line, "unreachable", f"{_shown(target)}: {exc}") from None
        except SettleTimeout as exc:
            raise VplusError(line, "settle", str(exc)) from None
        except VplusError as exc:
            if exc.line:
                raise
            raise VplusError(line, exc.kind, exc.reason) from None  # the arm's limit, at this line
        if not stmt.straight:
            self.elbow_request = None
        q = self.arm.joints()
        why = limit_violation(q, self.robot, tol=1e-3)
        if why is not None:
            raise VplusError(line, "joint limit", why)
        self.destination = target
        reached = flange_location(fk(q, self.robot)) @ self.tool
        self.report.reached.append(Reached(
            line=line, verb=stmt.verb, target=[float(v) for v in decompose(target)],
            target_pose=[float(v) for v in _tcp_pose(target)], reached_pose=[float(v) for v in _tcp_pose(reached)],
            joints=[float(v) for v in q], deviation_mm=float(np.linalg.norm(reached[:3, 3] - target[:3, 3])),
            t_s=float(self.arm.time_s)))

    def _current_elbow(self, q: np.ndarray) -> int | None:
        if abs(q[1]) < 1e-6:
            return None
        return 1 if q[1] > 0 else -1

    def _speed_frac(self, speed: _SpeedSetting) -> float:
        if speed.mmps:
            return 1.0 if speed.rotation is None else speed.rotation / 100.0
        return speed.value / 100.0

    def _min_duration_s(self, speed: _SpeedSetting, distance_mm: float, line: int) -> float:
        """The TCP's peak speed kept at SPEED v MMPS (the profile's peak is _CUBIC_PEAK times its mean)."""
        if not speed.mmps:
            return 0.0
        duration = _CUBIC_PEAK * float(distance_mm) / speed.value
        if duration > MAX_MOTION_S:
            raise VplusError(line, "limit", f"at SPEED {speed.value:g} MMPS this {distance_mm:.1f} mm motion takes "
                             f"{duration:.0f} s; at most {MAX_MOTION_S:g} s per motion are simulated")
        return duration

    # --- values -------------------------------------------------------------------------------

    def _store(self, target: Var, value: Any, kind: str, line: int) -> None:
        known = self.kinds.get(target.name)
        if known is not None and known != kind:
            raise VplusError(line, "syntax", f"{target.name} is a {known} variable, not a {kind}")
        self.kinds.setdefault(target.name, kind)
        if target.index is None:
            if self.sizes.get(target.name) is not None:
                raise VplusError(line, "syntax", f"{target.name} is an array; give an index: {target.name}[i]")
            self.values[target.name] = value
            return
        idx = self._index(target, line)
        slot = self.values.setdefault(target.name, {})
        if not isinstance(slot, dict):
            raise VplusError(line, "syntax", f"{target.name} is not an array")
        if len(slot) >= MAX_STATEMENTS:
            raise VplusError(line, "limit", f"{target.name} holds too many elements")
        slot[idx] = value

    def _index(self, var: Var, line: int) -> int:
        v = self._real(var.index, line)
        if not float(v).is_integer():
            raise VplusError(line, "syntax", f"{var.name}[{v:g}]: an index is a whole number")
        idx = int(v)
        size = self.sizes.get(var.name)
        if idx < 0 or (size is not None and idx > size):
            limit = f"0 to {size}" if size is not None else "0 or more"
            raise VplusError(line, "syntax", f"{var.name}[{idx}] is outside the array ({limit})")
        return idx

    def _fetch(self, var: Var, kind: str, line: int) -> Any:
        known = self.kinds.get(var.name)
        if known is not None and known != kind:
            raise VplusError(line, "syntax", f"{var.name} is a {known} variable, not a {kind}")
        if var.name not in self.values:
            raise VplusError(line, "undefined", f"{var.name} has no value; SET it (or assign it) first")
        value = self.values[var.name]
        if var.index is None:
            if isinstance(value, dict):
                raise VplusError(line, "syntax", f"{var.name} is an array; give an index: {var.name}[i]")
            return value
        if not isinstance(value, dict):
            raise VplusError(line, "syntax", f"{var.name} is not an array")
        idx = self._index(var, line)
        if idx not in value:
            raise VplusError(line, "undefined", f"{var.name}[{idx}] has no value; SET it first")
        return value[idx]

    def _real(self, e: Expr, line: int) -> float:
        if isinstance(e, Num):
            return e.value
        if isinstance(e, Var):
            return float(self._fetch(e, "REAL", line))
        if isinstance(e, Unary):
            v = self._real(e.arg, line)
            return -v if e.op == "-" else v
        if isinstance(e, Binary):
            a, b = self._real(e.left, line), self._real(e.right, line)
            if e.op == "/" and b == 0:
                raise VplusError(line, "syntax", "division by zero")
            v = {"+": a + b, "-": a - b, "*": a * b, "/": a / b if b else 0.0}[e.op]
            if not math.isfinite(v):
                raise VplusError(line, "limit", "a value overflows")
            return v
        raise VplusError(line, "syntax", "a location where a number belongs")

    def _location(self, e: LocExpr, line: int) -> np.ndarray:
        if isinstance(e, Trans):
            args = [self._real(a, line) for a in e.args] + [0.0] * (6 - len(e.args))
            return trans6(*args)
        if isinstance(e, Null):
            return np.eye(4)
        if isinstance(e, Var):
            return self._fetch(e, "LOC", line)
        if isinstance(e, Compose):
            m = np.eye(4)
            for part in e.parts:
                m = m @ self._location(part, line)
            return m
        raise VplusError(line, "syntax", "a number where a location belongs")


def _tcp_pose(m: np.ndarray) -> np.ndarray:
    """Engine pose [x, y, z, yaw] of a TCP location whose z points down (else its position and NaN yaw)."""
    try:
        return pose_of_location(m)
    except UnreachableError:
        return np.array([m[0, 3], m[1, 3], m[2, 3], math.nan])


def _shown(m: np.ndarray) -> str:
    return "TRANS(" + ", ".join(f"{v:.3f}" for v in decompose(m)) + ")"


def run_under_physics(text: str, workpiece: Any = None, tool: Any = None, physics: Any = None) -> RunReport:
    """Parse a .v2 program and run it on the simulated arm from home, under MuJoCo physics (the playback arm).

    `workpiece` (a Workpiece) only furnishes the scene; `tool` (ToolConfig) only its picture: the
    program's own TOOL statement says where the TCP is. VplusError when the text does not parse."""
    from sim.config import PhysicsConfig, ToolConfig
    from sim.playback import PlaybackArm
    from sim.robot import build_scene, home_data
    from sim.exports.vplus.parser import parse_program

    program = parse_program(text)
    physics = physics or PhysicsConfig()
    model = build_scene(None if workpiece is None else workpiece.mesh, tool=tool or ToolConfig(), physics=physics)
    arm = PlaybackArm(model, home_data(model), physics)
    return Interpreter(program, arm).run()
