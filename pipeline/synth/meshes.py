"""Triangle meshes of the synthetic world, with per-triangle material, instance, colour and texture frame.

World frame: x east, y north, z up, metres; the road surface is z = 0. Every triangle carries

- ``material`` (a :class:`Material`), ``instance`` (the object it belongs to; -1 for ground "stuff"),
- ``color`` (RGB multiplier of the material's albedo) and ``param`` (a small integer, e.g. a facade style),
- a texture frame (``tex_origin``, ``tex_u``, ``tex_v``): texture coordinates of a point p are
  ((p - o) . u, (p - o) . v) in metres, so textures are laid out in metres on every surface.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import IntEnum
from functools import lru_cache
from typing import Optional, Sequence

import numpy as np


class Material(IntEnum):
    """Surface kinds; shading (camera) and reflectance / dropout (LiDAR) are chosen by material."""

    NONE = 0
    ASPHALT = 1
    PAINT = 2
    KERB = 3
    SIDEWALK = 4
    GRASS = 5
    FACADE = 6
    ROOF = 7
    BARK = 8
    FOLIAGE = 9
    METAL = 10
    SIGN = 11
    LAMP = 12
    CAR_PAINT = 13
    CAR_GLASS = 14
    TYRE = 15
    RIM = 16
    PLASTIC = 17
    LIGHT_FRONT = 18
    LIGHT_REAR = 19
    PLATE = 20
    SKIN = 21
    CLOTH = 22
    HAIR = 23
    BIKE = 24


@dataclass(frozen=True)
class Mesh:
    """A triangle soup with per-triangle attributes (T triangles, V vertices)."""

    vertices: np.ndarray  # (V, 3) float64
    triangles: np.ndarray  # (T, 3) int64
    material: np.ndarray  # (T,) uint8
    instance: np.ndarray  # (T,) int32
    color: np.ndarray  # (T, 3) float32
    param: np.ndarray  # (T,) int16
    tex_origin: np.ndarray  # (T, 3) float32
    tex_u: np.ndarray  # (T, 3) float32
    tex_v: np.ndarray  # (T, 3) float32

    def __len__(self) -> int:
        return int(self.triangles.shape[0])

    @property
    def tex_affine(self) -> np.ndarray:
        """(T, 2, 4) float32: texture coordinates (u, v) = A[:, :, :3] @ p + A[:, :, 3] on each triangle."""
        cached = self.__dict__.get("_tex_affine")
        if cached is None:
            A = np.empty((len(self), 2, 4), np.float32)
            A[:, 0, :3], A[:, 1, :3] = self.tex_u, self.tex_v
            A[:, 0, 3] = -np.einsum("ij,ij->i", self.tex_u, self.tex_origin)
            A[:, 1, 3] = -np.einsum("ij,ij->i", self.tex_v, self.tex_origin)
            object.__setattr__(self, "_tex_affine", A)
            cached = A
        return cached

    @staticmethod
    def empty() -> "Mesh":
        z3 = np.zeros((0, 3), np.float32)
        return Mesh(np.zeros((0, 3)), np.zeros((0, 3), np.int64), np.zeros(0, np.uint8), np.zeros(0, np.int32),
                    z3, np.zeros(0, np.int16), z3, z3, z3)

    def transformed(self, R: np.ndarray, t: np.ndarray) -> "Mesh":
        """The mesh moved by x -> R x + t (R a rotation)."""
        Rt = np.ascontiguousarray(np.asarray(R, dtype=np.float64).T)
        t = np.asarray(t, dtype=np.float64)
        R32 = Rt.astype(np.float32)
        return Mesh(self.vertices @ Rt + t, self.triangles, self.material, self.instance, self.color, self.param,
                    (self.tex_origin @ Rt + t).astype(np.float32), self.tex_u @ R32, self.tex_v @ R32)

    def with_instance(self, instance: int) -> "Mesh":
        return Mesh(self.vertices, self.triangles, self.material, np.full(len(self), instance, np.int32),
                    self.color, self.param, self.tex_origin, self.tex_u, self.tex_v)

    def select(self, tri_idx: np.ndarray) -> "Mesh":
        """The triangles ``tri_idx`` (vertices are kept whole)."""
        return Mesh(self.vertices, self.triangles[tri_idx], self.material[tri_idx], self.instance[tri_idx],
                    self.color[tri_idx], self.param[tri_idx], self.tex_origin[tri_idx], self.tex_u[tri_idx],
                    self.tex_v[tri_idx])

    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """(min (3,), max (3,)) of the vertices (every vertex of a built mesh belongs to a triangle)."""
        return self.vertices.min(axis=0), self.vertices.max(axis=0)


@dataclass(frozen=True)
class TriangleAttributes:
    """What shading reads per triangle (by index): material, instance id, colour, parameter, texture affine."""

    material: np.ndarray  # (T,) uint8
    instance: np.ndarray  # (T,) int32
    color: np.ndarray  # (T, 3) float32
    param: np.ndarray  # (T,) int16
    tex_affine: np.ndarray  # (T, 2, 4) float32, see Mesh.tex_affine


class TriangleTable:
    """Per-triangle attributes and unit normals of a fixed mesh followed by a changing one, kept in buffers.

    :meth:`set_tail` overwrites the changing part in place (the buffers grow when it outgrows them), so the
    fixed part's thousands of rows are not copied again for every instant; :attr:`attributes` and
    :attr:`normals` are views valid until the next :meth:`set_tail`.
    """

    def __init__(self, head: Mesh, head_normals: np.ndarray, capacity: int = 16384):
        self.n_head = len(head)
        self._alloc(self.n_head + capacity)
        self._fill(0, head, head_normals)
        self.set_tail(Mesh.empty(), np.zeros((0, 3), np.float32))

    def _alloc(self, rows: int, keep: int = 0) -> None:
        old = getattr(self, "_buf", None)
        shapes = {"material": ((), np.uint8), "instance": ((), np.int32), "color": ((3,), np.float32),
                  "param": ((), np.int16), "tex_affine": ((2, 4), np.float32), "normals": ((3,), np.float32)}
        self._buf = {k: np.empty((rows, *shape), dt) for k, (shape, dt) in shapes.items()}
        if old is not None:
            for k in self._buf:
                self._buf[k][:keep] = old[k][:keep]

    def _fill(self, start: int, mesh: Mesh, normals: np.ndarray) -> None:
        stop = start + len(mesh)
        b = self._buf
        b["material"][start:stop] = mesh.material
        b["instance"][start:stop] = mesh.instance
        b["color"][start:stop] = mesh.color
        b["param"][start:stop] = mesh.param
        b["tex_affine"][start:stop] = mesh.tex_affine
        b["normals"][start:stop] = normals

    def set_tail(self, mesh: Mesh, normals: np.ndarray) -> None:
        """Make ``mesh`` (with its unit normals (T, 3)) the changing part."""
        n = self.n_head + len(mesh)
        if n > len(self._buf["material"]):
            self._alloc(2 * n, keep=self.n_head)
        self._fill(self.n_head, mesh, normals)
        b = self._buf
        self.attributes = TriangleAttributes(b["material"][:n], b["instance"][:n], b["color"][:n], b["param"][:n],
                                             b["tex_affine"][:n])
        self.normals = b["normals"][:n]


def concat(meshes: Sequence[Mesh]) -> Mesh:
    """One mesh holding all of ``meshes`` (triangle order kept)."""
    meshes = [m for m in meshes if len(m)]
    if not meshes:
        return Mesh.empty()
    offs = np.cumsum([0] + [m.vertices.shape[0] for m in meshes[:-1]])
    return Mesh(
        np.concatenate([m.vertices for m in meshes]),
        np.concatenate([m.triangles + o for m, o in zip(meshes, offs)]),
        *(np.concatenate([getattr(m, f) for m in meshes])
          for f in ("material", "instance", "color", "param", "tex_origin", "tex_u", "tex_v")),
    )


def _auto_frames(V: np.ndarray, F: np.ndarray, origin: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Texture frames: vertical faces get (horizontal along the face, up); others (x, y)."""
    a, b, c = V[F[:, 0]], V[F[:, 1]], V[F[:, 2]]
    n = np.cross(b - a, c - a)
    n /= np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-12)
    vertical = np.abs(n[:, 2]) < 0.7
    u = np.tile([1.0, 0.0, 0.0], (len(F), 1))
    v = np.tile([0.0, 1.0, 0.0], (len(F), 1))
    h = np.stack([-n[:, 1], n[:, 0], np.zeros(len(F))], axis=1)
    h /= np.maximum(np.linalg.norm(h, axis=1, keepdims=True), 1e-12)
    u[vertical] = h[vertical]
    v[vertical] = [0.0, 0.0, 1.0]
    return np.tile(origin, (len(F), 1)), u.astype(np.float32), v.astype(np.float32)


def part(V: np.ndarray, F: np.ndarray, material: Material, color=(1.0, 1.0, 1.0), instance: int = -1,
         param: int = 0, origin=(0.0, 0.0, 0.0), frames: Optional[tuple] = None) -> Mesh:
    """A mesh from vertices (V, 3) and triangles (T, 3), one material / colour for all its triangles.

    ``frames`` (origin (T, 3), u (T, 3), v (T, 3)) overrides the automatic texture frames, which lay the
    texture out from ``origin``.
    """
    V = np.asarray(V, dtype=np.float64)
    F = np.asarray(F, dtype=np.int64)
    o, u, v = frames if frames is not None else _auto_frames(V, F, np.asarray(origin, dtype=np.float64))
    T = len(F)
    return Mesh(V, F, np.full(T, int(material), np.uint8), np.full(T, instance, np.int32),
                np.tile(np.asarray(color, np.float32), (T, 1)), np.full(T, param, np.int16),
                np.asarray(o, np.float32), np.asarray(u, np.float32), np.asarray(v, np.float32))


# ----------------------------------------------------------------------------------------- primitives
_BOX_FACES = np.array([
    [0, 2, 1], [0, 3, 2],  # bottom (z0)
    [4, 5, 6], [4, 6, 7],  # top (z1)
    [0, 1, 5], [0, 5, 4],  # y0 side
    [1, 2, 6], [1, 6, 5],  # x1 side
    [2, 3, 7], [2, 7, 6],  # y1 side
    [3, 0, 4], [3, 4, 7],  # x0 side
])


def box(x0: float, y0: float, z0: float, x1: float, y1: float, z1: float, bottom: bool = False
        ) -> tuple[np.ndarray, np.ndarray]:
    """Axis-aligned box [x0, x1] x [y0, y1] x [z0, z1]: vertices (8, 3), outward triangles (10 or 12, 3)."""
    V = np.array([[x0, y0, z0], [x1, y0, z0], [x1, y1, z0], [x0, y1, z0],
                  [x0, y0, z1], [x1, y0, z1], [x1, y1, z1], [x0, y1, z1]], dtype=np.float64)
    return V, (_BOX_FACES if bottom else _BOX_FACES[2:])


def prism(bottom_xy: np.ndarray, top_xy: np.ndarray, z0: float, z1: float) -> tuple[np.ndarray, np.ndarray]:
    """A solid between two counter-clockwise quads (4, 2) at heights z0 (open) and z1 (closed)."""
    b = np.column_stack([bottom_xy, np.full(4, z0)])
    t = np.column_stack([top_xy, np.full(4, z1)])
    V = np.vstack([b, t])
    F = []
    for i in range(4):
        j = (i + 1) % 4
        F += [[i, j, 4 + j], [i, 4 + j, 4 + i]]
    F += [[4, 5, 6], [4, 6, 7]]
    return V, np.array(F)


def cylinder(radius: float, z0: float, z1: float, sides: int = 8, cap: bool = True,
             radius_top: Optional[float] = None) -> tuple[np.ndarray, np.ndarray]:
    """A cylinder (or cone frustum) about the z axis, open at the bottom."""
    rt = radius if radius_top is None else radius_top
    a = np.arange(sides) * 2 * np.pi / sides
    ring0 = np.column_stack([radius * np.cos(a), radius * np.sin(a), np.full(sides, z0)])
    ring1 = np.column_stack([rt * np.cos(a), rt * np.sin(a), np.full(sides, z1)])
    V = np.vstack([ring0, ring1, [[0.0, 0.0, z1]]])
    F = []
    for i in range(sides):
        j = (i + 1) % sides
        F += [[i, j, sides + j], [i, sides + j, sides + i]]
        if cap:
            F.append([sides + i, sides + j, 2 * sides])
    return V, np.array(F)


def _icosahedron() -> tuple[np.ndarray, np.ndarray]:
    p = (1 + 5 ** 0.5) / 2
    V = np.array([[-1, p, 0], [1, p, 0], [-1, -p, 0], [1, -p, 0], [0, -1, p], [0, 1, p], [0, -1, -p], [0, 1, -p],
                  [p, 0, -1], [p, 0, 1], [-p, 0, -1], [-p, 0, 1]], dtype=np.float64)
    F = np.array([[0, 11, 5], [0, 5, 1], [0, 1, 7], [0, 7, 10], [0, 10, 11], [1, 5, 9], [5, 11, 4], [11, 10, 2],
                  [10, 7, 6], [7, 1, 8], [3, 9, 4], [3, 4, 2], [3, 2, 6], [3, 6, 8], [3, 8, 9], [4, 9, 5],
                  [2, 4, 11], [6, 2, 10], [8, 6, 7], [9, 8, 1]])
    return V / np.linalg.norm(V, axis=1, keepdims=True), F


def icosphere(subdivisions: int = 1) -> tuple[np.ndarray, np.ndarray]:
    """Unit sphere: an icosahedron subdivided ``subdivisions`` times (20 * 4^s triangles)."""
    V, F = _icosphere(subdivisions)
    return V.copy(), F.copy()


@lru_cache(maxsize=8)
def _icosphere(subdivisions: int) -> tuple[np.ndarray, np.ndarray]:
    V, F = _icosahedron()
    for _ in range(subdivisions):
        V, F = _subdivide(V, F)
    return V, F


def _subdivide(V: np.ndarray, F: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Split every triangle of a unit sphere mesh in four, new vertices pushed onto the sphere."""
    verts = list(V)
    cache: dict[tuple[int, int], int] = {}

    def mid(i: int, j: int) -> int:
        key = (min(i, j), max(i, j))
        if key not in cache:
            m = (verts[i] + verts[j]) / 2
            verts.append(m / np.linalg.norm(m))
            cache[key] = len(verts) - 1
        return cache[key]

    out = []
    for a, b, c in F:
        ab, bc, ca = mid(a, b), mid(b, c), mid(c, a)
        out += [[a, ab, ca], [b, bc, ab], [c, ca, bc], [ab, bc, ca]]
    return np.array(verts), np.array(out)


def quad_strip(left: np.ndarray, right: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Triangles between two polylines (N, 3) walked side by side (N - 1 quads)."""
    n = len(left)
    V = np.vstack([left, right])
    i = np.arange(n - 1)
    F = np.concatenate([np.stack([i, n + i, n + i + 1], 1), np.stack([i, n + i + 1, i + 1], 1)])
    return V, F


def rot_z(angle: float) -> np.ndarray:
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def rot_x(angle: float) -> np.ndarray:
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def rot_y(angle: float) -> np.ndarray:
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])
