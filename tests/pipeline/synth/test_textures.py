"""Procedural textures and their filtering."""

from __future__ import annotations

import numpy as np

from pipeline.synth.textures import FACADE_STYLES, Texture, asphalt_tile, facade_tiles, fractal_noise


def test_fractal_noise_is_normalised_and_periodic():
    n = fractal_noise(np.random.default_rng(0), (128, 256), beta=2.0, min_period_px=2)
    assert abs(n.mean()) < 1e-5 and abs(n.std() - 1) < 1e-4
    inner = np.abs(np.diff(n, axis=1)).mean()
    wrap = np.abs(n[:, 0] - n[:, -1]).mean()
    assert wrap < 2 * inner  # no seam where the tile repeats


def test_sampling_is_periodic_and_filters_to_the_mean():
    rng = np.random.default_rng(1)
    tile = rng.random((64, 64, 3)).astype(np.float32)
    tex = Texture.from_tile(tile, texel_m=0.01)
    u = rng.uniform(0, 0.64, 500)
    v = rng.uniform(0, 0.64, 500)
    fine = np.full(500, 0.005)
    a = tex.sample(u, v, fine)
    b = tex.sample(u + 0.64 * 7, v - 0.64 * 3, fine)
    np.testing.assert_allclose(a, b, atol=1e-4)
    # at texel centres, level 0 returns the texels themselves
    i, j = rng.integers(0, 64, 50), rng.integers(0, 64, 50)
    np.testing.assert_allclose(tex.sample(j * 0.01, i * 0.01, np.full(50, 0.01)), tile[i, j], atol=1e-5)
    coarse = tex.sample(u, v, np.full(500, 10.0))
    np.testing.assert_allclose(coarse, np.broadcast_to(tile.reshape(-1, 3).mean(axis=0), coarse.shape), atol=0.05)


def test_tiles_are_functions_of_the_seed():
    np.testing.assert_array_equal(asphalt_tile(np.random.default_rng(2), 256), asphalt_tile(np.random.default_rng(2), 256))
    ups, grounds = facade_tiles(np.random.default_rng(3), FACADE_STYLES[0], 0)
    up = ups[0]
    assert up.shape == (320, 300, 4) and grounds[0].shape == (400, 600, 4)  # 1 cm texels: a bay of 3.0 x 3.2 m
    assert 0.05 < up[:, :, 3].mean() < 0.5 and set(np.unique(up[:, :, 3])) <= {0.0, 1.0}  # glass mask
    assert all(np.array_equal(u[:, :, 3], up[:, :, 3]) for u in ups)  # variants share the windows' place
    assert not np.array_equal(ups[0][:, :, :3], ups[1][:, :, :3])
