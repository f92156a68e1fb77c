"""IP-Basic pseudo depth: kernel footprints derived by hand, a plain reference implementation, a real scan."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import ndimage

from pipeline.completion import pseudo_depth
from pipeline.completion.pseudo_depth import PAPER_FILL, FillConfig, IPBasicFill, pseudo_gt
from pipeline.errors import DataError
from pipeline.kitti.calib import read_object_calib
from pipeline.kitti.files import read_velodyne
from pipeline.kitti.geometry import sparse_depth_from_scan

KERNELS_ONLY = FillConfig(extrapolate=False, median=False, blur="none")


def single_point(shape=(40, 60), at=(20, 30), depth=7.25) -> np.ndarray:
    d = np.zeros(shape, np.float32)
    d[at] = depth
    return d


def offsets(mask: np.ndarray, at: tuple[int, int]) -> set[tuple[int, int]]:
    """The set of (dy, dx) where ``mask`` holds, relative to ``at``."""
    ys, xs = np.nonzero(mask)
    return {(int(y) - at[0], int(x) - at[1]) for y, x in zip(ys, xs)}


# ------------------------------------------------------------------------------------- hand footprints
def test_single_point_spreads_as_the_kernels_say():
    # Diamond (L1 <= 2, 13 px); the 5x5 closing adds nothing to a diamond (each pixel outside it has a
    # 5x5 square through it that misses the diamond); the 7x7 fill adds every pixel within Chebyshev 3
    # of it: |dy|, |dx| <= 5 and |dy| + |dx| <= 8, i.e. 11x11 minus three pixels at each corner.
    d = single_point()
    out = pseudo_depth(d, KERNELS_ONLY)
    expected = {(dy, dx) for dy in range(-5, 6) for dx in range(-5, 6) if abs(dy) + abs(dx) <= 8}
    assert len(expected) == 121 - 12
    assert offsets(out > 0, (20, 30)) == expected
    assert np.all(out[out > 0] == np.float32(7.25))  # 7.25 and 100 - 7.25 are exact in float32


def test_median_then_keeps_pixels_with_a_majority_of_their_5x5_window():
    # On a map with one value v and zeros, the 5x5 median is v exactly where at least 13 of the 25 window
    # pixels (edge-replicated) hold v.
    d = single_point()
    before = pseudo_depth(d, KERNELS_ONLY) > 0
    counts = ndimage.uniform_filter(before.astype(np.float64), size=5, mode="nearest") * 25
    expected = np.rint(counts) >= 13
    out = pseudo_depth(d, FillConfig(extrapolate=False, median=True, blur="none"))
    np.testing.assert_array_equal(out > 0, expected)
    # e.g. (5, 3) from the point sees 5 + 4 + 3 = 12 footprint pixels and goes; (4, 3) sees 16 and stays
    assert not expected[25, 33] and expected[24, 33]
    assert np.all(out[out > 0] == np.float32(7.25))


def test_extrapolation_and_large_fill_cover_the_columns_within_15_of_the_footprint():
    # Point at row 30, col 30 of 40x60: the footprint spans cols 25..35; each of its columns is extended to
    # row 0; the 31x31 fill then reaches every pixel within 15 columns (rows all within 15 of a valid one):
    # cols 10..50, all rows. The median keeps them (col 10 sees 3 of 5 columns valid) and adds none
    # (col 9 sees 2); the Gaussian writes valid pixels only, so the support stays cols 10..50.
    d = single_point(at=(30, 30))
    out = pseudo_depth(d, PAPER_FILL)
    expected = np.zeros(d.shape, bool)
    expected[:, 10:51] = True
    np.testing.assert_array_equal(out > 0, expected)
    # away from the support's edges the Gaussian sees one value only
    np.testing.assert_allclose(out[:, 12:49], 7.25, atol=1e-4)
    # at the edges it blends with the empty (inverted 0) pixels: farther than the point, never nearer
    assert np.all(out[out > 0] >= 7.25 - 1e-4)
    assert out[20, 10] > 7.25 + 1.0


def test_nearest_depth_wins_where_dilations_overlap():
    d = np.zeros((40, 60), np.float32)
    d[20, 20], d[20, 23] = 5.0, 20.0  # 3 px apart: their diamonds overlap at (20, 21), (20, 22)
    out = pseudo_depth(d, KERNELS_ONLY)
    assert out[20, 20] == out[20, 21] == out[20, 22] == np.float32(5.0)
    assert out[20, 23] == np.float32(20.0)  # its own pixel is farther than 2 (L1) from the near point


@pytest.mark.parametrize("depth, arm", [(10.0, 3), (15.0, 3), (15.5, 2), (30.0, 2), (30.5, 1), (60.0, 1)])
def test_multiscale_bins_use_crosses_of_7_5_3(depth, arm):
    # Cross with arms ``arm``; the closing keeps a cross; the 7x7 fill makes it a plus of width 7 whose
    # arms reach arm + 3: {|dx| <= arm + 3, |dy| <= 3} u {|dx| <= 3, |dy| <= arm + 3}.
    d = single_point(depth=depth)
    out = pseudo_depth(d, FillConfig(multiscale=True, extrapolate=False, median=False, blur="none"))
    reach = arm + 3
    expected = {(dy, dx) for dy in range(-reach, reach + 1) for dx in range(-reach, reach + 1)
                if (abs(dy) <= 3) or (abs(dx) <= 3)}
    assert offsets(out > 0, (20, 30)) == expected
    np.testing.assert_allclose(out[out > 0], depth, atol=1e-5)


# ------------------------------------------------------------------------------ reference implementation
def reference_fill(depth: np.ndarray, cfg: FillConfig) -> np.ndarray:
    """IP-Basic written plainly from its definition, with scipy.ndimage primitives and a loop per column."""
    import cv2

    top = cfg.max_depth_m
    d = depth.astype(np.float64)
    valid = (d > 0.1) & (d < top - 0.1)
    a = np.where(valid, top - d, 0.0)

    def dil(x, fp):
        return ndimage.grey_dilation(x, footprint=fp.astype(bool), mode="constant", cval=0.0)

    def ero(x, fp):
        return ndimage.grey_erosion(x, footprint=fp.astype(bool), mode="constant", cval=1e9)

    diamond = np.array([[abs(i) + abs(j) <= 2 for j in range(-2, 3)] for i in range(-2, 3)])

    def cross(n):
        k = np.zeros((n, n), bool)
        k[n // 2, :] = k[:, n // 2] = True
        return k

    if cfg.multiscale:
        s = a.copy()
        bins = [(30.0, np.inf, cross(3)), (15.0, 30.0, cross(5)), (0.1, 15.0, cross(7))]  # far first
        for lo, hi, k in bins:
            dd = dil(np.where(valid & (d > lo) & (d <= hi), a, 0.0), k)
            s[dd > 0.1] = dd[dd > 0.1]
        a = s
    else:
        a = dil(a, diamond)
    a = ero(dil(a, np.ones((5, 5))), np.ones((5, 5)))
    empty = a < 0.1
    a[empty] = dil(a, np.ones((7, 7)))[empty]
    if cfg.extrapolate:
        for c in range(a.shape[1]):
            rows = np.nonzero(a[:, c] > 0.1)[0]
            if rows.size:
                a[: rows[0], c] = a[rows[0], c]
        empty = a < 0.1
        a[empty] = dil(a, np.ones((31, 31)))[empty]
    if cfg.median:
        a = ndimage.median_filter(a, size=5, mode="nearest")
    if cfg.blur != "none":
        valid = a > 0.1
        if cfg.blur == "gaussian":  # OpenCV's 5x5 Gaussian with sigma 0 is the binomial [1 4 6 4 1] / 16
            g = np.array([1, 4, 6, 4, 1], np.float64) / 16
            blurred = ndimage.correlate(a, np.outer(g, g), mode="mirror")
        else:
            blurred = cv2.bilateralFilter(a.astype(np.float32), 5, 1.5, 2.0).astype(np.float64)
        a[valid] = blurred[valid]
    out = np.where(a > 0.1, top - a, 0.0)
    return out.astype(np.float32)


@pytest.fixture(scope="module")
def scan_depth(kitti_samples) -> np.ndarray:
    """Sparse depth of object frame 000001 (full 375x1242 image) from its scan and calibration."""
    train = kitti_samples / "object" / "training"
    pts = read_velodyne(train / "velodyne" / "000001.bin")
    calib = read_object_calib(train / "calib" / "000001.txt")
    return sparse_depth_from_scan(pts, calib, (375, 1242))


CONFIGS = [PAPER_FILL, FillConfig(extrapolate=False, blur="bilateral"),
           FillConfig(multiscale=True, extrapolate=False, blur="bilateral"), FillConfig(multiscale=True),
           FillConfig(median=False, blur="none")]


@pytest.mark.parametrize("cfg", CONFIGS, ids=lambda c: f"ms{int(c.multiscale)}-ex{int(c.extrapolate)}-{c.blur}")
def test_matches_a_plain_reference_on_a_real_scan(scan_depth, cfg):
    crop = scan_depth[-352:, 13:13 + 1216]  # the KITTI val crop size
    out = pseudo_depth(crop, cfg)
    ref = reference_fill(crop, cfg)
    np.testing.assert_array_equal(out > 0, ref > 0)
    # morphology and the median pick input values, so without a blur only the float32 round trip
    # 100 - (100 - d) differs (< 1 ulp at 100 m); the Gaussian / bilateral sums round differently
    atol = 1e-5 if cfg.blur == "none" else 1e-3
    np.testing.assert_allclose(out, ref, rtol=0, atol=atol)


@pytest.mark.parametrize("cfg", CONFIGS[:4], ids=lambda c: f"ms{int(c.multiscale)}-ex{int(c.extrapolate)}-{c.blur}")
def test_matches_the_reference_on_random_sparse_maps(rng, cfg):
    for _ in range(3):
        d = np.where(rng.random((48, 80)) < 0.05, rng.uniform(1.0, 120.0, (48, 80)), 0.0).astype(np.float32)
        d[rng.random(d.shape) < 0.01] = 0.05  # below the validity floor: ignored
        np.testing.assert_allclose(pseudo_depth(d, cfg), reference_fill(d, cfg), rtol=0, atol=1e-3)


def test_real_scan_is_dense_in_range_and_agrees_with_its_input(scan_depth):
    d = scan_depth
    v = d > 0
    assert 0.03 < v.mean() < 0.06  # a 64-line scan covers ~4% of the image
    out = pseudo_depth(d)
    # paper configuration: extrapolation up to row 0 and the 31x31 fill leave no hole at all
    assert np.all(out > 0)
    assert d[v].min() - 1e-3 <= out.min() and out.max() <= d[v].max() + 1e-3
    err = np.abs(out[v] - d[v])
    assert np.median(err) < 0.05  # most sparse pixels keep their own depth (to the blur)
    assert np.mean(err < 1.0) > 0.9
    # the large disagreements are nearly all far returns covered by nearer depths (penetration), which the
    # inversion makes the fill prefer
    big = err > 1.0
    assert np.mean(out[v][big] < d[v][big]) > 0.9


def test_pseudo_gt_is_the_same_fill_and_inputs_stay_untouched(scan_depth):
    d = scan_depth.copy()
    a = pseudo_depth(d)
    np.testing.assert_array_equal(d, scan_depth)
    np.testing.assert_array_equal(pseudo_gt(d), a)
    out = np.full(d.shape, -1.0, np.float32)
    assert pseudo_depth(d, out=out) is out
    np.testing.assert_array_equal(out, a)
    # a reused filler gives the same answer on a second call (no state leaks through its buffers)
    f = IPBasicFill(d.shape)
    f(np.zeros_like(d))
    np.testing.assert_array_equal(f(d), a)


def test_far_and_empty_inputs():
    d = np.zeros((20, 30), np.float32)
    assert np.all(pseudo_depth(d) == 0)
    d[10, 15] = 150.0  # beyond max_depth_m - 0.1: ignored rather than wrapped around
    assert np.all(pseudo_depth(d) == 0)
    d[10, 15] = np.nan  # NaN compares false: no value
    assert np.all(pseudo_depth(d) == 0)


def test_bad_inputs_raise_contract_errors():
    # wrong arrays handed in by code: TypeError / ValueError (a traceback), not the CLI's one-line DataError
    with pytest.raises(TypeError, match="dtype"):
        pseudo_depth(np.zeros((4, 4), np.uint16))
    with pytest.raises(TypeError, match="numpy"):
        pseudo_depth([[1.0, 2.0]])
    with pytest.raises(ValueError, match=r"\(H, W\)"):
        pseudo_depth(np.zeros((4, 4, 1), np.float32))
    with pytest.raises(ValueError, match="empty"):
        pseudo_depth(np.zeros((0, 4), np.float32))
    with pytest.raises(ValueError, match="shape"):
        IPBasicFill((4, 4))(np.zeros((5, 4), np.float32))
    with pytest.raises(TypeError, match="float32"):
        pseudo_depth(np.zeros((4, 4), np.float32), out=np.zeros((4, 4), np.float64))
    with pytest.raises(ValueError, match=r"shape \(4, 4\)"):
        pseudo_depth(np.zeros((4, 4), np.float32), out=np.zeros((4, 5), np.float32))
    # a bad config value stays a ConfigError (a DataError naming the key)
    with pytest.raises(DataError, match="blur"):
        FillConfig(blur="box")
