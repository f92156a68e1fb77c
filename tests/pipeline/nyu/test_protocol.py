"""NYUv2 protocols: intrinsics and crop by hand, the sampler's count, determinism, validity and uniformity."""

from __future__ import annotations

import numpy as np
import pytest

from pipeline.errors import DataError
from pipeline.nyu import protocol
from pipeline.nyu.protocol import PAPER_SAMPLE_COUNTS, ma_protocol, nyu_intrinsics, sample_points

FX, FY, CX, CY = 518.857901, 519.469611, 325.582449, 253.736166


def test_nyu_intrinsics():
    K = nyu_intrinsics()
    assert np.array_equal(K, [[FX, 0, CX], [0, FY, CY], [0, 0, 1]])
    K[0, 0] = 0.0
    assert nyu_intrinsics()[0, 0] == FX  # a fresh array each call


def _ramps():
    rows, cols = np.mgrid[0:480, 0:640]
    rgb = np.stack([cols // 4, rows // 4, np.full_like(rows, 50)], axis=-1).astype(np.uint8)
    depth = (rows * 1000 + cols).astype(np.float32)  # exact in float32: encodes its own (row, column)
    return rgb, depth


def test_ma_protocol_intrinsics_by_hand():
    rgb, depth = _ramps()
    out = ma_protocol(rgb, depth, nyu_intrinsics())
    # halved, then the principal point moved by the crop: (320 - 304) / 2 = 8 columns, (240 - 228) / 2 = 6 rows
    assert np.allclose(out.K, [[FX / 2, 0, CX / 2 - 8], [0, FY / 2, CY / 2 - 6], [0, 0, 1]], rtol=0, atol=1e-12)
    assert out.rgb.shape == (228, 304, 3) and out.rgb.dtype == np.uint8
    assert out.depth_m.shape == (228, 304) and out.depth_m.dtype == np.float32


def test_ma_protocol_crop_matches_its_intrinsics():
    rgb, depth = _ramps()
    rgb0, depth0, K = rgb.copy(), depth.copy(), nyu_intrinsics()
    out = ma_protocol(rgb, depth, K)
    assert np.array_equal(rgb, rgb0) and np.array_equal(depth, depth0) and np.array_equal(K, nyu_intrinsics())
    i, j = np.mgrid[0:228, 0:304]
    src_r, src_c = 2 * (i + 6), 2 * (j + 8)  # nearest neighbour halving keeps the even pixels
    assert np.array_equal(out.depth_m, depth[src_r, src_c])
    assert np.array_equal(out.rgb[..., 0], (j + 8) // 2) and np.array_equal(out.rgb[..., 1], (i + 6) // 2)
    assert (out.rgb[..., 2] == 50).all()
    # a ray through source pixel (src_c, src_r) of K projects with the new K onto output pixel (j, i)
    ray = np.linalg.solve(K, np.stack([src_c.ravel(), src_r.ravel(), np.ones(src_r.size)]))
    uv = out.K @ ray
    assert np.allclose(uv[0] / uv[2], j.ravel(), atol=1e-9) and np.allclose(uv[1] / uv[2], i.ravel(), atol=1e-9)


@pytest.mark.parametrize("rgb_shape, depth_shape, k_shape, name", [
    ((240, 320, 3), (480, 640), (3, 3), "rgb"),
    ((480, 640, 3), (640, 480), (3, 3), "depth_m"),
    ((480, 640, 3), (480, 640), (3, 4), "K"),
])
def test_ma_protocol_shape_checks(rgb_shape, depth_shape, k_shape, name):
    with pytest.raises(ValueError, match=name):
        ma_protocol(np.zeros(rgb_shape, np.uint8), np.zeros(depth_shape, np.float32), np.zeros(k_shape))


def _kinect_like(seed=3):
    """480x640 depth in 0.3..13 m with holes (0) and NaN pixels; valid where 0 < d <= 10."""
    rng = np.random.default_rng(seed)
    d = rng.uniform(0.3, 13.0, (480, 640)).astype(np.float32)
    d[rng.random(d.shape) < 0.2] = 0.0
    d[rng.random(d.shape) < 0.01] = np.nan
    return d


@pytest.mark.parametrize("n", PAPER_SAMPLE_COUNTS)
def test_sampler_draws_exactly_n_valid_pixels_deterministically(n):
    d = _kinect_like()
    d0 = d.copy()
    s = sample_points(d, n, seed=7)
    assert s.shape == d.shape and s.dtype == np.float32
    picked = s > 0
    assert picked.sum() == n
    assert np.array_equal(s[picked], d[picked])  # values kept as they were
    assert (d[picked] > 0).all() and (d[picked] <= 10.0).all()  # never a hole, NaN or > 10 m
    assert (s[~picked] == 0).all()
    assert np.array_equal(sample_points(d, n, seed=7), s)
    assert not np.array_equal(sample_points(d, n, seed=8), s)
    assert np.array_equal(d, d0, equal_nan=True)


def test_sampler_boundary_at_max_depth():
    d = np.full((20, 30), 10.5, np.float32)
    d[0, :5] = 10.0  # exactly at the cap: valid
    d[1, :3] = 0.0
    s = sample_points(d, 5, seed=0)
    assert np.array_equal(np.argwhere(s > 0), [[0, c] for c in range(5)])
    assert (s[0, :5] == 10.0).all()
    assert np.count_nonzero(sample_points(d, 5, seed=0, max_depth_m=11.0)) == 5
    with pytest.raises(DataError, match="only 5 valid pixels .* cannot sample 6"):
        sample_points(d, 6, seed=0)


def test_sampler_is_uniform_over_valid_pixels():
    d = np.zeros((6, 6), np.float32)
    valid = [(0, 0), (0, 5), (1, 2), (2, 3), (3, 1), (4, 4), (5, 0), (5, 5)]
    for r, c in valid:
        d[r, c] = 1.0 + r
    d[2, 2] = 11.0  # too deep: never drawn
    trials = 4000
    counts = np.zeros_like(d)
    for seed in range(trials):
        counts += sample_points(d, 2, seed) > 0
    assert counts[2, 2] == 0 and counts.sum() == 2 * trials
    expected = 2 * trials / len(valid)  # 1000 per valid pixel
    got = np.array([counts[r, c] for r, c in valid])
    chi2 = ((got - expected) ** 2 / expected).sum()
    assert chi2 < 24.3  # chi-square with 7 degrees of freedom, p = 0.001


@pytest.mark.parametrize("n", [0, -3, 2.5, True])
def test_sampler_rejects_bad_n(n):
    with pytest.raises(ValueError, match="positive integer"):
        sample_points(np.ones((4, 4), np.float32), n, seed=0)


def test_valid_mask_needs_a_map():
    with pytest.raises(ValueError, match=r"\(H, W\)"):
        protocol.valid_depth_mask(np.ones(5))
