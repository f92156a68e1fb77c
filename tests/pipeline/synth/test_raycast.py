"""Ray casting against static and dynamic meshes."""

from __future__ import annotations

import numpy as np

from pipeline.synth import meshes as M
from pipeline.synth.raycast import Caster, cast_mesh_alone


def _box(x0, x1, inst=-1):
    return M.part(*M.box(x0, -1, -1, x1, 1, 1, bottom=True), M.Material.FACADE, instance=inst)


def test_distances_triangles_and_normals():
    c = Caster(_box(2.0, 3.0))
    o = np.zeros(3)
    d = np.array([[1, 0, 0], [-1, 0, 0], [2, 0, 0], [1, 0.2, 0.1]], np.float32)
    h = c.cast(o, d)
    np.testing.assert_allclose(h.t[[0, 2, 3]], [2.0, 1.0, 2.0], rtol=1e-6)  # t in units of |d|
    assert h.tri[1] == -1 and np.isinf(h.t[1])
    n = c.normals_at(h.tri[[0, 2]], d[[0, 2]])
    np.testing.assert_allclose(n, [[-1, 0, 0], [-1, 0, 0]], atol=1e-6)  # facing the ray
    assert c.cast(o, d, t_max=1.5).tri[0] == -1


def test_dynamic_mesh_wins_where_nearer_and_only_on_the_rays_asked():
    c = Caster(_box(5.0, 6.0))
    c.set_dynamic(_box(2.0, 2.5, inst=9))
    d = np.array([[1, 0, 0], [1, 0.05, 0]], np.float32)
    h = c.cast(np.zeros(3), d)
    assert np.all(h.tri >= c.n_static) and np.all(c.mesh.instance[h.tri] == 9)
    h = c.cast(np.zeros(3), d, dynamic_rays=np.array([1]))
    assert h.tri[0] < c.n_static and h.tri[1] >= c.n_static
    np.testing.assert_allclose(h.t, [5.0, 2.0 / 1.0], rtol=1e-5)
    assert c.occluded(np.zeros((2, 3)), d, 0.0, 3.0).all() and not c.occluded(np.zeros((1, 3)), d[:1], 0.0, 1.0)[0]
    alone = cast_mesh_alone(_box(2.0, 2.5), np.zeros(3), np.array([[1, 0, 0], [0, 1, 0]], np.float32))
    assert alone.tolist() == [True, False]


def test_results_do_not_depend_on_thread_count():
    rng = np.random.default_rng(0)
    meshes = [M.part(*M.box(*(c := rng.uniform(-20, 20, 3)), *(c + rng.uniform(0.5, 4, 3))), M.Material.ROOF)
              for _ in range(300)]
    mesh = M.concat(meshes)
    d = rng.normal(size=(20000, 3)).astype(np.float32)
    a = Caster(mesh, nthreads=1).cast(np.zeros(3), d)
    b = Caster(mesh, nthreads=2).cast(np.zeros(3), d)
    np.testing.assert_array_equal(a.t, b.t)
    np.testing.assert_array_equal(a.tri, b.tri)
