"""Which error a problem raises (issue 12): a user's bad file is a DataError naming it (the CLI prints one
``error:`` line and exits 2); a caller's contract violation (array shape, dtype, argument value) is a built-in
ValueError / TypeError, which the CLI does not catch, so it shows its traceback."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from detection.boxes import box_corners_torch
from detection.frustum import FramePoints
from pipeline.cli import main
from pipeline.completion.dataset import crop_window, load_frame, prepare_inputs
from pipeline.completion.pseudo_depth import pseudo_depth
from pipeline.completion.rectify import rectify
from pipeline.errors import DataError
from pipeline.eval.detection import iou_2d
from pipeline.eval.odometry import segment_errors
from pipeline.kitti.calib import Calib
from pipeline.kitti.files import write_depth_png, write_image, write_poses
from pipeline.kitti.geometry import velo_to_rect
from pipeline.kitti.layouts import DepthFrame
from slam.planar import render_view


def _gt_and_pred_dirs(tmp_path, corrupt):
    """``gt/a.png``: a valid 16-bit depth PNG; ``pred/a.png``: the same name, made bad by ``corrupt(bytes)``."""
    gt, pred = tmp_path / "gt", tmp_path / "pred"
    depth = np.zeros((4, 6), np.float32)
    depth[1, 2] = 5.0
    write_depth_png(gt / "a.png", depth)
    pred.mkdir()
    (pred / "a.png").write_bytes(corrupt((gt / "a.png").read_bytes()))
    return gt, pred


@pytest.mark.parametrize("corrupt, problem", [
    (lambda png: b"not a png at all", "not a PNG"),
    (lambda png: png[:33] + b"\0" * 40, "cannot decode"),  # a sound header over garbage: fails only on decode
], ids=["bad-signature", "truncated-data"])
def test_a_corrupt_prediction_png_is_one_error_line_naming_the_file(tmp_path, capsys, corrupt, problem):
    gt, pred = _gt_and_pred_dirs(tmp_path, corrupt)
    assert main(["eval", "depth", "--gt", str(gt), "--pred", str(pred)]) == 2
    captured = capsys.readouterr()
    lines = captured.err.strip().splitlines()
    assert len(lines) == 1, captured.err
    assert lines[0].startswith("error: ") and str(pred / "a.png") in lines[0] and problem in lines[0]
    assert "Traceback" not in captured.err


def test_pose_files_of_different_lengths_are_one_error_line_naming_the_estimate(tmp_path, capsys):
    poses = np.tile(np.eye(4), (6, 1, 1))
    poses[:, 2, 3] = np.arange(6.0)
    write_poses(tmp_path / "gt.txt", poses)
    write_poses(tmp_path / "est.txt", poses[:4])
    assert main(["eval", "odometry", "--gt", str(tmp_path / "gt.txt"), "--est", str(tmp_path / "est.txt")]) == 2
    lines = capsys.readouterr().err.strip().splitlines()
    assert len(lines) == 1
    assert lines[0] == f"error: {tmp_path / 'est.txt'}: 4 estimated poses for 6 ground-truth poses"


def test_frame_sizes_that_disagree_name_the_file(tmp_path):
    write_image(tmp_path / "rgb.png", np.zeros((4, 8, 3), np.uint8))
    write_depth_png(tmp_path / "sparse.png", np.zeros((4, 6), np.float32))
    frame = DepthFrame("f", tmp_path / "sparse.png", None, tmp_path / "rgb.png")
    with pytest.raises(DataError, match="RGB is 8x4 but the sparse depth") as e:
        load_frame(frame)
    assert e.value.path == str(tmp_path / "rgb.png")
    with pytest.raises(DataError, match="too small for 16x16 crops") as e:  # a training frame's size
        crop_window((4, 6), 16, 16, 0, np.random.default_rng(0), tmp_path / "sparse.png")
    assert e.value.path == str(tmp_path / "sparse.png")


def _calib() -> Calib:
    P = np.array([[700.0, 0, 60, 0], [0, 700.0, 40, 0], [0, 0, 1, 0]])
    return Calib(P=(P, P, P, P), R0_rect=np.eye(3), Tr_velo_to_cam=np.eye(4)[:3])


# one contract violation per package: (call, exception type, message fragment)
CONTRACT_VIOLATIONS = {
    "pseudo_depth 3-D map": (lambda: pseudo_depth(np.zeros((2, 3, 4), np.float32)), ValueError, r"\(H, W\)"),
    "pseudo_depth integer map": (lambda: pseudo_depth(np.zeros((2, 3), np.uint16)), TypeError, "dtype"),
    "rectify shapes": (lambda: rectify(np.zeros((2, 3), np.float32), np.zeros((2, 4), np.float32)), ValueError,
                       "same shape"),
    "prepare_inputs sizes": (lambda: prepare_inputs(np.zeros((4, 8, 3), np.uint8), np.zeros((4, 6), np.float32)),
                             ValueError, "same"),
    "geometry points": (lambda: velo_to_rect(np.zeros((5, 2)), _calib()), ValueError, r"\(N, >=3\)"),
    "iou_2d boxes": (lambda: iou_2d(np.zeros((2, 3)), np.zeros((1, 4))), ValueError, r"\(N, 4\)"),
    "odometry poses": (lambda: segment_errors(np.zeros((5, 3, 4)), np.zeros((5, 4, 4))), ValueError,
                       r"\(N, 4, 4\)"),
    "frustum scan": (lambda: FramePoints.build(_calib(), (80, 120), np.zeros((10, 3))), ValueError, r"\(N, 4\)"),
    "box corners": (lambda: box_corners_torch(torch.zeros(2, 3), torch.zeros(3), torch.zeros(2, 3)), ValueError,
                    "expected center"),
    "planar view": (lambda: render_view([], np.eye(3)[:2], np.eye(4), 8, 4), ValueError, r"K \(3, 3\)"),
}


@pytest.mark.parametrize("name", list(CONTRACT_VIOLATIONS))
def test_a_contract_violation_is_a_builtin_error_not_a_data_error(name):
    call, exc, match = CONTRACT_VIOLATIONS[name]
    with pytest.raises(exc, match=match) as e:
        call()
    assert not isinstance(e.value, DataError)


def test_the_cli_lets_a_contract_violation_through_with_its_traceback(tmp_path, monkeypatch):
    import pipeline.eval.depth

    def buggy(*args, **kwargs):  # a core function handed a wrong shape by its (buggy) caller
        return pseudo_depth(np.zeros((2, 3, 4), np.float32))

    monkeypatch.setattr(pipeline.eval.depth, "evaluate_depth_dirs", buggy)
    with pytest.raises(ValueError, match=r"\(H, W\)") as e:
        main(["eval", "depth", "--gt", str(tmp_path), "--pred", str(tmp_path)])
    assert not isinstance(e.value, DataError)
