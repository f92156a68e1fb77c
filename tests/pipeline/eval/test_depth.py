"""Devkit depth metrics and the paper's metrics, against hand-computed examples."""

from __future__ import annotations

import math

import numpy as np
import pytest

from pipeline.errors import DataError
from pipeline.eval.depth import (
    density,
    depth_errors,
    edge_mask,
    evaluate_depth,
    evaluate_depth_dirs,
    fill_holes_devkit,
    kitti_outlier_ratio,
    rmse_edge,
    rmse_gt_plus,
    valid_pixel_errors,
)
from pipeline.kitti.files import read_depth_png, write_depth_png

# 0 = hole. Rows 0, 2 and 4 are empty.
PRED = np.array([
    [0, 0, 0, 0, 0],
    [0, 2, 0, 0, 5],
    [0, 0, 0, 0, 0],
    [3, 0, 1, 0, 0],
    [0, 0, 0, 0, 0],
], dtype=np.float32)

# By hand: row 1: gap (2, 3) between 2 and 5 takes min = 2, leading pixel takes the first value 2;
# row 3: gap (1) between 3 and 1 takes 1, trailing pixels take the last value 1. Then columns: row 0 takes row 1
# (top), row 4 takes row 3 (bottom); row 2 lies between valid rows and stays empty (the devkit only extends
# columns to the borders).
FILLED = np.array([
    [2, 2, 2, 2, 5],
    [2, 2, 2, 2, 5],
    [0, 0, 0, 0, 0],
    [3, 1, 1, 1, 1],
    [3, 1, 1, 1, 1],
], dtype=np.float64)


def test_hole_filling_by_hand():
    np.testing.assert_array_equal(fill_holes_devkit(PRED), FILLED)
    # the input is not modified, a dense map is returned unchanged, an empty one stays empty
    assert PRED[1, 0] == 0
    dense = np.arange(1, 13, dtype=np.float32).reshape(3, 4)
    np.testing.assert_array_equal(fill_holes_devkit(dense), dense)
    np.testing.assert_array_equal(fill_holes_devkit(np.zeros((3, 4))), 0)


def test_interior_gap_takes_the_smaller_neighbour_not_an_interpolation():
    row = np.array([[7.0, 0, 0, 0, 3.0, 0, 9.0]])
    np.testing.assert_array_equal(fill_holes_devkit(row), [[7, 3, 3, 3, 3, 3, 9]])


def _devkit_fill_loops(d):
    """The devkit's interpolateBackground read loop by loop (-1 = invalid)."""
    d = np.where(d > 0, d, -1.0).astype(np.float64)
    h, w = d.shape
    for v in range(h):
        count = 0
        for u in range(w):
            if d[v, u] >= 0:
                if count >= 1:
                    u1, u2 = u - count, u - 1
                    if u1 > 0 and u2 < w - 1:
                        d[v, u1:u2 + 1] = min(d[v, u1 - 1], d[v, u2 + 1])
                count = 0
            else:
                count += 1
        for u in range(w):
            if d[v, u] >= 0:
                d[v, :u] = d[v, u]
                break
        for u in range(w - 1, -1, -1):
            if d[v, u] >= 0:
                d[v, u + 1:] = d[v, u]
                break
    for u in range(w):
        for v in range(h):
            if d[v, u] >= 0:
                d[:v, u] = d[v, u]
                break
        for v in range(h - 1, -1, -1):
            if d[v, u] >= 0:
                d[v + 1:, u] = d[v, u]
                break
    return np.where(d >= 0, d, 0.0)


@pytest.mark.parametrize("hole_frac", [0.1, 0.6, 0.97])
def test_hole_filling_equals_the_devkit_loops_on_random_maps(rng, hole_frac):
    for _ in range(5):
        d = np.where(rng.random((17, 23)) < hole_frac, 0.0, rng.uniform(1, 80, (17, 23)))
        d[rng.integers(0, 17, 4)] = 0.0  # empty rows (top, middle or bottom)
        np.testing.assert_array_equal(fill_holes_devkit(d), _devkit_fill_loops(d))
        gt = np.where(rng.random(d.shape) < 0.3, rng.uniform(1, 80, d.shape), 0.0)
        filled = _devkit_fill_loops(d)[gt > 0]
        est = np.where(filled > 0, filled, -1.0)
        assert depth_errors(d, gt).rmse_m == pytest.approx(np.sqrt(np.mean((gt[gt > 0] - est) ** 2)), rel=1e-12)


def test_depth_errors_by_hand_including_filling():
    gt = np.zeros_like(PRED)
    gt[1, 0] = 2.5  # filled 2   -> |e| 0.5, |1/2.5 - 1/2| = 0.1
    gt[2, 2] = 4.0  # no value   -> scored as the devkit's -1 m: |e| 5, |1/4 + 1| = 1.25
    gt[4, 4] = 1.0  # filled 1   -> 0, 0
    gt[0, 4] = 4.0  # filled 5   -> 1, |1/4 - 1/5| = 0.05
    e = depth_errors(PRED, gt)
    assert e.pixels == 4
    assert e.mae_m == pytest.approx((0.5 + 5 + 0 + 1) / 4)
    assert e.rmse_m == pytest.approx(math.sqrt((0.25 + 25 + 0 + 1) / 4))
    assert e.imae_per_m == pytest.approx((0.1 + 1.25 + 0 + 0.05) / 4)
    assert e.irmse_per_m == pytest.approx(math.sqrt((0.01 + 1.5625 + 0 + 0.0025) / 4))
    # without filling, every GT pixel here lacks a prediction: all scored at -1 m
    e0 = depth_errors(PRED, gt, fill=False)
    assert e0.mae_m == pytest.approx((3.5 + 5 + 2 + 5) / 4)


def test_metrics_are_averaged_over_images_not_pooled_over_pixels():
    gt1 = np.zeros((2, 2), np.float32)
    gt1[0, 0] = gt1[0, 1] = gt1[1, 0] = 10.0  # three pixels, error 1 each
    gt2 = np.zeros((2, 2), np.float32)
    gt2[1, 1] = 10.0  # one pixel, error 3
    pred1 = np.full((2, 2), 11.0, np.float32)
    pred2 = np.full((2, 2), 13.0, np.float32)
    ev = evaluate_depth([("a", pred1, gt1), ("b", pred2, gt2)])
    assert ev.frames == 2
    assert ev.mae_m == pytest.approx((1 + 3) / 2)  # pooled would be 1.5
    assert ev.rmse_m == pytest.approx((1 + 3) / 2)
    rep = ev.as_report()
    assert rep["mae_mm"] == pytest.approx(2000.0)
    assert rep["imae_per_km"] == pytest.approx(1000 * (abs(1 / 10 - 1 / 11) + abs(1 / 10 - 1 / 13)) / 2)
    assert set(rep["per_frame"]) == {"a", "b"}


def test_shape_and_empty_ground_truth_checks():
    # arrays of the wrong shape are a caller's error (ValueError); an empty GT is the data's (DataError)
    with pytest.raises(ValueError, match="same"):
        depth_errors(np.ones((3, 4)), np.ones((3, 5)))
    with pytest.raises(DataError, match="no valid pixel"):
        depth_errors(np.ones((3, 4)), np.zeros((3, 4)))
    with pytest.raises(ValueError, match=r"\(H, W\)"):
        depth_errors(np.ones((3, 4, 1)), np.ones((3, 4)))
    with pytest.raises(ValueError, match="2x2"):
        edge_mask(np.ones((1, 4)))
    with pytest.raises(ValueError, match="no images"):
        evaluate_depth([])
    # evaluate_depth names the frame of a DataError, and lets a shape error through untouched
    with pytest.raises(DataError, match="no valid pixel") as e:
        evaluate_depth([("a.png", np.ones((3, 4)), np.zeros((3, 4)))])
    assert e.value.path == "a.png"
    with pytest.raises(ValueError, match="same"):
        evaluate_depth([("a.png", np.ones((3, 4)), np.ones((3, 5)))])


def test_png_folders_round_trip(tmp_path, rng):
    gt_dir, pred_dir = tmp_path / "gt", tmp_path / "pred"
    gts, preds = [], []
    for i in range(3):
        gt = np.where(rng.random((20, 30)) < 0.3, rng.uniform(2, 80, (20, 30)), 0).astype(np.float32)
        pred = np.where(rng.random((20, 30)) < 0.9, rng.uniform(2, 80, (20, 30)), 0).astype(np.float32)
        write_depth_png(gt_dir / f"{i:010d}.png", gt)
        write_depth_png(pred_dir / f"{i:010d}.png", pred)
        gts.append(read_depth_png(gt_dir / f"{i:010d}.png"))
        preds.append(read_depth_png(pred_dir / f"{i:010d}.png"))
    write_depth_png(pred_dir / "extra.png", np.ones((20, 30)))  # predictions without GT are ignored
    ev = evaluate_depth_dirs(gt_dir, pred_dir)
    want = evaluate_depth([(f"{i:010d}.png", preds[i], gts[i]) for i in range(3)])
    assert ev.frames == 3
    assert ev.rmse_m == pytest.approx(want.rmse_m, rel=1e-12)
    assert ev.irmse_per_m == pytest.approx(want.irmse_per_m, rel=1e-12)


def test_missing_prediction_names_the_file(tmp_path):
    write_depth_png(tmp_path / "gt" / "a.png", np.ones((4, 4)))
    (tmp_path / "pred").mkdir()
    with pytest.raises(DataError) as e:
        evaluate_depth_dirs(tmp_path / "gt", tmp_path / "pred")
    assert e.value.path == str(tmp_path / "pred" / "a.png")


# ----------------------------------------------------------------------------------------- paper metrics
def test_rmse_gt_plus_and_valid_pixel_errors():
    pred = np.array([[1.0, 2.0], [3.0, 0.0]])
    gtp = np.array([[2.0, 0.0], [5.0, 4.0]])  # scored: (0,0) err 1, (1,0) err 2; (1,1) has no prediction
    assert rmse_gt_plus(pred, gtp) == pytest.approx(math.sqrt((1 + 4) / 2))
    mae, rmse, n = valid_pixel_errors(pred, gtp)
    assert (mae, n) == (pytest.approx(1.5), 2)
    assert math.isnan(rmse_gt_plus(pred, np.zeros((2, 2))))


def test_edge_mask_and_rmse_edge():
    pseudo = np.full((6, 8), 10.0)
    pseudo[:, 4:] = 30.0  # one vertical step between columns 3 and 4
    mask = edge_mask(pseudo)
    # central differences: |gx| = 10 at columns 3 and 4, 0 elsewhere; mean 2.5 -> columns 3, 4 are edges
    assert mask[:, [3, 4]].all() and not mask[:, [0, 1, 2, 5, 6, 7]].any()
    gtp = pseudo.copy()
    pred = pseudo.copy()
    pred[:, 3] += 2.0  # error on the edge
    pred[:, 0] += 100.0  # error off the edge: not in RMSE_Edge
    assert rmse_edge(pred, gtp, pseudo) == pytest.approx(math.sqrt((6 * 4 + 6 * 0) / 12))
    assert rmse_gt_plus(pred, gtp) > 30


def test_density_and_kitti_outliers():
    d = np.array([[0.0, 1.0], [2.0, 0.0]])
    assert density(d) == 0.5
    assert density(d, np.array([[True, True], [False, False]])) == 0.5
    ref = np.array([[10.0, 10.0, 2.0, 100.0, 50.0, 0.0]])
    est = np.array([[10.4, 11.0, 3.0, 90.0, 0.0, 7.0]])
    # scored: 10.4 (4 % err: no), 11 (10 %: yes), 3 vs ref 2 m (50 % but ref <= 3 m: no), 90 vs 100 (10 %: yes)
    assert kitti_outlier_ratio(est, ref) == pytest.approx(2 / 4)
