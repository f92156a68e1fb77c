"""Ray casting against the world with open3d's ``RaycastingScene`` (CPU, Embree; no display, no GPU).

The static mesh is built into one scene once per work unit; the agents of one instant into a second, small
scene. A cast returns the nearer hit of the two. Triangle indices ``tri`` index the concatenation
(static triangles, then dynamic ones), whose attributes :class:`Caster` exposes.

Each ray is independent and the nearest hit does not depend on the BVH's layout or the thread count, so a
cast is deterministic (checked in the tests by rendering with 1 and 2 threads).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Optional

import numpy as np
import open3d as o3d

from pipeline.synth.meshes import Mesh, TriangleAttributes, TriangleTable


def _scene(mesh: Mesh, nthreads: int) -> o3d.t.geometry.RaycastingScene:
    scene = o3d.t.geometry.RaycastingScene(nthreads=nthreads)
    scene.add_triangles(o3d.core.Tensor(np.ascontiguousarray(mesh.vertices, dtype=np.float32)),
                        o3d.core.Tensor(np.ascontiguousarray(mesh.triangles, dtype=np.uint32)))
    return scene


def _pack(origins: np.ndarray, dirs: np.ndarray) -> np.ndarray:
    """(N, 6) float32 rays (origin, direction) from origins (3,) or (N, 3) and directions (N, 3)."""
    rays = np.empty((dirs.shape[0], 6), np.float32)
    rays[:, :3] = origins
    rays[:, 3:] = dirs
    return rays


def _tensor(rays: np.ndarray) -> o3d.core.Tensor:
    """The (N, 6) float32 rays as an open3d tensor sharing their memory."""
    return o3d.core.Tensor.from_numpy(np.ascontiguousarray(rays, dtype=np.float32))


@dataclass(frozen=True)
class Hits:
    """Nearest hits of N rays: distance ``t`` (N,) float32 in units of the ray direction's length (inf: none)
    and triangle ``tri`` (N,) (-1: none), an index into :attr:`Caster.mesh` and :attr:`Caster.normals`."""

    t: np.ndarray
    tri: np.ndarray

    @property
    def hit(self) -> np.ndarray:
        return self.tri >= 0


def face_normals(mesh: Mesh) -> np.ndarray:
    """Unit normals (T, 3) float32 of the triangles (by the right-hand rule of their vertex order)."""
    if len(mesh) == 0:
        return np.zeros((0, 3), np.float32)
    v = mesh.vertices
    f = mesh.triangles
    n = np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]])
    return (n / np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-12)).astype(np.float32)


class Caster:
    """Casts rays against a static mesh plus the dynamic mesh of one instant.

    Attributes:
        mesh: :class:`TriangleAttributes` of the static triangles followed by the dynamic ones (the indices
            ``Hits.tri`` refer to); normals: their unit normals (T, 3). Both are replaced by :meth:`set_dynamic`.
    """

    mesh: TriangleAttributes
    normals: np.ndarray

    def __init__(self, static: Mesh, nthreads: int = 1):
        self.nthreads = nthreads
        self.static = static
        self._static_scene = _scene(static, nthreads) if len(static) else None
        self._table = TriangleTable(static, face_normals(static))
        self.n_static = len(static)
        self.set_dynamic(Mesh.empty())

    def set_dynamic(self, dynamic: Mesh) -> None:
        """Replace the dynamic mesh (agents at one instant)."""
        self.dynamic = dynamic
        self._dyn_scene = _scene(dynamic, self.nthreads) if len(dynamic) else None
        self._table.set_tail(dynamic, face_normals(dynamic))
        self.mesh, self.normals = self._table.attributes, self._table.normals

    def cast(self, origins: np.ndarray, dirs: np.ndarray, t_max: float = np.inf,
             dynamic_rays: Optional[np.ndarray] = None) -> Hits:
        """Nearest hits of rays ``origins`` (3,) or (N, 3) + t * ``dirs`` (N, 3) with t <= ``t_max``.

        ``dynamic_rays`` (indices) limits the cast against the dynamic mesh to those rays (the caller knows
        the others cannot reach an agent); None casts all.
        """
        return self.cast_rays(_pack(origins, dirs), t_max, dynamic_rays)

    def cast_rays(self, rays: np.ndarray, t_max: float = np.inf, dynamic_rays: Optional[np.ndarray] = None) -> Hits:
        """:meth:`cast` for rays already packed as (N, 6) float32 rows (origin, direction), C-contiguous (read in
        place, not copied)."""
        N = rays.shape[0]
        t = np.full(N, np.inf, np.float32)
        tri = np.full(N, -1, np.int64)
        if self._static_scene is not None:
            r = self._static_scene.cast_rays(_tensor(rays), nthreads=self.nthreads)
            t = r["t_hit"].numpy().copy()
            tri = r["primitive_ids"].numpy().astype(np.int64)
            tri[~np.isfinite(t)] = -1
        if self._dyn_scene is not None:
            sub = np.arange(N) if dynamic_rays is None else np.asarray(dynamic_rays)
            if len(sub):
                r = self._dyn_scene.cast_rays(_tensor(rays[sub]), nthreads=self.nthreads)
                t1 = r["t_hit"].numpy().copy()
                better = np.flatnonzero(t1 < t[sub])
                t[sub[better]] = t1[better]
                tri[sub[better]] = r["primitive_ids"].numpy()[better].astype(np.int64) + self.n_static
        far = t > t_max
        t[far] = np.inf
        tri[far] = -1
        return Hits(t, tri)

    def normals_at(self, tri: np.ndarray, dirs: np.ndarray) -> np.ndarray:
        """Unit normals (M, 3) of triangles ``tri`` (M,), turned to face against ``dirs`` (M, 3)."""
        n = self.normals[tri]
        flip = np.einsum("ij,ij->i", n, dirs) > 0
        n[flip] *= -1
        return n

    def occluded(self, origins: np.ndarray, dirs: np.ndarray, t_near: float, t_far: float = np.inf,
                 dynamic_rays: Optional[np.ndarray] = None) -> np.ndarray:
        """(N,) bool: does anything lie on the rays between ``t_near`` and ``t_far``? ``dynamic_rays``
        (indices) limits the test against the dynamic mesh to those rays (None: all)."""
        N = dirs.shape[0]
        out = np.zeros(N, bool)
        if N == 0:
            return out
        if self._static_scene is not None:
            out |= self._static_scene.test_occlusions(_tensor(_pack(origins, dirs)), tnear=t_near, tfar=t_far,
                                                      nthreads=self.nthreads).numpy().astype(bool)
        if self._dyn_scene is not None:
            sub = np.arange(N) if dynamic_rays is None else np.asarray(dynamic_rays, dtype=np.int64)
            if len(sub):
                o = origins if np.ndim(origins) == 1 else origins[sub]
                dyn = self._dyn_scene.test_occlusions(_tensor(_pack(o, dirs[sub])), tnear=t_near, tfar=t_far,
                                                      nthreads=self.nthreads).numpy().astype(bool)
                out[sub] |= dyn
        return out


def cast_mesh_alone(mesh: Mesh, origins: np.ndarray, dirs: np.ndarray, nthreads: int = 1) -> np.ndarray:
    """(N,) bool: which rays hit ``mesh`` when nothing else is in the world (for occlusion levels)."""
    if len(mesh) == 0 or dirs.shape[0] == 0:
        return np.zeros(dirs.shape[0], bool)
    r = _scene(mesh, nthreads).cast_rays(_tensor(_pack(origins, dirs)), nthreads=nthreads)
    return np.isfinite(r["t_hit"].numpy())


