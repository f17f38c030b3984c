"""Load, validate and place untrusted user meshes (STL/OBJ/PLY/GLB) in millimetres; ground truth by vertical rays."""

from __future__ import annotations

import hashlib
import io
import json
import math
import struct
from dataclasses import dataclass, field

import numpy as np
import trimesh

# The only types we accept. The caller picks one from this set (e.g. from a form field or the
# request's declared type); it is never derived from the user's file name, so "part.stl.zip" or
# "../../x.glb" cannot steer trimesh into its archive loaders or a path resolver.
FILE_TYPES = ("stl", "obj", "ply", "glb")
UNITS_TO_MM = {"mm": 1.0, "m": 1000.0}

# Size window of a part that makes sense on a Cobra s600 table (mm).
MIN_EXTENT_MM = 5.0
MAX_EXTENT_MM = 600.0
# Thinner than this in its thinnest principal direction and MuJoCo's compile rejects the mesh
# ("mesh volume is too small") with default inertia; it is also no workpiece a sensor could feel.
MIN_THICKNESS_MM = 0.01

# Cobra s600: link 1 = 325 mm, link 2 = 275 mm; J2 = +-150 deg gives the inner radius.
LINK1_MM = 325.0
LINK2_MM = 275.0
R_MAX_MM = LINK1_MM + LINK2_MM
R_MIN_MM = math.sqrt(LINK1_MM**2 + LINK2_MM**2 + 2 * LINK1_MM * LINK2_MM * math.cos(math.radians(150.0)))

# Leading bytes of compressed files and archives: trimesh has loaders that would unpack them
# (memory bombs), and none is a mesh we accept. tar's magic sits at offset 257.
_ARCHIVE_MAGIC = (
    (b"PK\x03\x04", "zip"),
    (b"PK\x05\x06", "zip"),
    (b"PK\x07\x08", "zip"),
    (b"\x1f\x8b", "gzip"),
    (b"BZh", "bz2"),
    (b"\xfd7zXZ\x00", "xz"),
    (b"\x28\xb5\x2f\xfd", "zstd"),
    (b"7z\xbc\xaf\x27\x1c", "7z"),
    (b"Rar!\x1a\x07", "rar"),
)

_GLB_MAGIC = b"glTF"
_GLB_JSON = 0x4E4F534A


class MeshError(ValueError):
    """A refused upload: `status` is the HTTP status to answer (413, 415 or 422)."""

    def __init__(self, status: int, message: str):
        super().__init__(message)
        self.status = int(status)
        self.message = message

    def __repr__(self) -> str:
        return f"MeshError({self.status}, {self.message!r})"


@dataclass(frozen=True)
class LoadedMesh:
    """A validated mesh in millimetres, as uploaded (not yet placed on the table)."""

    mesh: trimesh.Trimesh  # vertices float64 [mm], faces int64
    faces: int
    bounds_mm: tuple[tuple[float, float, float], tuple[float, float, float]]
    sha256: str  # of the uploaded bytes
    file_type: str
    units: str
    warnings: list[str] = field(default_factory=list)

    @property
    def extents_mm(self) -> tuple[float, float, float]:
        lo, hi = self.bounds_mm
        return (hi[0] - lo[0], hi[1] - lo[1], hi[2] - lo[2])


# --------------------------------------------------------------------------------------------
# cheap content checks before trimesh sees the bytes


def _sniff(data: bytes, file_type: str, max_faces: int) -> None:
    for magic, name in _ARCHIVE_MAGIC:
        if data.startswith(magic):
            raise MeshError(
                415,
                f"the file is a {name} archive/compressed file, not a mesh: "
                f"unpack it and upload the {file_type.upper()} inside",
            )
    if len(data) > 262 and data[257:262] == b"ustar":
        raise MeshError(415, f"the file is a tar archive, not a mesh: unpack it and upload the {file_type.upper()} inside")
    if file_type == "glb":
        _check_glb(data, max_faces)
    elif file_type == "ply":
        _check_ply(data, max_faces)
    elif file_type == "stl":
        if len(data) >= 84:
            (n,) = struct.unpack_from("<I", data, 80)
            # an exact size match is a binary STL, whose header count we can trust up front
            if len(data) == 84 + 50 * n and n > max_faces:
                raise _too_many(n, max_faces)
    elif file_type == "obj":
        if b"\x00" in data[:4096]:
            raise MeshError(422, "the file is not a text OBJ (it contains binary data): export the part as OBJ text, or as STL")
        # each 'f' line is at least one triangle, so this is a lower bound that costs one scan
        n = data.count(b"\nf ") + data.startswith(b"f ")
        if n > max_faces:
            raise _too_many(n, max_faces)


def _too_many(n: int, max_faces: int, what: str = "faces") -> MeshError:
    return MeshError(
        422,
        f"the mesh has {n:,} {what}, over the limit of {max_faces:,}: "
        "decimate it (e.g. in your CAD tool or MeshLab) and upload again",
    )


def _check_glb(data: bytes, max_faces: int) -> None:
    """Validate the GLB container and count instanced triangles from its JSON, before trimesh builds anything."""
    if len(data) < 20 or data[:4] != _GLB_MAGIC:
        raise MeshError(415, "the file is not a GLB (no 'glTF' magic at the start): export the part as binary glTF (.glb), STL, OBJ or PLY")
    version, _length, chunk_len, chunk_type = struct.unpack_from("<IIII", data, 4)
    if version != 2:
        raise MeshError(422, f"GLB version {version} is not supported: export as glTF 2.0")
    if chunk_type != _GLB_JSON or 20 + chunk_len > len(data):
        raise MeshError(422, "the GLB is broken: its JSON chunk is missing or truncated; export it again")
    try:
        header = json.loads(data[20 : 20 + chunk_len].decode("utf-8"))
    except (UnicodeDecodeError, ValueError, RecursionError):
        raise MeshError(422, "the GLB is broken: its JSON header does not parse; export it again") from None
    if not isinstance(header, dict):
        raise MeshError(422, "the GLB is broken: its JSON header is not an object; export it again")
    try:
        _glb_instanced_triangles(header, max_faces)
    except MeshError:
        raise
    except (TypeError, KeyError, IndexError, ValueError, AttributeError):
        raise MeshError(422, "the GLB is broken: its nodes, meshes or accessors are malformed; export it again") from None


def _glb_instanced_triangles(header: dict, max_faces: int) -> int:
    required = set(header.get("extensionsRequired", []) or [])
    compressed = required & {"KHR_draco_mesh_compression", "EXT_meshopt_compression", "KHR_meshopt_compression"}
    if compressed:
        raise MeshError(422, f"compressed GLB ({', '.join(sorted(compressed))}) is not supported: export without mesh compression")
    for buf in header.get("buffers", []) or []:
        uri = buf.get("uri")
        # an external URI would make the loader read a file or URL of the attacker's choosing
        if uri is not None and not str(uri).startswith("data:"):
            raise MeshError(422, "the GLB refers to external files; export it with everything embedded (binary .glb)")
    accessors = header.get("accessors", []) or []
    meshes = header.get("meshes", []) or []
    nodes = header.get("nodes", []) or []

    def prim_tris(prim: dict) -> int:
        mode = int(prim.get("mode", 4))
        if "indices" in prim:
            count = int(accessors[int(prim["indices"])]["count"])
        else:
            count = int(accessors[int(prim["attributes"]["POSITION"])]["count"])
        if count < 0:
            raise ValueError("negative count")
        if mode == 4:
            return count // 3
        if mode in (5, 6):
            return max(count - 2, 0)
        return 0  # points and lines: no triangles

    mesh_tris = [sum(prim_tris(p) for p in m.get("primitives", [])) for m in meshes]
    # glTF requires the nodes to form strict trees; a node with two parents lets a tiny file expand
    # into 2**depth instances while a loader walks the graph, so refuse it outright.
    parents = [0] * len(nodes)
    for node in nodes:
        for child in node.get("children", []) or []:
            c = int(child)
            if not 0 <= c < len(nodes):
                raise IndexError("child index")
            parents[c] += 1
            if parents[c] > 1:
                raise MeshError(422, "the GLB's node graph is not a tree (a node has several parents): export it again")
    # With one parent per node each node is visited at most once by any traversal, so summing over
    # all nodes bounds the instanced triangles trimesh can build.
    mesh_nodes = [n for n in nodes if "mesh" in n]
    instanced = sum(mesh_tris[int(n["mesh"])] for n in mesh_nodes)
    total = max(instanced, sum(mesh_tris))
    if total > max_faces:
        what = f"instanced faces (counting all {len(mesh_nodes)} node instances)" if len(mesh_nodes) > 1 else "faces"
        raise _too_many(total, max_faces, what)
    return total


def _check_ply(data: bytes, max_faces: int) -> None:
    if not data.startswith(b"ply"):
        raise MeshError(415, "the file is not a PLY (no 'ply' magic at the start): export the part as PLY, STL, OBJ or GLB")
    end = data.find(b"end_header", 0, 65536)
    if end < 0:
        raise MeshError(422, "the PLY is broken: no 'end_header' in its first 64 KB; export it again")
    body = len(data) - end
    for line in data[:end].split(b"\n"):
        parts = line.split()
        if len(parts) == 3 and parts[0] == b"element":
            try:
                n = int(parts[2])
            except ValueError:
                raise MeshError(422, "the PLY header is broken (an element count is not a number); export it again") from None
            if parts[1] == b"face" and n > max_faces:
                raise _too_many(n, max_faces)
            # every element takes at least one byte: a header claiming more is lying about its size
            if n < 0 or n > body:
                raise MeshError(422, f"the PLY header claims {n} {parts[1].decode(errors='replace')} elements but the file is too short; export it again")


# --------------------------------------------------------------------------------------------
# loading


def _parse(data: bytes, file_type: str) -> trimesh.Scene:
    kwargs = {"process": False}
    if file_type == "glb":
        # materials would decode embedded images with PIL (a decompression bomb); we need none
        kwargs["skip_materials"] = True
    try:
        # garbage floats make trimesh's normal computations warn; the checks below decide
        with np.errstate(all="ignore"):
            scene = trimesh.load_scene(io.BytesIO(data), file_type=file_type, **kwargs)
    except MeshError:
        raise
    except Exception as exc:  # any parser failure on untrusted bytes is the file's fault, not ours
        raise MeshError(
            422,
            f"could not read the file as {file_type.upper()} ({type(exc).__name__}): "
            "check that it is a valid, uncompressed mesh and export it again",
        ) from None
    return scene


def _flatten(scene: trimesh.Scene, max_faces: int, warnings: list[str]) -> tuple[np.ndarray, np.ndarray]:
    """Concatenate every instance of every triangle mesh in the scene (world frame), after counting."""
    instances = []
    skipped = 0
    total = 0
    for node in scene.graph.nodes_geometry:
        transform, geom_name = scene.graph[node]
        geom = scene.geometry.get(geom_name)
        if not isinstance(geom, trimesh.Trimesh):
            skipped += 1
            continue
        total += len(geom.faces)
        instances.append((np.asarray(transform, dtype=np.float64), geom))
    # counted on the graph first: flattening 2000 instances would allocate them all
    if total > max_faces:
        raise _too_many(total, max_faces, f"instanced faces (counting all {len(instances)} instances)" if len(instances) > 1 else "faces")
    if skipped:
        warnings.append(f"ignored {skipped} non-triangle item(s) (points or lines)")
    verts, faces, offset = [], [], 0
    for transform, geom in instances:
        v = np.asarray(geom.vertices, dtype=np.float64).reshape(-1, 3)
        f = np.asarray(geom.faces)
        if not np.isfinite(v).all() or not np.isfinite(transform).all():
            raise MeshError(
                422,
                "the mesh has NaN or infinite vertex coordinates: repair it in your CAD tool (or MeshLab) and export it again",
            )
        if f.size:
            if f.ndim != 2 or f.shape[1] != 3 or not np.issubdtype(f.dtype, np.integer):
                raise MeshError(422, "the mesh has malformed faces (not triangles of vertex indices); export it again")
            if f.min() < 0 or f.max() >= len(v):
                raise MeshError(422, "the mesh has faces that refer to vertices that do not exist; export it again")
        v = v @ transform[:3, :3].T + transform[:3, 3]
        verts.append(v)
        faces.append(f.astype(np.int64) + offset)
        offset += len(v)
    if not faces or offset == 0:
        return np.zeros((0, 3)), np.zeros((0, 3), dtype=np.int64)
    return np.concatenate(verts), np.concatenate(faces)


def load_user_mesh(
    data: bytes,
    file_type: str,
    *,
    units: str = "mm",
    max_faces: int = 500_000,
    max_bytes: int | None = None,
    min_extent_mm: float = MIN_EXTENT_MM,
    max_extent_mm: float = MAX_EXTENT_MM,
) -> LoadedMesh:
    """Parse untrusted mesh bytes of a whitelisted `file_type` into a validated mesh in mm.

    Raises MeshError(413) over `max_bytes`, (415) for an unknown type, an archive or content that is
    not the declared container, (422) for everything else wrong with the content or parameters.
    """
    if file_type not in FILE_TYPES:
        raise MeshError(415, f"unsupported file type {file_type!r}: upload one of {', '.join(t.upper() for t in FILE_TYPES)}")
    if units not in UNITS_TO_MM:
        raise MeshError(422, f"unknown units {units!r}: use 'mm' (default) or 'm'")
    if not isinstance(data, (bytes, bytearray, memoryview)):
        raise MeshError(422, "the upload is not bytes")
    data = bytes(data)
    if max_bytes is not None and len(data) > max_bytes:
        raise MeshError(413, f"the file is {len(data) / 1e6:.1f} MB, over the limit of {max_bytes / 1e6:.1f} MB: decimate the mesh")
    if not data.strip():
        raise MeshError(422, "the file is empty: upload a mesh file with triangles in it")
    sha256 = hashlib.sha256(data).hexdigest()
    _sniff(data, file_type, max_faces)

    warnings: list[str] = []
    scene = _parse(data, file_type)
    vertices, faces = _flatten(scene, max_faces, warnings)
    del scene
    if len(faces) == 0:
        raise MeshError(
            422,
            f"no triangles found in the {file_type.upper()} (the file is empty, broken or not a mesh): "
            "export the part again as a triangle mesh",
        )
    vertices *= UNITS_TO_MM[units]
    # size first, on the referenced vertices: absurd coordinates (1e38 from a garbage STL) would
    # overflow trimesh's vertex merging, and a refusal should not cost a full processing pass
    used = np.zeros(len(vertices), dtype=bool)
    used[faces.ravel()] = True
    _check_extent(vertices[used], units, min_extent_mm, max_extent_mm)

    # process=True merges duplicate vertices; NaN were refused above because processing drops them silently
    mesh = trimesh.Trimesh(vertices=vertices, faces=faces, process=True, validate=False)
    keep = mesh.nondegenerate_faces(height=1e-9)
    if not keep.all():
        n_bad = int((~keep).sum())
        mesh.update_faces(keep)
        mesh.remove_unreferenced_vertices()
        warnings.append(f"removed {n_bad} degenerate (zero-area) face(s)")
    if len(mesh.faces) == 0 or len(mesh.vertices) < 4:
        raise MeshError(422, "the mesh has fewer than 4 distinct vertices or no faces with area: it is not a solid part")

    _check_flat(mesh)

    if mesh.is_watertight:
        if mesh.volume < 0:
            mesh.invert()
            warnings.append("inside-out normals fixed (the closed mesh had negative volume)")
    else:
        warnings.append("not watertight: the mesh is an open surface or has holes; heights by ray still work")
    if not mesh.is_winding_consistent:
        warnings.append("inconsistent face winding: some normals point the wrong way")

    lo, hi = (tuple(float(c) for c in row) for row in mesh.bounds)
    return LoadedMesh(
        mesh=mesh,
        faces=int(len(mesh.faces)),
        bounds_mm=(lo, hi),
        sha256=sha256,
        file_type=file_type,
        units=units,
        warnings=warnings,
    )


def _check_extent(vertices_mm: np.ndarray, units: str, min_extent_mm: float, max_extent_mm: float) -> None:
    with np.errstate(over="ignore", invalid="ignore"):
        ext = np.ptp(vertices_mm, axis=0)
    biggest = float(ext.max())
    if not np.isfinite(ext).all():  # finite coordinates whose differences overflow
        raise MeshError(422, "the part is too large: its coordinates are astronomically big; check the export units")
    dims = " x ".join(f"{e:.4g}" for e in ext)
    if biggest < min_extent_mm:
        hint = "scale it up"
        if units == "mm" and min_extent_mm <= biggest * 1000 <= max_extent_mm:
            hint = f"the units look like metres (extent {biggest:.4g} mm): upload it again with units=m (it would be {biggest * 1000:.4g} mm)"
        raise MeshError(422, f"the part is too small: {dims} mm, its largest extent must be at least {min_extent_mm:g} mm; {hint}")
    if biggest > max_extent_mm:
        hint = "scale it down or upload only the region to teach"
        if units == "m" and min_extent_mm <= biggest / 1000:
            hint = f"the file looks like it is in millimetres already: upload it again with units=mm (it would be {biggest / 1000:.4g} mm)"
        raise MeshError(422, f"the part is too large: {dims} mm, no extent may exceed {max_extent_mm:g} mm (the arm reaches 600 mm); {hint}")


def _check_flat(mesh: trimesh.Trimesh) -> None:
    # thinnest principal direction of the vertex cloud: coplanar meshes have ~0 and MuJoCo refuses them
    centred = mesh.vertices - mesh.vertices.mean(axis=0)
    _, _, vt = np.linalg.svd(centred[:: max(1, len(centred) // 20000)], full_matrices=False)
    thickness = float(np.ptp(centred @ vt[-1]))
    if thickness < MIN_THICKNESS_MM:
        raise MeshError(
            422,
            f"the part is flat (thickness {thickness:.3g} mm, all vertices in one plane): "
            "a sheet has no volume and cannot be simulated; give it a thickness or a solid base",
        )


# --------------------------------------------------------------------------------------------
# placement and reach


def place_on_table(mesh: trimesh.Trimesh, x_mm: float, y_mm: float, yaw_deg: float) -> trimesh.Trimesh:
    """A copy rotated by `yaw_deg` about +Z, lowest point on the table (z = 0), X-Y bbox centre at (x_mm, y_mm)."""
    placed = mesh.copy()
    yaw = math.radians(float(yaw_deg))
    c, s = math.cos(yaw), math.sin(yaw)
    rot = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    v = np.asarray(placed.vertices, dtype=np.float64) @ rot.T
    lo, hi = v.min(axis=0), v.max(axis=0)
    v += np.array([x_mm - (lo[0] + hi[0]) / 2.0, y_mm - (lo[1] + hi[1]) / 2.0, -lo[2]])
    placed.vertices = v
    return placed


def reach_problem(bounds_mm, *, r_min_mm: float = 165.0, r_max_mm: float = R_MAX_MM) -> str | None:
    """A message if the X-Y footprint of placed `bounds_mm` leaves the annulus r_min_mm..r_max_mm about the base, else None."""
    b = np.asarray(bounds_mm, dtype=np.float64).reshape(2, -1)
    (x0, y0), (x1, y1) = b[0, :2], b[1, :2]
    far = max(math.hypot(x, y) for x in (x0, x1) for y in (y0, y1))
    # nearest point of the rectangle to the base (0 when the base is inside the footprint)
    near = math.hypot(max(x0, 0.0, -x1), max(y0, 0.0, -y1))
    if far > r_max_mm:
        return (
            f"part of the footprint is {far:.1f} mm from the robot base, beyond the arm's reach of {r_max_mm:.0f} mm: "
            "move the part closer to the base"
        )
    if near < r_min_mm:
        return (
            f"part of the footprint comes within {near:.1f} mm of the robot base, inside the {r_min_mm:.0f} mm the arm "
            "cannot reach (J2 limit): move the part away from the base"
        )
    return None


# --------------------------------------------------------------------------------------------
# ground truth by vertical rays


class VerticalRays:
    """Exact vertical ray casting (from +Z straight down) on a triangle mesh, binned on an X-Y grid.

    trimesh.ray needs rtree (or embreex), which this project does not install, and a general ray
    engine is not needed for vertical rays: a ray at (x, y) hits a triangle iff (x, y) lies in its
    X-Y projection, and the hit height is the barycentric interpolation of its corners' z. The
    point-in-triangle test includes edges, so a ray on a shared edge hits both neighbours instead of
    slipping between them. Build once per mesh and reuse for many queries.
    """

    _BIG_CELLS = 16  # a triangle touching more grid cells than this is tested against every ray
    _CHUNK = 2_000_000  # (ray, triangle) candidate pairs per vectorised batch

    def __init__(self, mesh: trimesh.Trimesh):
        tri = np.asarray(mesh.triangles, dtype=np.float64)
        ax, ay = tri[:, 0, 0], tri[:, 0, 1]
        ux, uy = tri[:, 1, 0] - ax, tri[:, 1, 1] - ay
        vx, vy = tri[:, 2, 0] - ax, tri[:, 2, 1] - ay
        det = ux * vy - vx * uy
        scale2 = np.maximum(ux * ux + uy * uy, vx * vx + vy * vy)
        # vertical faces have no X-Y area: a ray grazes them, and their top edge belongs to a neighbour
        ok = np.abs(det) > 1e-12 * np.maximum(scale2, 1e-300)
        self._ax, self._ay = ax[ok], ay[ok]
        self._ux, self._uy, self._vx, self._vy = ux[ok], uy[ok], vx[ok], vy[ok]
        self._inv = 1.0 / det[ok]
        self._z = tri[ok][:, :, 2]
        xy = tri[ok][:, :, :2]
        n = len(self._inv)
        if n == 0:
            self._cells = None
            return
        lo = xy.min(axis=1)
        hi = xy.max(axis=1)
        self._lo0 = lo.min(axis=0)
        span = np.maximum(hi.max(axis=0) - self._lo0, 1e-9)
        # bin edges are padded so floating-point rounding cannot drop a triangle from a cell it touches
        self._pad = 1e-9 * float(span.max()) + 1e-7
        lo = lo - self._pad
        hi = hi + self._pad
        # cells about one typical triangle wide: most triangles then land in 1-4 cells
        typical = float(np.median((hi - lo).max(axis=1)))
        cell = max(math.sqrt(span[0] * span[1] / n), float(span.max()) / n, typical, 1e-9)
        g = np.floor(span / cell).astype(np.int64) + 1
        i0 = np.clip(np.floor((lo - self._lo0) / cell).astype(np.int64), 0, g - 1)
        i1 = np.clip(np.floor((hi - self._lo0) / cell).astype(np.int64), 0, g - 1)
        w = i1 - i0 + 1
        counts = w[:, 0] * w[:, 1]
        # Big triangles (a fan base, a long sliver) would be copied into thousands of cells: keep
        # them in one list tested against every ray instead, so memory stays ~O(faces).
        big = counts > self._BIG_CELLS
        self._big = np.flatnonzero(big)
        counts[big] = 0
        total = int(counts.sum())
        tri_idx = np.repeat(np.arange(n), counts)
        k = np.arange(total) - np.repeat(np.cumsum(counts) - counts, counts)
        wx = w[tri_idx, 0]
        cid = (i0[tri_idx, 0] + k % wx) * g[1] + (i0[tri_idx, 1] + k // wx)
        del k, wx
        order = np.argsort(cid)
        self._cells = tri_idx[order]
        self._start = np.searchsorted(cid[order], np.arange(g[0] * g[1] + 1))
        self._cell, self._g = cell, g

    def heights_mm(self, xy_mm: np.ndarray, *, nudge_mm: float = 1e-6) -> np.ndarray:
        """Highest surface z [mm] under each (x, y) [mm]; NaN where the ray misses the mesh.

        nudge_mm: a miss is retried at four points offset by this much (0 disables), so a ray exactly
        on the outer boundary edge of the part still reads the part's height.
        """
        xy = np.asarray(xy_mm, dtype=np.float64).reshape(-1, 2)
        z = self._cast(xy)
        if nudge_mm > 0:
            miss = np.flatnonzero(np.isnan(z))
            if miss.size:
                for d in ((1, 0), (-1, 0), (0, 1), (0, -1)):
                    z[miss] = np.fmax(z[miss], self._cast(xy[miss] + nudge_mm * np.asarray(d, dtype=np.float64)))
        return z

    def _cast(self, xy: np.ndarray) -> np.ndarray:
        out = np.full(len(xy), np.nan)
        if self._cells is None or len(xy) == 0:
            return out
        rel = (xy - self._lo0) / self._cell
        inside = np.isfinite(rel).all(axis=1) & (rel >= -self._pad / self._cell).all(axis=1) & (rel < self._g + 1e-9).all(axis=1)
        q = np.flatnonzero(inside)
        if q.size == 0:
            return out
        ij = np.clip(np.floor(rel[q]).astype(np.int64), 0, self._g - 1)
        cid = ij[:, 0] * self._g[1] + ij[:, 1]
        s = self._start[cid]
        counts = self._start[cid + 1] - s
        # batches of whole rays so the candidate arrays stay a few million entries
        csum = np.cumsum(counts)
        edges = [0]
        if csum[-1] > self._CHUNK:
            edges += np.unique(np.searchsorted(csum, np.arange(self._CHUNK, csum[-1], self._CHUNK), side="right")).tolist()
        edges.append(len(q))
        for a, b in zip(edges[:-1], edges[1:]):
            c = counts[a:b]
            m = int(c.sum())
            if b <= a or m == 0:
                continue
            pt = np.repeat(np.arange(a, b), c)
            kk = np.arange(m) - np.repeat(np.cumsum(c) - c, c)
            self._hit(xy, q[pt], self._cells[np.repeat(s[a:b], c) + kk], out)
        nb = len(self._big)
        if nb:
            step = max(1, self._CHUNK // nb)
            for a in range(0, len(q), step):
                qq = q[a : a + step]
                self._hit(xy, np.repeat(qq, nb), np.tile(self._big, len(qq)), out)
        return out

    def _hit(self, xy: np.ndarray, p: np.ndarray, t: np.ndarray, out: np.ndarray) -> None:
        """Test ray p[i] against triangle t[i]; raise out[p] to the highest hit."""
        px = xy[p, 0] - self._ax[t]
        py = xy[p, 1] - self._ay[t]
        wb = (px * self._vy[t] - self._vx[t] * py) * self._inv[t]
        wc = (self._ux[t] * py - px * self._uy[t]) * self._inv[t]
        eps = 1e-9  # barycentric slack: edges and corners count as inside
        hit = (wb >= -eps) & (wc >= -eps) & (wb + wc <= 1.0 + eps)
        zt = self._z[t[hit]]
        wb, wc = wb[hit], wc[hit]
        zh = (1.0 - wb - wc) * zt[:, 0] + wb * zt[:, 1] + wc * zt[:, 2]
        np.fmax.at(out, p[hit], zh)


def ray_heights_mm(mesh: trimesh.Trimesh, xy_mm: np.ndarray, *, nudge_mm: float = 1e-6) -> np.ndarray:
    """Highest surface z [mm] under each (x, y) [mm] by vertical rays from above; NaN where no hit.

    Builds the ray grid each call; for many calls on one mesh keep a `VerticalRays(mesh)`.
    """
    return VerticalRays(mesh).heights_mm(xy_mm, nudge_mm=nudge_mm)
