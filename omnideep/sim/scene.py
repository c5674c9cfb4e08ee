"""Ray casting against a static triangle world, with per-triangle ground truth.

A :class:`Scene` merges :class:`MeshPart` s (triangles plus their semantic class, object id
and material) into one Open3D ``RaycastingScene``; :meth:`Scene.cast` returns a
:class:`Hits` record whose per-ray attributes are looked up from the hit triangle. Every
sensor of the simulator (omni camera, range camera, laser, sonar) casts through here.

World frame: metres, ``z`` up, the floor at ``z = 0`` (docs/CONVENTIONS.md).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import open3d as o3d

__all__ = ["MeshPart", "Hits", "Scene", "box_part"]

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
    """

    t: np.ndarray
    point: np.ndarray
    normal: np.ndarray
    semantic: np.ndarray
    object_id: np.ndarray
    material: np.ndarray
    hit: np.ndarray


class Scene:
    """A static world of triangles with per-triangle attributes, ready for ray casting.

    Args:
        parts: the world's mesh parts.
        nthreads: threads Open3D may use per cast (0 = all cores). Benchmarks use 1.
    """

    def __init__(self, parts: list[MeshPart], *, nthreads: int = 0) -> None:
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
    def _rays(origins: np.ndarray, directions: np.ndarray) -> o3d.core.Tensor:
        origins = np.asarray(origins, dtype=np.float32)
        directions = np.asarray(directions, dtype=np.float32)
        if origins.shape != directions.shape or origins.ndim != 2 or origins.shape[1] != 3:
            raise ValueError(
                f"rays need origins and directions of shape (N, 3), got {origins.shape} and {directions.shape}"
            )
        return o3d.core.Tensor(np.ascontiguousarray(np.concatenate([origins, directions], axis=1)))

    def cast(self, origins: np.ndarray, directions: np.ndarray) -> Hits:
        """Cast rays ``(N, 3)`` from ``origins`` along unit ``directions``; returns :class:`Hits`."""
        from omnideep.classes import SEMANTIC

        res = self._scene.cast_rays(self._rays(origins, directions), nthreads=self.nthreads)
        t = res["t_hit"].numpy()
        prim = res["primitive_ids"].numpy()
        hit = prim != _MISS
        idx = np.where(hit, prim, 0).astype(np.int64)
        normal = res["primitive_normals"].numpy()
        d = np.asarray(directions, dtype=np.float32)
        flip = np.einsum("ij,ij->i", normal, d) > 0
        normal = np.where(flip[:, None], -normal, normal)
        normal[~hit] = 0.0
        point = np.asarray(origins, np.float32) + d * np.where(hit, t, 0.0)[:, None]
        semantic = np.where(hit, self.tri_semantic[idx], SEMANTIC.index("void")).astype(np.uint8)
        return Hits(
            t=np.where(hit, t, np.inf).astype(np.float32),
            point=point.astype(np.float32),
            normal=normal.astype(np.float32),
            semantic=semantic,
            object_id=np.where(hit, self.tri_object[idx], -1).astype(np.int32),
            material=np.where(hit, self.tri_material[idx], -1).astype(np.int32),
            hit=hit,
        )

    def occluded(self, origins: np.ndarray, directions: np.ndarray, distances: np.ndarray) -> np.ndarray:
        """Whether anything lies on each ray between ``1e-3`` m and ``distances`` (shadow rays).

        Returns:
            ``(N,)`` bool.
        """
        # Open3D takes one scalar tfar: scale each direction by its segment length instead.
        eps = 1e-3
        d = np.asarray(directions, np.float32)
        dist = np.asarray(distances, np.float32)
        o = np.asarray(origins, np.float32) + eps * d
        seg = d * np.maximum(dist - 2 * eps, 0.0)[:, None]
        rays = self._rays(o, seg)
        res = self._scene.test_occlusions(rays, tnear=0.0, tfar=1.0, nthreads=self.nthreads)
        return res.numpy().astype(bool)
