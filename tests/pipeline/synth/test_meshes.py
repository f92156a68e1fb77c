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


def test_triangle_table_equals_the_concatenation_as_the_tail_changes():
    head = M.concat([M.part(*M.box(0, 0, 0, 1, 1, 1), M.Material.ROOF),
                     M.part(*M.box(5, 0, 0, 6, 1, 1), M.Material.KERB, instance=7, color=(0.2, 0.4, 0.6))])
    rng = np.random.default_rng(0)
    table = M.TriangleTable(head, rng.random((len(head), 3), dtype=np.float32), capacity=8)
    assert len(table.attributes.material) == len(head)
    for n_boxes in (1, 3, 1, 0):  # the second outgrows the buffers (10 rows > capacity 8), the last empties
        parts = [M.part(*M.box(i, 2, 0, i + 0.5, 3, 2), M.Material.CAR_PAINT, instance=100 + i) for i in range(n_boxes)]
        tail = M.concat(parts) if parts else M.Mesh.empty()
        normals = rng.random((len(tail), 3), dtype=np.float32)
        table.set_tail(tail, normals)
        whole = M.concat([head, tail])
        a = table.attributes
        for name in ("material", "instance", "color", "param", "tex_affine"):
            np.testing.assert_array_equal(getattr(a, name), getattr(whole, name), err_msg=name)
        np.testing.assert_array_equal(table.normals[len(head):], normals)
