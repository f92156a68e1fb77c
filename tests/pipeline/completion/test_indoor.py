"""The unit's indoor inputs: the pseudo depth of uniform samples, the fixed evaluation draws, the protocols and
the scores of one frame."""

from __future__ import annotations

import numpy as np
import pytest

from pipeline.completion import pseudo_depth
from pipeline.completion.dataset import FrameInputs
from pipeline.completion.indoor import (
    capped_depth,
    eval_seed,
    fill_nearest,
    indoor_pseudo_depth,
    log_uniform_count,
    prepare_indoor_inputs,
    protocol_frame,
    score_indoor_frame,
)
from pipeline.errors import DataError
from pipeline.nyu.protocol import sample_points


def room_depth() -> np.ndarray:
    """(480, 640) depth [m]: a floor-to-wall ramp 2..6 m with a box at 1.5 m; nothing beyond 10 m."""
    rows = np.arange(480, dtype=np.float32)[:, None].repeat(640, 1)
    d = 6.0 - 4.0 * rows / 479.0
    d[100:220, 200:360] = 1.5
    return d.astype(np.float32)


def test_fill_nearest_by_hand():
    d = np.array([[0, 2, 0, 0, 5]], np.float32)
    out = fill_nearest(d)
    assert out.tolist() == [[2, 2, 2, 5, 5]]  # column 2: 2 at distance 1 beats 5 at distance 2
    assert d.tolist() == [[0, 2, 0, 0, 5]]  # the input is not modified
    assert not fill_nearest(np.zeros((3, 4), np.float32)).any()


def test_pseudo_depth_of_uniform_samples_is_dense_and_exact_on_a_plane():
    plane = np.full((480, 640), 3.0, np.float32)
    sparse = sample_points(plane, 100, seed=1)
    pseudo = indoor_pseudo_depth(sparse)
    # every pixel holds exactly the plane's depth: no hole, and no blur of the border of a patch with emptiness
    assert pseudo.dtype == np.float32 and pseudo.shape == (480, 640)
    assert np.abs(pseudo - 3.0).max() < 1e-5
    # what the adaptation is for: KITTI's fill leaves most of the frame empty and corrupts the patch borders
    kitti = pseudo_depth(sparse)
    assert (kitti == 0).mean() > 0.1 and kitti.max() > 3.5


def test_pseudo_depth_takes_the_nearest_sample():
    sparse = np.zeros((480, 640), np.float32)
    sparse[100, 100] = 2.0
    sparse[100, 500] = 8.0
    pseudo = indoor_pseudo_depth(sparse)
    assert pseudo[300, 50] == pytest.approx(2.0) and pseudo[300, 600] == pytest.approx(8.0)
    assert pseudo[479, 0] == pytest.approx(2.0) and pseudo[0, 639] == pytest.approx(8.0)
    # only the Gaussian mixes the two, along the Voronoi border (column 300): within 2 px of it
    row = pseudo[100]
    assert np.all(row[:298] == pytest.approx(2.0)) and np.all(row[303:] == pytest.approx(8.0))


def test_depths_beyond_the_cap_are_no_samples():
    d = np.full((480, 640), 12.0, np.float32)  # deeper than 10 m: none valid
    with pytest.raises(DataError, match="only 0 valid pixels"):
        sample_points(d, 10, seed=0)
    assert capped_depth(np.array([[0.0, 3.0, 10.0, 10.5, np.nan]])).tolist() == [[0, 3, 10, 0, 0]]


def test_evaluation_draws_are_fixed_per_frame_and_count():
    d = room_depth()
    a = sample_points(d, 500, eval_seed(3, 500))
    b = sample_points(d, 500, eval_seed(3, 500))
    assert np.array_equal(a, b) and np.count_nonzero(a) == 500
    others = [sample_points(d, 500, eval_seed(4, 500)), sample_points(d, 500, eval_seed(3, 501))]
    assert all(np.count_nonzero((o > 0) & (a > 0)) < 50 for o in others)  # other frames / counts: other pixels
    assert len({eval_seed(i, n) for i in range(20) for n in (100, 300, 500)}) == 60


def test_log_uniform_counts():
    rng = np.random.default_rng(0)
    n = np.array([log_uniform_count(rng, 100, 10000) for _ in range(4000)])
    assert n.min() >= 100 and n.max() <= 10000
    # log-uniform: the median is the geometric mean (1000), a quarter below 316, a quarter above 3162
    assert 900 < np.median(n) < 1100
    assert 0.22 < np.mean(n < 316) < 0.28 and 0.22 < np.mean(n > 3162) < 0.28
    assert log_uniform_count(rng, 500, 500) == 500
    with pytest.raises(ValueError):
        log_uniform_count(rng, 10, 5)


def test_protocols():
    rgb = np.zeros((480, 640, 3), np.uint8)
    d = room_depth()
    r, dd = protocol_frame(rgb, d, "paper")
    assert r is rgb and dd is d
    r, dd = protocol_frame(rgb, d, "ma")
    assert r.shape == (228, 304, 3) and dd.shape == (228, 304)
    assert dd[0, 0] == d[12, 16]  # nearest resize by 2, then the crop's top-left (6, 8)
    with pytest.raises(ValueError, match="480, 640"):
        protocol_frame(rgb[:100], d[:100], "paper")


def test_prepared_inputs_use_the_dense_gt_as_pseudo_gt():
    d = room_depth()
    d[0, 0] = 11.0  # beyond the cap: neither GT nor pseudo GT
    rgb = np.zeros((480, 640, 3), np.uint8)
    sparse = sample_points(d, 1000, seed=2)
    inp = prepare_indoor_inputs(rgb, sparse, d)
    assert inp.gt[0, 0] == 0 and inp.gt[1, 1] == d[1, 1]
    assert inp.pseudo_gt is inp.gt
    assert (inp.pseudo > 0).all()
    # the samples come from the depth map itself: no penetration, rectification keeps (nearly) all of them
    assert np.count_nonzero(inp.sparse_in) >= 0.98 * 1000
    raw = prepare_indoor_inputs(rgb, sparse, d, rectification=False)
    assert np.array_equal(raw.sparse_in, sparse)


class Fixed:
    """A predictor returning a fixed map (the Predictor protocol of score_indoor_frame)."""

    def __init__(self, fn, rectification=False):
        self.fn, self.rectification, self.rectify_threshold_m = fn, rectification, 1.0
        self.seen: list[FrameInputs] = []

    def predict(self, inputs):
        self.seen.append(inputs)
        return self.fn(inputs), 0.0


def test_scores_of_one_frame():
    d = room_depth()
    rgb = np.zeros((480, 640, 3), np.uint8)
    truth, far, echo = Fixed(lambda i: d.copy()), Fixed(lambda i: np.full_like(d, 100.0)), Fixed(lambda i: i.pseudo)
    s = score_indoor_frame(rgb, d, 5, (100, 1000), {"truth": truth, "far": far, "echo": echo})
    assert set(s) == {"pseudo", "truth", "far", "echo"} and set(s["pseudo"]) == {"100", "1000"}
    assert s["truth"]["100"]["rmse_m"] == 0 and s["truth"]["100"]["delta1"] == 1.0
    # a prediction beyond 10 m is clipped to 10 m before scoring
    assert s["far"]["100"]["rmse_m"] == pytest.approx(float(np.sqrt(np.mean((10.0 - d.astype(np.float64)) ** 2))))
    assert s["echo"]["1000"] == {**s["pseudo"]["1000"], "points_in": 1000}
    # every predictor saw the frame's fixed draw for each count: the evaluation's pixels, again and again
    assert [np.count_nonzero(i.sparse) for i in echo.seen] == [100, 1000]
    assert np.array_equal(echo.seen[0].sparse, sample_points(d, 100, eval_seed(5, 100)))
    # by hand: the pseudo depth's RMSE
    p = indoor_pseudo_depth(sample_points(d, 1000, eval_seed(5, 1000)))
    assert s["pseudo"]["1000"]["rmse_m"] == pytest.approx(float(np.sqrt(np.mean((p - d.astype(np.float64)) ** 2))))
    assert s["pseudo"]["1000"]["rmse_m"] < s["pseudo"]["100"]["rmse_m"]


def test_too_few_valid_pixels_names_the_file(tmp_path):
    d = np.zeros((480, 640), np.float32)
    d[:5, :5] = 2.0
    with pytest.raises(DataError, match="only 25 valid pixels") as e:
        score_indoor_frame(np.zeros((480, 640, 3), np.uint8), d, 0, (100,), {}, path=tmp_path / "f.h5")
    assert e.value.path == str(tmp_path / "f.h5")
