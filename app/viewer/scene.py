"""The 3D viewer: one loopback viser server showing one teaching session (the only module importing viser).

Why not `mjviser` (PyPI 0.0.14, by the mjlab authors)? It exists and converts a whole MjModel,
but we chose a small converter of our own:

- the scene is not just the model: the workpiece is drawn from the engine's placed trimesh (mm),
  and the beams, knots, traced polyline, true contour and TCP frame come from the teaching
  session, so we would wrap mjviser's scene anyway;
- mjviser brings its own GUI panels, timeline and refresh handling built for a standalone viewer,
  while here the page (static/) owns every control and the viewer is a window into it;
- the arm is a handful of geoms: turning primitives and meshes into trimesh is ~50 lines
  (`geom_meshes`), pure and testable without a server, and it avoids another 0.0.x dependency
  (which also pins pillow >= 12.2 and trimesh >= 4.8).

Units: the scene is in metres like MuJoCo (xpos/xquat go straight in; xquat is already wxyz);
millimetre values from the engine (workpiece mesh, beams, knots) are divided by 1000 here.
"""

from __future__ import annotations

import logging
import threading
import time
from collections import deque
from dataclasses import dataclass, field
from typing import Any

import mujoco
import numpy as np
import trimesh
import viser

from app.parts.geometry import line_of, ray_mesh_hit_mm, true_contour_mm
from sim.path import Knot
from sim.robot import GROUP_TABLE, TCP_SITE, build_scene, home_data

log = logging.getLogger(__name__)

MM = 1e-3  # metres per millimetre

_BEAM_ON = np.array([40, 200, 60], dtype=np.uint8)
_BEAM_OFF = np.array([200, 60, 50], dtype=np.uint8)
_KNOT_COLOR = (255, 170, 0)
_TRACE_COLOR = (255, 120, 0)
_TRUE_COLOR = (40, 110, 255)
_WORKPIECE_COLOR = (170, 175, 185)
_PICK_COLOR = (220, 30, 200)
_MAX_PICKS = 100  # clicks kept for GET /api/viewer/picks
# sim.robot's groups: 0 robot visual, 1 robot collision, 2 table, 3 workpiece (drawn from its trimesh).
_VISUAL_GROUPS = (0, GROUP_TABLE)
# The initial camera [m, rad]: the whole arm with the part (built-ins at x = 400 mm) in front of it.
# A narrow lens from further away: viser's default 75 deg makes the near arm loom over the part.
CAMERA_POSITION_M = (1.05, -0.78, 0.62)
CAMERA_LOOK_AT_M = (0.30, 0.02, 0.12)
CAMERA_FOV_RAD = 0.7  # ~40 deg


# --- pure conversion (no server) ----------------------------------------------------------------


def _geom_mesh(model: mujoco.MjModel, g: int) -> trimesh.Trimesh | None:
    """One geom as a trimesh in its own frame [m], or None for types we do not draw."""
    kind = int(model.geom_type[g])
    size = model.geom_size[g]
    t = mujoco.mjtGeom
    if kind == t.mjGEOM_BOX:
        return trimesh.creation.box(extents=2 * size)
    if kind == t.mjGEOM_SPHERE:
        return trimesh.creation.icosphere(subdivisions=2, radius=size[0])
    if kind == t.mjGEOM_CAPSULE:
        return trimesh.creation.capsule(height=2 * size[1], radius=size[0], count=[16, 16])
    if kind == t.mjGEOM_CYLINDER:
        return trimesh.creation.cylinder(radius=size[0], height=2 * size[1], sections=24)
    if kind == t.mjGEOM_ELLIPSOID:
        m = trimesh.creation.icosphere(subdivisions=2, radius=1.0)
        m.apply_scale(size)
        return m
    if kind == t.mjGEOM_PLANE:
        # size 0 means infinite: draw a finite slab so the table reads as a table.
        hx = size[0] if size[0] > 0 else 1.0
        hy = size[1] if size[1] > 0 else 1.0
        m = trimesh.creation.box(extents=[2 * hx, 2 * hy, 0.002])
        m.apply_translation([0, 0, -0.001])
        return m
    if kind == t.mjGEOM_MESH:
        mid = int(model.geom_dataid[g])
        if mid < 0:
            return None
        v0, nv = int(model.mesh_vertadr[mid]), int(model.mesh_vertnum[mid])
        f0, nf = int(model.mesh_faceadr[mid]), int(model.mesh_facenum[mid])
        verts = np.array(model.mesh_vert[v0 : v0 + nv], dtype=np.float64)
        faces = np.array(model.mesh_face[f0 : f0 + nf], dtype=np.int64)
        return trimesh.Trimesh(verts, faces, process=False)
    return None


def _geom_rgb(model: mujoco.MjModel, g: int) -> tuple[tuple[int, int, int], float]:
    matid = int(model.geom_matid[g])
    rgba = model.mat_rgba[matid] if matid >= 0 else model.geom_rgba[g]
    rgb = tuple(int(round(255 * float(c))) for c in rgba[:3])
    return rgb, float(rgba[3])  # type: ignore[return-value]


@dataclass
class GeomPart:
    """A drawable geom: mesh in the body frame [m], colour and opacity."""

    name: str
    vertices: np.ndarray
    faces: np.ndarray
    rgb: tuple[int, int, int]
    opacity: float


@dataclass
class BodyParts:
    """All drawable geoms of one body; the body's pose is set each frame from xpos/xquat."""

    body_id: int
    name: str
    parts: list[GeomPart] = field(default_factory=list)


def geom_meshes(model: mujoco.MjModel, skip_geom: Any = None) -> list[BodyParts]:
    """Group the model's visual geoms by body, each geom meshed in its body's frame [m].

    `skip_geom(model, geom_id) -> bool` leaves out geoms drawn some other way (the workpiece).
    """
    bodies: dict[int, BodyParts] = {}
    for g in range(model.ngeom):
        if int(model.geom_group[g]) not in _VISUAL_GROUPS:
            continue
        rgb, alpha = _geom_rgb(model, g)
        if alpha <= 0.0:
            continue
        if skip_geom is not None and skip_geom(model, g):
            continue
        mesh = _geom_mesh(model, g)
        if mesh is None or len(mesh.faces) == 0:
            continue
        transform = np.eye(4)
        rot = np.zeros(9)
        mujoco.mju_quat2Mat(rot, model.geom_quat[g])
        transform[:3, :3] = rot.reshape(3, 3)
        transform[:3, 3] = model.geom_pos[g]
        mesh = mesh.copy()
        mesh.apply_transform(transform)
        b = int(model.geom_bodyid[g])
        if b not in bodies:
            bname = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_BODY, b) or f"body{b}"
            bodies[b] = BodyParts(b, bname)
        gname = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_GEOM, g) or f"geom{g}"
        bodies[b].parts.append(
            GeomPart(gname, np.asarray(mesh.vertices, np.float32), np.asarray(mesh.faces, np.uint32), rgb, alpha)
        )
    return [bodies[b] for b in sorted(bodies)]


def model_signature(model: mujoco.MjModel) -> tuple:
    """Equal for models that draw the same, so a new session can reuse the arm's scene nodes."""
    return (
        model.ngeom,
        model.nbody,
        model.geom_type.tobytes(),
        np.round(model.geom_size, 6).tobytes(),
        model.geom_bodyid.tobytes(),
        model.nmeshvert,
    )


def knot_points_mm(knots: list[dict]) -> tuple[np.ndarray, np.ndarray]:
    """(TCP points, traced surface points), each (n, 3) [mm]: the taught path and z_i = TCP z - SR."""
    typed = [Knot.from_dict(k) for k in knots]  # the session's knots, as the API shows them
    tcp = np.array([[k.x_mm, k.y_mm, k.z_mm] for k in typed], dtype=np.float64).reshape(-1, 3)
    traced = np.array([[k.x_mm, k.y_mm, k.surface_z_mm] for k in typed], dtype=np.float64).reshape(-1, 3)
    return tcp, traced


def _segments(points: np.ndarray) -> np.ndarray:
    """A polyline (n, 3) as viser line segments (n-1, 2, 3); a degenerate segment when n < 2."""
    if len(points) < 2:
        p = points[0] if len(points) else np.zeros(3)
        return np.array([[p, p]], dtype=np.float32)
    return np.stack([points[:-1], points[1:]], axis=1).astype(np.float32)


# --- the live server ----------------------------------------------------------------------------


class Viewer:
    """One ViserServer on 127.0.0.1 (free port) whose scene follows the session chosen last.

    Nodes are built once (arm per model signature, workpiece per id) and afterwards only their
    position/wxyz/points/colours change, batched in `server.atomic()`.
    """

    def __init__(self, port: int = 0):
        # Loopback only: viser has no auth and no origin check; the app proxies it same-origin.
        self.server = viser.ViserServer(host="127.0.0.1", port=port, verbose=False)
        self.port = self.server.get_port()
        self._lock = threading.RLock()
        self._shown_id: str | None = None
        self._signature: tuple | None = None
        self._body_nodes: list[tuple[int, Any]] = []  # moving bodies, posed every frame
        self._static_nodes: list[Any] = []
        self._beam_states: tuple | None = None
        self._tcp_site: int | None = None
        self._workpiece_nodes: dict[str, Any] = {}
        self._knot_count = -1
        # Clicks on a part: {seq, workpiece_id, x_mm, y_mm, z_mm}, read by the page through the API.
        self.picks: deque[dict] = deque(maxlen=_MAX_PICKS)
        self._pick_seq = 0
        self.frames = 0
        self.busy_s = 0.0  # wall time spent inside push_frame, for bench/viewer.py
        self.frame_costs_s: deque[float] = deque(maxlen=20_000)
        self._build_static()
        self._show_home_arm()

    # static scene: table, lights, beams, knots, trace, true contour, TCP frame
    def _build_static(self) -> None:
        scene = self.server.scene
        scene.set_up_direction("+z")
        self.server.initial_camera.fov = CAMERA_FOV_RAD
        self.server.initial_camera.position = CAMERA_POSITION_M
        self.server.initial_camera.look_at = CAMERA_LOOK_AT_M
        # The page owns every control; keep viser's own panel out of the way.
        self.server.gui.configure_theme(show_logo=False, show_share_button=False)
        self.server.gui.main_panel.minimize()
        z = np.zeros((1, 2, 3), np.float32)
        self.beams = scene.add_line_segments(
            "/tool/beams", np.zeros((2, 2, 3), np.float32), np.tile(_BEAM_OFF, (2, 2, 1)), thickness=0.0015
        )
        self.true_contour = scene.add_line_segments("/contour/true", z, _TRUE_COLOR, thickness=0.0012)
        self.trace = scene.add_line_segments("/contour/trace", z, _TRACE_COLOR, thickness=0.0015)
        self.knots = scene.add_point_cloud(
            "/contour/knots", np.zeros((1, 3), np.float32), _KNOT_COLOR, point_size=0.004,
            point_shape="circle", precision="float32", visible=False,
        )
        self.tcp = scene.add_frame("/tool/tcp", axes_length=0.03, axes_radius=0.0015)
        self.pick_points = scene.add_point_cloud(
            "/picks", np.zeros((1, 3), np.float32), _PICK_COLOR, point_size=0.006,
            point_shape="circle", precision="float32", visible=False,
        )

    def _show_home_arm(self) -> None:
        """Before any session the page shows the arm at its home keyframe, not an empty table."""
        model = build_scene()
        data = home_data(model)
        with self._lock, self.server.atomic():
            self._build_arm(model)
            for body_id, node in self._body_nodes:
                node.position = data.xpos[body_id]
                node.wxyz = data.xquat[body_id]
            if self._tcp_site is not None:
                self.tcp.position = data.site_xpos[self._tcp_site]

    def _build_arm(self, model: mujoco.MjModel) -> None:
        signature = model_signature(model)
        if signature == self._signature:
            return
        for node in [n for _, n in self._body_nodes] + self._static_nodes:
            node.remove()
        self._body_nodes = []
        self._static_nodes = []
        scene = self.server.scene
        data = mujoco.MjData(model)
        mujoco.mj_forward(model, data)
        for body in geom_meshes(model):
            # Bodies welded to the world (base, table) never move: posed here once, skipped per frame.
            static = int(model.body_weldid[body.body_id]) == 0
            frame = scene.add_frame(
                f"/robot/{body.name}", show_axes=False,
                position=tuple(data.xpos[body.body_id]), wxyz=tuple(data.xquat[body.body_id]),
            )
            for part in body.parts:
                scene.add_mesh_simple(
                    f"/robot/{body.name}/{part.name}", part.vertices, part.faces, color=part.rgb,
                    opacity=None if part.opacity >= 1 else part.opacity,
                )
            if not static:
                self._body_nodes.append((body.body_id, frame))
            else:
                self._static_nodes.append(frame)
        sid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, TCP_SITE)
        self._tcp_site = sid if sid >= 0 else None
        self._signature = signature

    def _show_workpiece(self, workpiece: Any) -> None:
        # One node per part and placement, created the first time and toggled visible afterwards.
        p = workpiece.placement
        key = f"{workpiece.id}_{p.x_mm:g}_{p.y_mm:g}_{p.yaw_deg:g}".replace(".", "p").replace("-", "m")
        if key not in self._workpiece_nodes:
            mesh = workpiece.mesh
            self._workpiece_nodes[key] = self.server.scene.add_mesh_simple(
                f"/workpiece/{key}", np.asarray(mesh.vertices, np.float32) * MM,
                np.asarray(mesh.faces, np.uint32), color=_WORKPIECE_COLOR,
            )
            self._workpiece_nodes[key].on_click(lambda event, wp=workpiece: self._on_pick(wp, event))
        for k, node in self._workpiece_nodes.items():
            node.visible = k == key

    # --- called by the session manager ---------------------------------------------------------

    @property
    def shown_id(self) -> str | None:
        return self._shown_id

    def show(self, managed: Any) -> None:
        """Point the scene at `managed` (a ManagedSession): its workpiece, contour, knots, arm."""
        with self._lock:
            self._shown_id = managed.id
            self._knot_count = -1
            cfg = managed.config
            wp = managed.workpiece
            with self.server.atomic():
                self._show_workpiece(wp)
                start, yaw = line_of(managed.engine, cfg, wp)
                pts = true_contour_mm(wp, start, yaw, cfg.path.length_mm)[:, 1:] * MM
                self.true_contour.points = _segments(pts)
                self._set_knots(managed.knots)
            self.server.flush()
        engine = managed.engine
        if engine is not None:
            self.push_frame(managed, engine, True)

    def push_frame(self, managed: Any, engine: Any, force: bool = False) -> None:
        """Copy one pose of the engine into the scene if `managed` is the session being shown."""
        if managed.id != self._shown_id:
            return
        t0 = time.perf_counter()
        with self._lock:
            if managed.id != self._shown_id:
                return
            if self._signature is None or force:
                self._build_arm(engine.model)
            xpos = engine.data.xpos
            xquat = engine.data.xquat
            beams = engine.beams_mm()
            with self.server.atomic():
                for body_id, node in self._body_nodes:
                    node.position = xpos[body_id]
                    node.wxyz = xquat[body_id]
                pts = np.array([[b[0], b[1]] for b in beams], dtype=np.float32) * MM
                self.beams.points = pts
                states = tuple(bool(b[2]) for b in beams)
                if states != self._beam_states:  # colours only change when a switch does
                    self._beam_states = states
                    self.beams.colors = np.stack([np.tile(_BEAM_ON if on else _BEAM_OFF, (2, 1)) for on in states])
                if self._tcp_site is not None:
                    self.tcp.position, self.tcp.wxyz = engine.tcp_frame_m()
                self._set_knots(managed.knots)
            self.server.flush()
        cost = time.perf_counter() - t0
        self.frames += 1
        self.busy_s += cost
        self.frame_costs_s.append(cost)

    def _set_knots(self, knots: list[dict]) -> None:
        if len(knots) == self._knot_count:
            return
        self._knot_count = len(knots)
        if not knots:
            self.knots.visible = False
            self.trace.points = np.zeros((1, 2, 3), np.float32)
            return
        tcp, traced = knot_points_mm(knots)
        self.knots.points = (tcp * MM).astype(np.float32)  # the taught path: where the program sends the TCP
        self.knots.visible = True
        self.trace.points = _segments(traced * MM)  # the traced contour, to compare with the true one

    # --- preview and picking (no session) ------------------------------------------------------

    def preview(self, workpiece: Any, start_mm: Any = None, end_mm: Any = None) -> None:
        """Show `workpiece` and the surface under the line start → end [mm] (the part's own line when unset).

        Detaches the scene from any session (its frames stop moving the view) until the next show().
        """
        with self._lock:
            self._shown_id = f"preview:{workpiece.id}"
            self._knot_count = -1
            start = start_mm if start_mm is not None else workpiece.contour_start_mm
            if end_mm is not None:
                dx, dy = float(end_mm[0]) - float(start[0]), float(end_mm[1]) - float(start[1])
                length, yaw = float(np.hypot(dx, dy)), float(np.degrees(np.arctan2(dy, dx)))
            else:
                length, yaw = float(workpiece.length_mm), float(workpiece.yaw_deg)
            with self.server.atomic():
                self._show_workpiece(workpiece)
                pts = true_contour_mm(workpiece, start, yaw, max(length, 1e-3))[:, 1:] * MM
                self.true_contour.points = _segments(pts)
                self._set_knots([])
            self.server.flush()

    def _on_pick(self, workpiece: Any, event: Any) -> None:
        """A click on a part (viser runs this in its thread pool): where the click ray meets the part [mm]."""
        hit = ray_mesh_hit_mm(workpiece.mesh, np.asarray(event.ray_origin) / MM, event.ray_direction)
        if hit is None:
            return  # viser's ray and ours disagree by a hair at a silhouette edge: no pick
        with self._lock:
            self._pick_seq += 1
            self.picks.append({"seq": self._pick_seq, "workpiece_id": workpiece.id,
                               "x_mm": round(float(hit[0]), 3), "y_mm": round(float(hit[1]), 3),
                               "z_mm": round(float(hit[2]), 3)})
            last = np.array([[p["x_mm"], p["y_mm"], p["z_mm"]] for p in list(self.picks)[-2:]], np.float32) * MM
            self.pick_points.points = last
            self.pick_points.visible = True
        self.server.flush()

    @property
    def pick_seq(self) -> int:
        return self._pick_seq

    def picks_after(self, seq: int) -> list[dict]:
        """Clicks with a sequence number above `seq`, oldest first."""
        with self._lock:
            return [p for p in self.picks if p["seq"] > seq]

    def client_count(self) -> int:
        return len(self.server.get_clients())

    def stop(self) -> None:
        self.server.stop()
