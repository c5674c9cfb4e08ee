"""Ray casting against a static triangle world, with per-triangle ground truth.

A :class:`Scene` merges :class:`MeshPart` s (triangles plus their semantic class, object id
and material) into one Open3D ``RaycastingScene``; :meth:`Scene.cast` returns a
:class:`Hits` record whose per-ray attributes are looked up from the hit triangle. Every
sensor of the simulator (omni camera, range camera, laser, sonar) casts through here, with
its rays packed once as ``(N, 6)`` float32 rows (:func:`ray_buffer`,
:func:`omnideep.sim.omnicam.world_rays`) that Open3D reads in place; :meth:`Scene.intersect`
is the lean path (distance and triangle id only) for sensors that need little per hit.

World frame: metres, ``z`` up, the floor at ``z = 0`` (docs/CONVENTIONS.md).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import open3d as o3d

__all__ = ["MeshPart", "Hits", "Scene", "box_part", "ray_buffer"]

_MISS = np.uint32(o3d.t.geometry.RaycastingScene.INVALID_ID)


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


class Scene:
    """A static world of triangles with per-triangle attributes, ready for ray casting.

    Args:
        parts: the world's mesh parts.
        nthreads: threads Open3D may use per cast (0 = all cores). Benchmarks use 1.
    """

    def __init__(self, parts: list[MeshPart], *, nthreads: int = 0) -> None:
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
        self._scene = o3d.t.geometry.RaycastingScene()
        mesh = o3d.t.geometry.TriangleMesh()
        mesh.vertex.positions = o3d.core.Tensor(self.vertices)
        mesh.triangle.indices = o3d.core.Tensor(self.triangles)
        self._scene.add_triangles(mesh)

    @property
    def num_triangles(self) -> int:
        return len(self.triangles)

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

    def intersect(self, rays: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The nearest hit of each ray, and nothing else (the lean path of :meth:`cast_rays`).

        Args:
            rays: ``(N, 6)`` float32 C-contiguous ``(origin, unit direction)`` rows
                (:func:`ray_buffer`); read in place.

        Returns:
            ``t (N,)`` float32 metres (``inf`` for a miss) and ``triangle (N,)`` int64 (the
            hit triangle's index, :attr:`num_triangles` for a miss).
        """
        res = self._scene.cast_rays(
            o3d.core.Tensor.from_numpy(self._check_rays(rays)), nthreads=self.nthreads
        )
        triangle = res["primitive_ids"].numpy().astype(np.int64)
        np.minimum(triangle, self.num_triangles, out=triangle)  # the miss id is 2^32 - 1
        return res["t_hit"].numpy(), triangle

    def triangle_normals(self, triangle: np.ndarray) -> np.ndarray:
        """``(3, N)`` float32 planar unit normals of triangles ``(N,)`` (indices as
        :meth:`intersect` returns them; 0 for a miss), on the side their winding gives."""
        return np.take(self._normal, triangle, axis=1)

    def triangle_materials(self, triangle: np.ndarray) -> np.ndarray:
        """``(N,)`` int32 material of triangles ``(N,)`` (as :meth:`intersect` returns them;
        -1 for a miss)."""
        return np.take(self._material, triangle)

    def cast_rays(self, rays: np.ndarray) -> Hits:
        """:meth:`cast` of rays packed as ``(N, 6)`` float32 rows (:func:`ray_buffer`)."""
        t, triangle = self.intersect(rays)
        return self.hits(rays, t, triangle)

    def hits(self, rays: np.ndarray, t: np.ndarray, triangle: np.ndarray) -> Hits:
        """:class:`Hits` of ``rays`` (``(N, 6)``) from their :meth:`intersect` result."""
        hit = triangle < self.num_triangles
        t0 = np.where(hit, t, np.float32(0.0))
        # planar (3, N) hit points and normals; the normal is turned to face the ray's origin
        point = np.empty((3, len(t)), np.float32)
        for k in range(3):
            np.multiply(rays[:, 3 + k], t0, out=point[k])
            point[k] += rays[:, k]
        normal = self.triangle_normals(triangle)
        dot = normal[0] * rays[:, 3]
        dot += normal[1] * rays[:, 4]
        dot += normal[2] * rays[:, 5]
        normal *= np.where(dot > 0, np.float32(-1.0), np.float32(1.0))
        return Hits(
            t=t,
            point=point.T,
            normal=normal.T,
            semantic=np.take(self._semantic, triangle),
            object_id=np.take(self._object, triangle),
            material=np.take(self._material, triangle),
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
