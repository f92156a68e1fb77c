"""Mesh primitives."""

from __future__ import annotations

import numpy as np

from pipeline.synth import meshes as M
from pipeline.synth.shading import tex_coords


def _normals(V, F):
    n = np.cross(V[F[:, 1]] - V[F[:, 0]], V[F[:, 2]] - V[F[:, 0]])
    return n / np.linalg.norm(n, axis=1, keepdims=True)


def test_box_faces_point_outwards():
    V, F = M.box(0, 0, 0, 2, 1, 3, bottom=True)
    assert F.shape == (12, 3)
    c = V[F].mean(axis=1) - np.array([1, 0.5, 1.5])
    assert np.all(np.einsum("ij,ij->i", _normals(V, F), c) > 0)
    assert M.box(0, 0, 0, 1, 1, 1)[1].shape == (10, 3)


def test_icosphere_and_cylinder():
    V, F = M.icosphere(1)
    assert F.shape == (80, 3)
    np.testing.assert_allclose(np.linalg.norm(V, axis=1), 1.0)
    assert np.all(np.einsum("ij,ij->i", _normals(V, F), V[F].mean(axis=1)) > 0)
    V, F = M.cylinder(0.5, 0.0, 2.0, sides=8)
    np.testing.assert_allclose(np.hypot(V[:16, 0], V[:16, 1]), 0.5)


def test_moving_a_mesh_keeps_its_texture_on_it():
    V, F = M.box(0, 0, 0, 2, 1, 1)
    m = M.part(V, F, M.Material.CAR_PAINT, origin=(0.3, 0.2, 0.0))
    p = V[F[:, 0]] * 0.5 + V[F[:, 1]] * 0.3 + V[F[:, 2]] * 0.2  # a point on each triangle
    R, t = M.rot_z(0.7), np.array([10.0, -4.0, 0.5])
    moved = m.transformed(R, t)
    u0, v0 = tex_coords(m, np.arange(len(F)), p)
    u1, v1 = tex_coords(moved, np.arange(len(F)), p @ R.T + t)
    np.testing.assert_allclose(u0, u1, atol=1e-4)
    np.testing.assert_allclose(v0, v1, atol=1e-4)


def test_concat_offsets_triangles():
    a = M.part(*M.box(0, 0, 0, 1, 1, 1), M.Material.ROOF)
    b = M.part(*M.box(5, 0, 0, 6, 1, 1), M.Material.KERB, instance=7)
    c = M.concat([a, b])
    assert len(c) == 20 and c.triangles.max() == 15
    np.testing.assert_array_equal(c.vertices[c.triangles[10:]], b.vertices[b.triangles])
    assert list(np.unique(c.instance)) == [-1, 7]
