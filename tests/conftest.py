"""Shared fixtures: the real KITTI samples beside the checkout, fixed seeds."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from pipeline.kitti import calib, files

REPO = Path(__file__).resolve().parents[1]
KITTI_SAMPLES = (REPO / ".." / "shared" / "kitti-samples").resolve()


@pytest.fixture(scope="session")
def kitti_samples() -> Path:
    """``../shared/kitti-samples`` (real KITTI files); tests that need it are skipped when it is absent."""
    if not KITTI_SAMPLES.is_dir():
        pytest.skip(f"real KITTI samples not found at {KITTI_SAMPLES}")
    return KITTI_SAMPLES


@pytest.fixture
def one_torch_thread():
    """Torch on one thread: on a shared 2-core machine intra-op threads slow small models down many times."""
    import torch

    n = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(n)


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(0)


def scene_depth(h: int, w: int, shift: int) -> np.ndarray:
    """A ground plane rising to a far wall, with a near box whose position moves with ``shift`` [m]."""
    v = np.arange(h)[:, None].repeat(w, 1).astype(np.float32)
    ground = np.clip(2.0 * h / np.maximum(v - h * 0.3, 1.0), 0, 60.0)
    d = np.where(v > h * 0.3, ground, 60.0).astype(np.float32)
    c0 = 20 + 7 * shift
    d[h // 3 : h - 6, c0 : c0 + 24] = 8.0
    return d


@pytest.fixture
def depth_tree(tmp_path):
    """``val`` and ``train`` drives of 64x120 frames: dense truth, 40%-dense GT, 8%-dense sparse, RGB."""
    rng = np.random.default_rng(0)
    h, w = 64, 120
    for split, n in (("train", 4), ("val", 2)):
        drive = tmp_path / split / "2011_09_26_drive_0001_sync"
        for i in range(n):
            name = f"{i:010d}"
            d = scene_depth(h, w, i)
            gt = d * (rng.uniform(size=d.shape) < 0.4)
            sp = d * (rng.uniform(size=d.shape) < 0.08)
            rgb = np.clip(255 * (d[..., None] / 60.0) + rng.integers(0, 30, (h, w, 3)), 0, 255).astype(np.uint8)
            files.write_depth_png(drive / "proj_depth" / "velodyne_raw" / "image_02" / f"{name}.png", sp)
            files.write_depth_png(drive / "proj_depth" / "groundtruth" / "image_02" / f"{name}.png", gt)
            files.write_depth_png(drive / "proj_depth" / "dense" / "image_02" / f"{name}.png", d)
            files.write_image(drive / "image_02" / "data" / f"{name}.png", rgb)
        calib.write_raw_calib(drive / "calib_cam_to_cam.txt", drive / "calib_velo_to_cam.txt", small_calib(), (w, h))
    return tmp_path


def small_calib() -> "calib.Calib":
    """A 120x64 pin-hole rig (fx 60 px) with KITTI's axes: Velodyne x forward = camera z, 0.1 m apart."""
    P = np.array([[60.0, 0, 60, 0], [0, 60.0, 32, 0], [0, 0, 1, 0]])
    tr = np.array([[0, -1.0, 0, 0], [0, 0, -1.0, -0.08], [1.0, 0, 0, -0.27]])
    return calib.Calib(P=(P, P, P, P), R0_rect=np.eye(3), Tr_velo_to_cam=tr)


@pytest.fixture(scope="session")
def onnx_unit(tmp_path_factory):
    """A width-0.05 completion checkpoint with random fixed-seed weights (random batch-norm statistics, a non-zero
    residual head, non-default settings in its meta) and its ONNX export, made once per session (the export
    traces for about 10 s): ``(checkpoint, onnx_path, OnnxExport)``. Skipped without the ``onnx`` extra."""
    for name in ("onnx", "onnxruntime", "onnxscript"):
        pytest.importorskip(name)
    import torch

    from pipeline.completion.model import DCU
    from pipeline.completion.onnx_export import export_onnx
    from pipeline.torchutil import save_checkpoint

    torch.manual_seed(0)
    m = DCU(width=0.05)
    with torch.no_grad():
        for mod in m.modules():
            if isinstance(mod, torch.nn.BatchNorm2d):
                mod.running_mean.normal_(0, 0.1)
                mod.running_var.uniform_(0.5, 2.0)
                mod.weight.uniform_(0.5, 1.5)
                mod.bias.normal_(0, 0.1)
        torch.nn.init.normal_(m.head.weight, std=0.1)  # a residual of about a metre (zero would hide the body)
        m.head.bias.fill_(0.2)
    root = tmp_path_factory.mktemp("onnx_unit")
    ckpt = save_checkpoint(root / "random.pt", m, {**m.hparams, "rectification": True, "rectify_threshold_m": 0.8,
                                                   "min_depth_m": 1.5})
    res = export_onnx(ckpt, root / "random.onnx")
    return ckpt, res.path, res
