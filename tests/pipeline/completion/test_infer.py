"""Inference on full frames of any size; checkpoints of another width are refused."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from pipeline.completion.dataset import load_frame
from pipeline.completion.infer import Completer
from pipeline.completion.model import DCU
from pipeline.errors import DataError
from pipeline.kitti.layouts import DepthCompletionLayout
from pipeline.torchutil import save_checkpoint


def write_zero_residual(path, width=0.05):
    m = DCU(width=width)  # residual head starts at zero: prediction == pseudo depth
    save_checkpoint(path, m, {**m.hparams, "rectification": True, "rectify_threshold_m": 1.0})


def test_zero_residual_returns_pseudo_on_odd_sizes(depth_tree, tmp_path):
    torch.set_num_threads(1)
    write_zero_residual(tmp_path / "m.pt")
    comp = Completer.from_checkpoint(tmp_path / "m.pt", device="cpu")
    frame = DepthCompletionLayout(depth_tree).frames("val")[0]
    rgb, sparse, gt = load_frame(frame)
    assert sparse.shape == (64, 120)  # 120 is not a multiple of 16: padded and cropped back
    res = comp(rgb, sparse, gt)
    assert res.dense.shape == sparse.shape and res.dense.dtype == np.float32
    np.testing.assert_allclose(res.dense, res.inputs.pseudo, atol=1e-4)
    # post-processing against the pseudo depth keeps every pixel of a prediction equal to it
    np.testing.assert_array_equal(res.dense_pp > 0, res.inputs.pseudo > 0)
    # rectified input never gains pixels
    assert (res.inputs.sparse_in > 0).sum() <= (sparse > 0).sum()


def test_other_width_refused(tmp_path):
    write_zero_residual(tmp_path / "m.pt", width=0.05)
    with pytest.raises(DataError, match="width") as e:
        Completer.from_checkpoint(tmp_path / "m.pt", width=0.25)
    assert e.value.path == str(tmp_path / "m.pt")


@pytest.mark.parametrize("meta", [{"width": -1.0}, {"rectify_threshold_m": float("nan")}])
def test_unusable_checkpoint_meta_is_the_files_fault(tmp_path, meta):
    m = DCU(width=0.05)
    save_checkpoint(tmp_path / "m.pt", m, {**m.hparams, "rectification": True, "rectify_threshold_m": 1.0, **meta})
    with pytest.raises(DataError, match="not usable") as e:
        Completer.from_checkpoint(tmp_path / "m.pt")
    assert e.value.path == str(tmp_path / "m.pt")


def test_timings_of_each_part_are_reported(depth_tree, tmp_path):
    write_zero_residual(tmp_path / "m.pt")
    rgb, sparse, gt = load_frame(DepthCompletionLayout(depth_tree).frames("val")[0])
    res = Completer.from_checkpoint(tmp_path / "m.pt", device="cpu")(rgb, sparse, gt)
    assert res.seconds > 0 and res.seconds_prepare > 0 and res.seconds_pp > 0


@pytest.mark.parametrize("floor", [None, 0.5, 3.0])
def test_predictions_respect_the_physical_floor(depth_tree, tmp_path, floor):
    torch.set_num_threads(1)
    m = DCU(width=0.05)
    torch.nn.init.constant_(m.head.bias, -500.0)  # a residual of -500 m: every raw prediction below zero
    meta = {**m.hparams, "rectification": True, "rectify_threshold_m": 1.0}
    if floor is not None:
        meta["min_depth_m"] = floor
    save_checkpoint(tmp_path / "m.pt", m, meta)
    rgb, sparse, gt = load_frame(DepthCompletionLayout(depth_tree).frames("val")[0])
    res = Completer.from_checkpoint(tmp_path / "m.pt", device="cpu")(rgb, sparse, gt)
    want = 2.0 if floor is None else floor  # checkpoints without a floor get the LiDAR's minimum range, 2 m
    assert res.dense.min() == pytest.approx(want) and res.dense.max() == pytest.approx(want)


def test_a_floor_outside_the_depth_range_is_the_files_fault(tmp_path):
    m = DCU(width=0.05)
    save_checkpoint(tmp_path / "m.pt", m, {**m.hparams, "rectification": True, "min_depth_m": 300.0})
    with pytest.raises(DataError, match="min_depth_m"):
        Completer.from_checkpoint(tmp_path / "m.pt")


def test_padding_repeats_the_last_row_and_column():
    from pipeline.completion.infer import pad_to_multiple

    t = torch.arange(3 * 5 * 7, dtype=torch.float32).reshape(1, 3, 5, 7) + 1.0  # no zeros anywhere
    p = pad_to_multiple(t, 4)
    assert p.shape == (1, 3, 8, 8)
    torch.testing.assert_close(p[..., :5, :7], t)  # the frame itself is untouched
    # the band beyond the frame repeats its edge (zeros there would be depth 0 and black RGB)
    torch.testing.assert_close(p[..., :5, 7], t[..., :, 6])
    torch.testing.assert_close(p[..., 5:, :7], t[..., 4:5, :].expand(1, 3, 3, 7))
    assert float(p[0, 0, 7, 7]) == float(t[0, 0, 4, 6])
    assert pad_to_multiple(t[..., :4, :4], 4).shape == (1, 3, 4, 4)  # already a multiple: unchanged
