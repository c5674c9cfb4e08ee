"""Ray casting against a static triangle world, with per-triangle ground truth.

A :class:`Scene` merges :class:`MeshPart` s (triangles plus their semantic class, object id
and material) into one Open3D ``RaycastingScene``; :meth:`Scene.cast` returns a
:class:`Hits` record whose per-ray attributes are looked up from the hit triangle. Every
sensor of the simulator (omni camera, range camera, laser, sonar) casts through here, with
its rays packed once as ``(N, 6)`` float32 rows (:func:`ray_buffer`,
:func:`omnideep.sim.omnicam.world_rays`) that Open3D reads in place; :meth:`Scene.intersect`
is the lean path (distance and triangle id only) for sensors that need little per hit.

**Floor shortcut** of :meth:`Scene.intersect` (``Scene(..., floor_shortcut=True)``, exact):
the floor triangles (``z = 0``, facing up) are large, overlap much of the ray caster's
hierarchy and make every cast slower. The scene keeps a second hierarchy without them and a
raster of where each one lies (:class:`FloorRaster`); a ray is cast there, and its floor hit
is the analytic point of the ``z = 0`` plane. Where that point lies inside exactly one floor
triangle (with a margin) the nearer of the two hits is the answer; rays near a floor
triangle's edge, near a tie between the two, or starting on the floor are cast again through
the full hierarchy. The triangles are those of the full cast and the distances equal to
float32 rounding (~1e-6 m): what depth sensors need. :meth:`Scene.cast_rays` (the shaded omni
camera) always casts the full hierarchy, so that hit points stay the ray caster's to the bit.

**Clear rays** (``Scene.intersect(rays, clear=...)``, exact): a ray that is known to meet no
triangle but the floor's before it reaches ``z = 0`` (and 1 mm beyond) skips the ray caster
altogether where the floor raster is sure of its floor triangle: its answer is the one the
floor shortcut would give. :class:`FloorFan` finds such rays among downward rays that share
one origin (the range camera's) with a conservative test: the horizontal distance to the
floor point against the free run, along the ray's azimuth, of a raster of the footprints of
every other triangle below the origin (:class:`FootprintRaster`).

The per-ray work around the ray caster (raster lookups, the floor shortcut's steps, the
fan, :meth:`Scene.hits`) is compiled: numba ``njit`` kernels, one loop over the rays each.

World frame: metres, ``z`` up, the floor at ``z = 0`` (docs/CONVENTIONS.md).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numba
import numpy as np
import open3d as o3d

__all__ = [
    "MeshPart",
    "Hits",
    "Scene",
    "FloorRaster",
    "FootprintRaster",
    "FloorFan",
    "box_part",
    "ray_buffer",
]

_MISS = np.uint32(o3d.t.geometry.RaycastingScene.INVALID_ID)

_FLOOR_CELL = 0.02  # metres per cell of the floor raster
_FLOOR_MARGIN = 1e-3  # metres: a floor point this close to a triangle edge is cast in full
_TIE_MARGIN = 1e-3  # metres along the ray: a floor and another hit this close are cast in full
_FOOTPRINT_CELL = 0.02  # metres per cell of the footprint raster of clear-ray tests
_NO_FLOOR = -2  # FloorRaster.NONE, for the compiled lookups


@dataclass
class MeshPart:
    """Triangles that share ground-truth attributes.

    Attributes:
        vertices: ``(V, 3)`` float32 world coordinates, metres.
        triangles: ``(T, 3)`` int32 vertex indices.
        semantic: id in :data:`omnideep.classes.SEMANTIC`.
        object_id: instance id (0 = building structure; each door, piece of furniture or
            poster has its own).
        material: index into the scene's material table (see sim/appearance.py).
    """

    vertices: np.ndarray
    triangles: np.ndarray
    semantic: int
    object_id: int
    material: int

    def __post_init__(self) -> None:
        self.vertices = np.asarray(self.vertices, dtype=np.float32)
        self.triangles = np.asarray(self.triangles, dtype=np.int32)
        if self.vertices.ndim != 2 or self.vertices.shape[1] != 3:
            raise ValueError(f"MeshPart.vertices must be (V, 3), got {self.vertices.shape}")
        if self.triangles.ndim != 2 or self.triangles.shape[1] != 3:
            raise ValueError(f"MeshPart.triangles must be (T, 3), got {self.triangles.shape}")
        if self.triangles.size and (self.triangles.min() < 0 or self.triangles.max() >= len(self.vertices)):
            raise ValueError("MeshPart.triangles index a vertex that does not exist")


def box_part(
    lo: tuple[float, float, float],
    hi: tuple[float, float, float],
    *,
    semantic: int,
    object_id: int,
    material: int,
    yaw: float = 0.0,
    pivot: tuple[float, float] | None = None,
) -> MeshPart:
    """An axis-aligned box ``lo..hi`` (metres), optionally rotated by ``yaw`` about a vertical
    axis through ``pivot`` (default: the box centre). Faces wind outwards."""
    lo_a, hi_a = np.asarray(lo, np.float64), np.asarray(hi, np.float64)
    if np.any(hi_a <= lo_a):
        raise ValueError(f"box_part: need hi > lo on every axis, got lo={lo}, hi={hi}")
    corners = np.array(
        [[(hi_a if (i >> k) & 1 else lo_a)[k] for k in range(3)] for i in range(8)], dtype=np.float64
    )
    if yaw:
        px, py = pivot if pivot is not None else ((lo_a[0] + hi_a[0]) / 2, (lo_a[1] + hi_a[1]) / 2)
        c, s = np.cos(yaw), np.sin(yaw)
        x, y = corners[:, 0] - px, corners[:, 1] - py
        corners[:, 0], corners[:, 1] = px + c * x - s * y, py + s * x + c * y
    # corner i has x = bit0, y = bit1, z = bit2
    tris = np.array(
        [
            [0, 2, 1], [1, 2, 3],  # z = lo (bottom, normal -z)
            [4, 5, 6], [5, 7, 6],  # z = hi (top, normal +z)
            [0, 1, 4], [1, 5, 4],  # y = lo (normal -y)
            [2, 6, 3], [3, 6, 7],  # y = hi (normal +y)
            [0, 4, 2], [2, 4, 6],  # x = lo (normal -x)
            [1, 3, 5], [3, 7, 5],  # x = hi (normal +x)
        ],
        dtype=np.int32,
    )
    return MeshPart(corners.astype(np.float32), tris, semantic, object_id, material)


@dataclass
class Hits:
    """What a batch of ``N`` rays hit.

    Attributes:
        t: ``(N,)`` float32 distance along the (unit) ray in metres; ``inf`` for a miss.
        point: ``(N, 3)`` float32 hit point (world), undefined for a miss.
        normal: ``(N, 3)`` float32 unit surface normal facing the ray origin; 0 for a miss.
        semantic: ``(N,)`` uint8 class id, :data:`omnideep.classes.SEMANTIC` ``void`` for a miss.
        object_id: ``(N,)`` int32, -1 for a miss.
        material: ``(N,)`` int32, -1 for a miss.
        hit: ``(N,)`` bool.
        triangle: ``(N,)`` int64 index of the hit triangle in the scene's merged triangle list,
            ``Scene.num_triangles`` for a miss; ``None`` where the hits were not cast.

    :meth:`Scene.cast` stores ``point`` and ``normal`` as transposed views of planar
    ``(3, N)`` arrays (what the shader computes with); index them like any ``(N, 3)`` array.
    """

    t: np.ndarray
    point: np.ndarray
    normal: np.ndarray
    semantic: np.ndarray
    object_id: np.ndarray
    material: np.ndarray
    hit: np.ndarray
    triangle: np.ndarray | None = None


def ray_buffer(origins: np.ndarray, directions: np.ndarray) -> np.ndarray:
    """Pack rays into the ``(N, 6)`` float32 ``(origin, direction)`` rows the ray caster reads.

    Args:
        origins: ``(N, 3)`` (or a broadcast view) ray origins, metres.
        directions: ``(N, 3)`` ray directions.
    """
    origins, directions = np.asarray(origins), np.asarray(directions)
    if origins.shape != directions.shape or origins.ndim != 2 or origins.shape[1] != 3:
        raise ValueError(
            f"rays need origins and directions of shape (N, 3), got {origins.shape} and {directions.shape}"
        )
    rays = np.empty((len(origins), 6), np.float32)
    for k in range(3):  # column by column: numpy loops fastest along the N rays
        rays[:, k] = origins[:, k]
        rays[:, 3 + k] = directions[:, k]
    return rays


def _open3d_scene(vertices: np.ndarray, triangles: np.ndarray) -> o3d.t.geometry.RaycastingScene:
    scene = o3d.t.geometry.RaycastingScene()
    mesh = o3d.t.geometry.TriangleMesh()
    mesh.vertex.positions = o3d.core.Tensor(np.ascontiguousarray(vertices, np.float32))
    mesh.triangle.indices = o3d.core.Tensor(np.ascontiguousarray(triangles, np.int32))
    scene.add_triangles(mesh)
    return scene


class FloorRaster:
    """Which floor triangle lies under each cell of a grid on the ``z = 0`` plane.

    A cell holds the index of the one floor triangle that contains the whole cell grown by
    ``margin`` (and that no other floor triangle touches), :attr:`NONE` where no floor triangle
    comes within ``margin`` of it, and :attr:`UNSURE` otherwise (a triangle edge crosses it,
    or floor triangles overlap there).

    Args:
        vertices: ``(T, 3, 2)`` float64 ``(x, y)`` of the floor triangles' corners, metres.
        ids: ``(T,)`` int64 the triangles' indices in the scene.
        cell: cell size, metres.
        margin: metres (see above).
    """

    NONE = _NO_FLOOR
    UNSURE = -1

    def __init__(self, vertices: np.ndarray, ids: np.ndarray, *, cell: float, margin: float) -> None:
        v = np.asarray(vertices, np.float64)
        if v.ndim != 3 or v.shape[1:] != (3, 2) or len(ids) != len(v):
            raise ValueError(f"FloorRaster needs (T, 3, 2) corners and (T,) ids, got {v.shape}, {np.shape(ids)}")
        self.cell = float(cell)
        self.origin = v.reshape(-1, 2).min(axis=0) - 2 * margin - self.cell
        top = v.reshape(-1, 2).max(axis=0) + 2 * margin + self.cell
        self.shape = tuple(int(k) for k in np.ceil((top - self.origin) / self.cell))  # (nx, ny)
        inside = np.zeros(self.shape, np.int32)  # triangles containing the grown cell
        touch = np.zeros(self.shape, np.int32)  # triangles touching it
        owner = np.full(self.shape, self.NONE, np.int64)
        half = self.cell / 2 + margin  # half size of the grown cell
        for corners, tid in zip(v, ids, strict=True):
            # Step 1: the cells of the triangle's bounding box and their centres.
            lo = np.floor((corners.min(axis=0) - margin - self.origin) / self.cell).astype(int)
            hi = np.floor((corners.max(axis=0) + margin - self.origin) / self.cell).astype(int) + 1
            ix, iy = np.meshgrid(np.arange(lo[0], hi[0]), np.arange(lo[1], hi[1]), indexing="ij")
            cx = self.origin[0] + (ix + 0.5) * self.cell
            cy = self.origin[1] + (iy + 0.5) * self.cell
            # Step 2: signed distance-like value of the centre to each edge's line (> 0
            # inside, the triangle wound either way) and the grown cell's reach along it.
            e1, e2 = corners[1] - corners[0], corners[2] - corners[0]
            area = e1[0] * e2[1] - e1[1] * e2[0]  # twice the signed area
            if area == 0:
                continue
            sign = np.sign(area)
            full, cut = np.ones(ix.shape, bool), np.zeros(ix.shape, bool)
            for k in range(3):
                a, b = corners[k], corners[(k + 1) % 3]
                e = b - a
                length = np.hypot(*e)
                dist = sign * (e[0] * (cy - a[1]) - e[1] * (cx - a[0])) / length
                reach = half * (abs(e[0]) + abs(e[1])) / length
                full &= dist > reach
                cut |= dist < -reach
            touched = ~cut  # conservative: may touch (separating-axis test on the 3 edges)
            inside[ix[full], iy[full]] += 1
            touch[ix[touched], iy[touched]] += 1
            owner[ix[full], iy[full]] = tid
        owner[(touch > 0) & ~((inside == 1) & (touch == 1))] = self.UNSURE
        self.owner = owner
        self._owner = owner.astype(np.int32)  # what lookups read (half the memory)
        # float32 lookups (:func:`_cell_index`): the first cell centre and cells per metre
        self._start = np.array([self.origin[0] + self.cell / 2, self.origin[1] + self.cell / 2], np.float32)
        self._inv_cell = np.float32(1.0 / self.cell)

    def lookup(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        """``(N,)`` int64 floor triangle (or :attr:`NONE` / :attr:`UNSURE`) at float32 points
        ``(N,)`` (any value off the grid, ``inf`` and ``nan`` included, gives :attr:`NONE`)."""
        x, y = np.asarray(x, np.float32).reshape(-1), np.asarray(y, np.float32).reshape(-1)
        if x.shape != y.shape:
            raise ValueError(f"FloorRaster.lookup needs x and y of one shape, got {x.shape} and {y.shape}")
        out = np.empty(len(x), np.int64)
        _floor_owners(x, y, self._owner, self._start, self._inv_cell, out)
        return out


@numba.njit(cache=True, nogil=True, error_model="numpy", inline="always")
def _cell_index(x, start, inv_cell, size):
    """The cell (0 .. ``size - 1``, else -1) of a raster whose cells are ``1 / inv_cell``
    metres wide, the first centred at ``start``, that float32 coordinate ``x`` rounds to
    (the nearest centre, ties to even; ``inf`` and ``nan``: -1)."""
    u = (x - start) * inv_cell
    if not abs(u) < np.float32(1e9):
        return -1
    i = int(np.rint(u))
    return i if 0 <= i < size else -1


@numba.njit(cache=True, nogil=True, error_model="numpy", inline="always")
def _floor_owner(owner, start, inv_cell, x, y):
    """:meth:`FloorRaster.lookup` of one point (``owner``: the raster's ``(nx, ny)``
    cells, ``start`` ``(2,)``)."""
    i = _cell_index(x, start[0], inv_cell, owner.shape[0])
    j = _cell_index(y, start[1], inv_cell, owner.shape[1])
    return _NO_FLOOR if i < 0 or j < 0 else owner[i, j]


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _floor_owners(x, y, owner, start, inv_cell, out):
    """:meth:`FloorRaster.lookup` of points ``(N,)`` into ``out`` ``(N,)``."""
    for k in range(x.shape[0]):
        out[k] = _floor_owner(owner, start, inv_cell, x[k], y[k])


class FootprintRaster:
    """Where on the floor plan triangles lie: cells covered by any triangle's ``(x, y)``
    bounding box grown by ``grow`` (conservative: a cell that no box reaches holds none of
    the triangles' points).

    Args:
        vertices: ``(T, 3, 2)`` float64 ``(x, y)`` of the triangles' corners, metres.
        cell: cell size, metres.
        grow: metres added around each bounding box.
    """

    def __init__(self, vertices: np.ndarray, *, cell: float, grow: float) -> None:
        v = np.asarray(vertices, np.float64)
        if v.ndim != 3 or v.shape[1:] != (3, 2):
            raise ValueError(f"FootprintRaster needs (T, 3, 2) corners, got {v.shape}")
        if cell <= 0 or grow < 0:
            raise ValueError(f"FootprintRaster needs cell > 0 and grow >= 0 metres, got {cell}, {grow}")
        self.cell = float(cell)
        lo, hi = v.min(axis=1) - grow, v.max(axis=1) + grow  # (T, 2) grown boxes
        corners = v.reshape(-1, 2) if len(v) else np.zeros((1, 2))
        self.origin = corners.min(axis=0) - grow - self.cell
        top = corners.max(axis=0) + grow + self.cell
        nx, ny = (int(k) for k in np.ceil((top - self.origin) / self.cell))
        # rows: y, columns: x. Each box counts once in every cell it overlaps: +1/-1 at its
        # corners of a difference table, summed up along both axes.
        i0 = np.floor((lo - self.origin) / self.cell).astype(np.int64)  # first cell (x, y)
        i1 = np.floor((hi - self.origin) / self.cell).astype(np.int64) + 1  # one past the last
        diff = np.zeros((ny + 1, nx + 1), np.int32)
        for cx, cy, sign in ((i0, i0, 1), (i1, i0, -1), (i0, i1, -1), (i1, i1, 1)):
            np.add.at(diff, (cy[:, 1], cx[:, 0]), sign)
        count = np.cumsum(np.cumsum(diff, axis=0), axis=1)[:ny, :nx]
        self.occupied = (count > 0).astype(np.uint8)
        self._start = np.array([self.origin[0] + self.cell / 2, self.origin[1] + self.cell / 2], np.float32)
        self._inv_cell = np.float32(1.0 / self.cell)

    def lookup(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        """``(R, C)`` uint8 occupancy (1: some box reaches the cell; off the raster, ``inf``
        and ``nan`` included: 1) at float32 points ``(R, C)``."""
        if np.shape(x) != np.shape(y) or np.ndim(x) != 2:
            raise ValueError(
                f"FootprintRaster.lookup needs x and y of one 2D shape, got {np.shape(x)} and {np.shape(y)}"
            )
        out = np.empty(np.shape(x), np.uint8)
        _occupancy(
            np.asarray(x, np.float32).reshape(-1), np.asarray(y, np.float32).reshape(-1),
            self.occupied, self._start, self._inv_cell, out.reshape(-1),
        )
        return out


@numba.njit(cache=True, nogil=True, error_model="numpy", inline="always")
def _occupied(occupied, start, inv_cell, x, y):
    """:meth:`FootprintRaster.lookup` of one point (``occupied``: the raster's ``(ny, nx)``
    cells, ``start`` ``(2,)``): 1 off the raster."""
    i = _cell_index(x, start[0], inv_cell, occupied.shape[1])
    j = _cell_index(y, start[1], inv_cell, occupied.shape[0])
    return 1 if i < 0 or j < 0 else occupied[j, i]


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _occupancy(x, y, occupied, start, inv_cell, out):
    """:meth:`FootprintRaster.lookup` of points ``(N,)`` into ``out`` ``(N,)``."""
    for k in range(x.shape[0]):
        out[k] = _occupied(occupied, start, inv_cell, x[k], y[k])


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _fan_clear(cos_az, sin_az, radii, ox, oy, occupied, start, inv_cell, bins, reach, out):
    """:meth:`FloorFan.clear`: each bin's free run (the distance of its first occupied
    sample ``radii`` along ``(cos_az, sin_az)`` from ``(ox, oy)``, ``inf`` where none is),
    then ray ``i`` clear where ``reach[i]`` lies within its bin's run."""
    free = np.empty(cos_az.shape[0], np.float32)
    for b in range(cos_az.shape[0]):
        free[b] = np.inf
        for k in range(radii.shape[0]):
            if _occupied(occupied, start, inv_cell, cos_az[b] * radii[k] + ox, sin_az[b] * radii[k] + oy):
                free[b] = radii[k]
                break
    for i in range(bins.shape[0]):
        out[i] = reach[i] < free[bins[i]]


class FloorFan:
    """Which of a sensor's downward rays reach the floor clear of every other triangle.

    The rays share one origin, ``height`` above the floor, and are fixed in the body frame
    (e.g. the range camera's on the robot); the floor point of ray ``i`` lies ``r_i`` metres
    from the origin's foot along the ray's body azimuth. Per pose:

    1. **fan**: the azimuths of the rays are split into ``bins`` equal bins, and the floor plan
       is sampled every ``step`` metres along each bin's centre line from the origin's foot,
       on the :class:`FootprintRaster` of every triangle of the scene but the floor's that
       reaches into the band from 1 mm below the floor up to ``height``;
    2. **free run**: ``D_b``, the distance of bin ``b``'s first occupied sample;
    3. **clear**: ray ``i`` of bin ``b`` is clear where ``r_i + 1 mm + step < D_b``.

    Why this is exact: a point of another triangle on ray ``i`` before ``z = -1 mm`` lies
    within ``r_i + 1 mm`` horizontally and within ``r sin(dθ / 2)`` of the bin's centre line
    (``dθ`` the bin width), so a sample of that line lies within
    ``sqrt((step / 2)^2 + (r sin(dθ / 2))^2)`` of it, at most ``step / 2`` farther out; the
    raster grows each footprint by that reach plus a cell (the sampling's rounding) and so
    marks that sample, and ``D_b <= r_i + 1 mm + step / 2``.

    Args:
        rays_body: ``(N, 3)`` unit ray directions in the body frame (``z`` up).
        height: the origin's height above the floor, metres (> 0).
        bins: azimuth bins of the fan.
        step: metres between samples along a bin.
        max_range: floor points farther than this (metres) are never clear.
    """

    def __init__(
        self,
        rays_body: np.ndarray,
        height: float,
        *,
        bins: int = 256,
        step: float = 0.02,
        max_range: float = 8.0,
    ) -> None:
        d = np.asarray(rays_body, np.float64)
        if d.ndim != 2 or d.shape[1] != 3:
            raise ValueError(f"FloorFan needs rays_body of shape (N, 3), got {d.shape}")
        if height <= 0 or bins < 1 or step <= 0 or max_range <= 0:
            raise ValueError(
                f"FloorFan needs height > 0, bins >= 1, step > 0 and max_range > 0, got "
                f"{height}, {bins}, {step}, {max_range}"
            )
        self.height, self.step = float(height), float(step)
        # Horizontal distance from the origin's foot to each ray's floor point (inf: none).
        horizontal = np.hypot(d[:, 0], d[:, 1])
        with np.errstate(divide="ignore", invalid="ignore"):
            reach = np.where(d[:, 2] < 0, height * horizontal / -d[:, 2], np.inf)
        reach[~(reach <= max_range)] = np.inf
        azimuth = np.arctan2(d[:, 1], d[:, 0])
        down = np.isfinite(reach)
        lo, hi = (azimuth[down].min(), azimuth[down].max()) if down.any() else (0.0, 0.0)
        if hi - lo > np.pi:  # a fan that may wrap around the back: bin the whole circle
            lo, hi = -np.pi, np.pi
        width = max(hi - lo, 1e-9) / bins
        self.bin = np.clip(np.floor((azimuth - lo) / width), 0, bins - 1).astype(np.intp)
        # the rays' test distance, r + 1 mm (the tie margin past the floor) + step
        self.reach = (reach + _TIE_MARGIN + step).astype(np.float32)
        far = float(reach[down].max()) if down.any() else 0.0
        samples = int(np.ceil((far + _TIE_MARGIN + 2 * step) / step)) + 1
        self.radii = (np.arange(samples) * step).astype(np.float32)
        self.bin_azimuth = lo + (np.arange(bins) + 0.5) * width
        lateral = far * math.sin(width / 2) if down.any() else 0.0
        self.grow = math.hypot(step / 2, lateral) + _FOOTPRINT_CELL + _TIE_MARGIN

    def clear(self, scene: Scene, origin_xy: np.ndarray, yaw: float) -> np.ndarray:
        """``(N,)`` bool: rays certain to meet nothing but the floor before ``z = 0`` (1 mm
        beyond included), for the body at world heading ``yaw`` (radians) with the rays'
        origin at ``origin_xy`` ``(2,)`` (metres, world)."""
        raster = scene.footprints(self.height, self.grow)
        az = self.bin_azimuth + yaw
        out = np.empty(len(self.bin), bool)
        _fan_clear(
            np.cos(az).astype(np.float32), np.sin(az).astype(np.float32), self.radii,
            np.float32(origin_xy[0]), np.float32(origin_xy[1]), raster.occupied, raster._start,
            raster._inv_cell, self.bin, self.reach, out,
        )
        return out


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _fill_hits(
    rays, t, triangle, normals, first_vertex, viewpoint, shared_origin, tri_semantic,
    tri_object, tri_material, point, normal, semantic, object_id, material, hit,
):
    """:meth:`Scene.hits` per ray: the planar ``(3, N)`` hit ``point`` (the origin for a
    miss), the ``normal`` of the hit triangle facing the ray's origin (per triangle from
    ``viewpoint`` ``(3,)`` if ``shared_origin``: the side the viewpoint lies on; else by
    the ray's direction) and the per-triangle attributes (the tables' last row: misses).

    ``normals``, ``first_vertex``: ``(3, T + 1)`` planar unit normals and first corners of
    the triangles (0 for the miss row)."""
    n_tri = normals.shape[1] - 1
    zero = np.float32(0.0)
    for i in range(rays.shape[0]):
        tri = triangle[i]
        is_hit = tri < n_tri
        d = t[i] if is_hit else zero
        for k in range(3):
            point[k, i] = rays[i, 3 + k] * d + rays[i, k]
        n0, n1, n2 = normals[0, tri], normals[1, tri], normals[2, tri]
        if shared_origin:  # n . (v0 - o) > 0: the viewpoint lies behind the normal
            side = zero + n0 * (first_vertex[0, tri] - viewpoint[0])
            side += n1 * (first_vertex[1, tri] - viewpoint[1])
            side += n2 * (first_vertex[2, tri] - viewpoint[2])
            flip = side > 0
        else:
            flip = n0 * rays[i, 3] + n1 * rays[i, 4] + n2 * rays[i, 5] > 0
        if flip:
            n0, n1, n2 = -n0, -n1, -n2
        normal[0, i], normal[1, i], normal[2, i] = n0, n1, n2
        semantic[i] = tri_semantic[tri]
        object_id[i] = tri_object[tri]
        material[i] = tri_material[tri]
        hit[i] = is_hit


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _floor_points(rays, owner, start, inv_cell, clear, t_floor, floor_owner, cast):
    """Step 1 of :meth:`Scene.intersect`'s floor shortcut: the distance ``t_floor`` ``(N,)``
    along each ray ``(N, 6)`` to ``z = 0`` (> 0: downward from above or upward from below;
    the floor is hit from either side) and the :class:`FloorRaster` cell's ``floor_owner``
    there; the rays to cast into ``cast`` (all but the ``clear`` ones, if given, whose floor
    triangle is sure); returns their count."""
    use_clear = clear.shape[0] > 0
    count = 0
    for i in range(rays.shape[0]):
        t = -(rays[i, 2] / rays[i, 5])
        f = _floor_owner(owner, start, inv_cell, rays[i, 3] * t + rays[i, 0], rays[i, 4] * t + rays[i, 1])
        t_floor[i], floor_owner[i] = t, f
        if not (use_clear and clear[i] and f >= 0 and t > 0):
            cast[count] = i
            count += 1
    return count


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _choose_floor(t_floor, floor_owner, t, triangle, margin, redo):
    """Step 3 of the floor shortcut, in place on the cast's ``t`` and ``triangle``: the
    floor where it is nearer than the other hit by more than ``margin`` (metres) and its
    cell is sure; the rays to cast again in full into ``redo`` (near a tie or on an unsure
    cell, and not starting below the floor); returns their count."""
    count = 0
    for i in range(t.shape[0]):
        gap = t_floor[i] - t[i]  # -inf where the other cast missed
        f = floor_owner[i]
        if gap < -margin and f >= 0 and t_floor[i] > 0:
            t[i], triangle[i] = t_floor[i], f
        elif gap <= margin and f != _NO_FLOOR and t_floor[i] >= 0:
            redo[count] = i
            count += 1
    return count


class Scene:
    """A static world of triangles with per-triangle attributes, ready for ray casting.

    Args:
        parts: the world's mesh parts.
        nthreads: threads Open3D may use per cast (0 = all cores). Benchmarks use 1.
        floor_shortcut: cast the floor analytically (see the module docstring; the same
            hits, faster); ``False`` casts every ray through the one full hierarchy.
    """

    def __init__(self, parts: list[MeshPart], *, nthreads: int = 0, floor_shortcut: bool = True) -> None:
        from omnideep.classes import SEMANTIC

        if not parts:
            raise ValueError("Scene needs at least one MeshPart")
        offsets = np.cumsum([0] + [len(p.vertices) for p in parts])
        self.vertices = np.concatenate([p.vertices for p in parts]).astype(np.float32)
        self.triangles = np.concatenate(
            [p.triangles + off for p, off in zip(parts, offsets[:-1], strict=True)]
        ).astype(np.int32)
        counts = [len(p.triangles) for p in parts]
        self.tri_semantic = np.repeat([p.semantic for p in parts], counts).astype(np.uint8)
        self.tri_object = np.repeat([p.object_id for p in parts], counts).astype(np.int32)
        self.tri_material = np.repeat([p.material for p in parts], counts).astype(np.int32)
        # Unit normals per triangle (their sign is fixed per ray: facing its origin).
        v = self.vertices.astype(np.float64)[self.triangles]
        normal = np.cross(v[:, 1] - v[:, 0], v[:, 2] - v[:, 0])
        length = np.linalg.norm(normal, axis=1, keepdims=True)
        normal = np.divide(normal, length, out=np.zeros_like(normal), where=length > 0)
        self.tri_normal = normal.astype(np.float32)
        # Per-triangle tables with one more row, read by misses (triangle = num_triangles).
        self._semantic = np.append(self.tri_semantic, SEMANTIC.index("void")).astype(np.uint8)
        self._object = np.append(self.tri_object, -1).astype(np.int32)
        self._material = np.append(self.tri_material, -1).astype(np.int32)
        self._normal = np.ascontiguousarray(
            np.concatenate([self.tri_normal, np.zeros((1, 3), np.float32)]).T
        )  # (3, T + 1) planar
        self.nthreads = nthreads
        self._scene = _open3d_scene(self.vertices, self.triangles)
        self._first_vertex: np.ndarray | None = None  # (3, T + 1) planar, for hits
        self._footprints: dict[tuple[float, float], FootprintRaster] = {}
        # The floor shortcut: a hierarchy without the floor triangles (z = 0, facing up)
        # and the floor raster.
        self._floor: FloorRaster | None = None
        corners = self.vertices[self.triangles]
        floor = (corners[:, :, 2] == 0).all(axis=1) & (self.tri_normal[:, 2] > 0.5)
        self._floor_mask = floor
        self.floor_shortcut = bool(floor_shortcut and floor.any() and (~floor).any())
        if self.floor_shortcut:
            floor_ids = np.flatnonzero(floor)
            # the floor triangles collapse to a point: never hit, and every other triangle
            # keeps its index
            rest = self.triangles.copy()
            rest[floor_ids] = rest[floor_ids, :1]
            self._rest = _open3d_scene(self.vertices, rest)
            self._floor = FloorRaster(
                corners[floor_ids, :, :2].astype(np.float64),
                floor_ids,
                cell=_FLOOR_CELL,
                margin=_FLOOR_MARGIN,
            )

    @property
    def num_triangles(self) -> int:
        return len(self.triangles)

    def footprints(self, height: float, grow: float) -> FootprintRaster:
        """The :class:`FootprintRaster` of every triangle but the floor's that reaches into
        the band from 1 mm below the floor to ``height`` metres, each grown by ``grow``
        metres (built once per pair, cached)."""
        key = (float(height), float(grow))
        cache = self._footprints
        if key not in cache:
            corners = self.vertices[self.triangles].astype(np.float64)  # (T, 3, 3)
            z = corners[:, :, 2]
            band = (z.min(axis=1) <= height + _TIE_MARGIN) & (z.max(axis=1) >= -_TIE_MARGIN)
            cache[key] = FootprintRaster(
                corners[band & ~self._floor_mask, :, :2], cell=_FOOTPRINT_CELL, grow=grow
            )
        return cache[key]

    @staticmethod
    def _check_rays(rays: np.ndarray) -> np.ndarray:
        if not (
            isinstance(rays, np.ndarray)
            and rays.dtype == np.float32
            and rays.ndim == 2
            and rays.shape[1] == 6
            and rays.flags.c_contiguous
        ):
            raise ValueError(
                "rays must be a C-contiguous (N, 6) float32 array of (origin, direction) rows "
                f"(see ray_buffer), got {getattr(rays, 'shape', None)} {getattr(rays, 'dtype', None)}"
            )
        return rays

    def cast(self, origins: np.ndarray, directions: np.ndarray) -> Hits:
        """Cast rays ``(N, 3)`` from ``origins`` along unit ``directions``; returns :class:`Hits`."""
        return self.cast_rays(ray_buffer(origins, directions))

    def intersect(
        self, rays: np.ndarray, *, clear: np.ndarray | None = None
    ) -> tuple[np.ndarray, np.ndarray]:
        """The nearest hit of each ray, and nothing else (the lean path of :meth:`cast_rays`).

        Args:
            rays: ``(N, 6)`` float32 C-contiguous ``(origin, unit direction)`` rows
                (:func:`ray_buffer`); read in place.
            clear: optional ``(N,)`` bool, rays known to meet no triangle but the floor's
                before they reach ``z = 0`` and 1 mm beyond (:meth:`FloorFan.clear`); where
                the floor raster is sure of the floor triangle they are not cast (the same
                result). Ignored without the floor shortcut.

        Returns:
            ``t (N,)`` float32 metres (``inf`` for a miss) and ``triangle (N,)`` int64 (the
            hit triangle's index, :attr:`num_triangles` for a miss).
        """
        rays = self._check_rays(rays)
        if self._floor is None:
            return self._cast(self._scene, rays)
        if clear is not None:
            clear = np.asarray(clear, bool)
            if clear.shape != (len(rays),):
                raise ValueError(f"clear must have shape ({len(rays)},) like the rays, got {clear.shape}")
        return self._intersect_floor_shortcut(rays, self._floor, clear)

    def _cast(
        self, scene: o3d.t.geometry.RaycastingScene, rays: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """Nearest hits through one hierarchy (both share the triangle indices)."""
        res = scene.cast_rays(o3d.core.Tensor.from_numpy(rays), nthreads=self.nthreads)
        triangle = res["primitive_ids"].numpy().astype(np.int64)
        np.minimum(triangle, self.num_triangles, out=triangle)  # the miss id is 2^32 - 1
        return res["t_hit"].numpy(), triangle

    def _intersect_floor_shortcut(
        self, rays: np.ndarray, floor: FloorRaster, clear: np.ndarray | None = None
    ) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`intersect` through the hierarchy without the floor plus the analytic floor."""
        n = len(rays)
        # Step 1: where each ray meets z = 0 and the floor triangle there; the rays to cast
        # (a clear ray on a sure floor triangle has nothing before the floor: not cast).
        t_floor, owner = np.empty(n, np.float32), np.empty(n, np.int64)
        cast = np.empty(n, np.int64)
        count = _floor_points(
            rays, floor._owner, floor._start, floor._inv_cell, clear if clear is not None else np.zeros(0, bool),
            t_floor, owner, cast,
        )
        # Step 2: the nearest hit that is not the floor (a ray not cast reads as a miss).
        if count == n:
            t_rest, tri_rest = self._cast(self._rest, rays)
        else:
            t_rest, tri_rest = np.full(n, np.inf, np.float32), np.full(n, self.num_triangles, np.int64)
            if count:
                cast = cast[:count]
                t_rest[cast], tri_rest[cast] = self._cast(self._rest, np.take(rays, cast, axis=0))
        # Step 3: the floor where it is clearly nearer; rays near a tie, on an unsure floor
        # cell or starting on the floor are cast through the full hierarchy.
        redo = np.empty(n, np.int64)
        count = _choose_floor(t_floor, owner, t_rest, tri_rest, np.float32(_TIE_MARGIN), redo)
        if count:
            idx = redo[:count]
            t_rest[idx], tri_rest[idx] = self._cast(self._scene, np.take(rays, idx, axis=0))
        return t_rest, tri_rest

    def triangle_normals(self, triangle: np.ndarray) -> np.ndarray:
        """``(3, N)`` float32 planar unit normals of triangles ``(N,)`` (indices as
        :meth:`intersect` returns them; 0 for a miss), on the side their winding gives."""
        return np.take(self._normal, triangle, axis=1)

    def triangle_materials(self, triangle: np.ndarray) -> np.ndarray:
        """``(N,)`` int32 material of triangles ``(N,)`` (as :meth:`intersect` returns them;
        -1 for a miss)."""
        return np.take(self._material, triangle)

    def cast_rays(self, rays: np.ndarray, *, viewpoint: np.ndarray | None = None) -> Hits:
        """:meth:`cast` of rays packed as ``(N, 6)`` float32 rows (:func:`ray_buffer`).

        Always through the full hierarchy (never the floor shortcut of :meth:`intersect`):
        shading reads the hit points, and these are then the ray caster's to the last bit.

        Args:
            rays: the rays.
            viewpoint: optional ``(3,)`` origin that every ray shares (a camera's), metres:
                the normals are then turned to face it once per triangle (see :meth:`hits`).
        """
        t, triangle = self._cast(self._scene, self._check_rays(rays))
        return self.hits(rays, t, triangle, viewpoint=viewpoint)

    def hits(
        self,
        rays: np.ndarray,
        t: np.ndarray,
        triangle: np.ndarray,
        *,
        viewpoint: np.ndarray | None = None,
    ) -> Hits:
        """:class:`Hits` of ``rays`` (``(N, 6)``) from their :meth:`intersect` result.

        Args:
            rays, t, triangle: the rays and their :meth:`intersect` result.
            viewpoint: optional ``(3,)`` origin that every ray shares, metres. A ray from it
                meets a triangle's plane from the side the viewpoint lies on, so the normals
                are turned to face it once per triangle instead of once per ray (the same
                sides, but for rays that graze a plane through the viewpoint).
        """
        rays = self._check_rays(rays)
        n = len(rays)
        if np.shape(t) != (n,) or np.shape(triangle) != (n,):
            raise ValueError(f"hits needs t and triangle of shape ({n},), got {np.shape(t)}, {np.shape(triangle)}")
        if self._first_vertex is None:
            self._first_vertex = np.ascontiguousarray(
                np.concatenate([self.vertices[self.triangles[:, 0]], np.zeros((1, 3), np.float32)]).T
            )
        point, normal = np.empty((3, n), np.float32), np.empty((3, n), np.float32)
        semantic, hit = np.empty(n, np.uint8), np.empty(n, bool)
        object_id, material = np.empty(n, np.int32), np.empty(n, np.int32)
        _fill_hits(
            rays, np.asarray(t, np.float32), np.asarray(triangle, np.int64), self._normal,
            self._first_vertex,
            np.zeros(3, np.float32) if viewpoint is None else np.asarray(viewpoint, np.float32).reshape(3),
            viewpoint is not None, self._semantic, self._object, self._material,
            point, normal, semantic, object_id, material, hit,
        )
        return Hits(
            t=t,
            point=point.T,
            normal=normal.T,
            semantic=semantic,
            object_id=object_id,
            material=material,
            hit=hit,
            triangle=triangle,
        )

    def occluded(
        self, origins: np.ndarray, directions: np.ndarray, distances: np.ndarray
    ) -> np.ndarray:
        """Whether anything lies on each ray between ``1e-3`` m and ``distances`` (shadow rays).

        Returns:
            ``(N,)`` bool.
        """
        # Open3D takes one scalar tfar: scale each direction by its segment length instead.
        eps = np.float32(1e-3)
        d = np.asarray(directions, np.float32)
        dist = np.asarray(distances, np.float32)
        n = len(d)
        if d.shape != (n, 3) or np.shape(origins) != (n, 3) or dist.shape != (n,):
            raise ValueError(
                f"occluded needs origins and directions (N, 3) and distances (N,), got "
                f"{np.shape(origins)}, {d.shape} and {dist.shape}"
            )
        o = np.asarray(origins)
        length = np.maximum(dist - 2 * eps, np.float32(0.0))
        rays = np.empty((len(d), 6), np.float32)
        for k in range(3):  # column by column: numpy loops fastest along the N rays
            np.multiply(d[:, k], eps, out=rays[:, k])
            rays[:, k] += o[:, k]
            np.multiply(d[:, k], length, out=rays[:, 3 + k])
        return self.occluded_segments(rays)

    def occluded_segments(self, rays: np.ndarray) -> np.ndarray:
        """Whether anything lies on each segment ``origin + s * offset``, ``0 <= s <= 1``.

        Args:
            rays: ``(N, 6)`` float32 C-contiguous ``(origin, offset)`` rows, metres.

        Returns:
            ``(N,)`` bool.
        """
        res = self._scene.test_occlusions(
            o3d.core.Tensor.from_numpy(self._check_rays(rays)),
            tnear=0.0,
            tfar=1.0,
            nthreads=self.nthreads,
        )
        return res.numpy().view(np.bool_)
