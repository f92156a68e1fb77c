"""Detection speed figures: frustum export, F-PointNet inference on CPU, F-PointNet training on a GPU.

- ``frustum_export_per_s``: training frustums (5 jittered per box, 1024 points, sparse source) cut and written as
  an ``.npz`` shard per second, on the real KITTI sample frames beside the checkout (``../shared/kitti-samples``)
  or, without them, on a synthetic 120k-point scan with 8 boxes a frame.
- ``fpointnet_infer_frustums_per_s_cpu``: the light CPU model the project ships (the detection config's
  defaults: width 0.25, N = 256 points, M = 128 object points; figures ``fpointnet_cpu_width`` /
  ``fpointnet_cpu_n_points`` say so), batch 32, eval mode, on the CPU; ``fpointnet_infer_frustums_per_s_cpu_full``
  is the paper-size model (width 1, N = 1024).
- ``fpointnet_train_frustums_per_s_cpu``: training throughput of that default model through the real training
  loop (:func:`detection.train.train`: batches cut from memory, augmentation, class-balanced order, Adam),
  batch 32, on 1,536 random labelled frustums, one thread (``..._2threads``: two); the figure is the second
  epoch's frustums per second. ``fpointnet_train_frustums_per_s_cpu_n1024`` is the same at N 1024 / M 512.
- ``fpointnet_train_steps_per_s_gpu_b32``: optimiser steps per second of the paper-size model (width 1,
  N = 1024, M = 512), batch 32, float32, on CUDA (:func:`pipeline.timing.time_call`: CUDA events, median step
  after a warm-up; the details name the device); None without a GPU, with the reason.
"""

from __future__ import annotations

import tempfile
import time
from pathlib import Path

import numpy as np
import torch

LIGHT_CPU = {"width": 0.25, "n_points": 256, "n_object_points": 128}  # DetectionConfig's defaults
FULL = {"width": 1.0, "n_points": 1024, "n_object_points": 512}
SAMPLES = Path(__file__).resolve().parents[2] / ".." / "shared" / "kitti-samples" / "object" / "training"


def _frames():
    """(calib, image shape, scan, labels) per frame: the real samples, or synthetic stand-ins."""
    from pipeline.kitti.calib import read_object_calib
    from pipeline.kitti.files import read_labels, read_png_info, read_velodyne

    if (SAMPLES / "velodyne").is_dir():
        out = []
        for p in sorted((SAMPLES / "velodyne").glob("*.bin")):
            fid = p.stem
            info = read_png_info(SAMPLES / "image_2" / f"{fid}.png")
            out.append((read_object_calib(SAMPLES / "calib" / f"{fid}.txt"), (info.height, info.width),
                        read_velodyne(p), read_labels(SAMPLES / "label_2" / f"{fid}.txt")))
        return out, "real"
    return [_synthetic_frame(np.random.default_rng(i)) for i in range(4)], "synthetic"


def _synthetic_frame(rng):
    from pipeline.kitti.calib import Calib
    from pipeline.kitti.files import Labels
    from pipeline.kitti.geometry import box_corners, box_to_image_bbox

    K = np.array([[720.0, 0, 610], [0, 720, 175], [0, 0, 1]])
    P = np.concatenate([K, np.zeros((3, 1))], axis=1)
    calib = Calib(P=(P, P, P, P), R0_rect=np.eye(3), Tr_velo_to_cam=np.array([[0, -1, 0, 0.0], [0, 0, -1, 0],
                                                                              [1, 0, 0, 0]]))
    n = 120_000
    scan = np.stack([rng.uniform(2, 70, n), rng.uniform(-30, 30, n), rng.uniform(-2, 1, n), rng.random(n)],
                    axis=1).astype(np.float32)
    k = 8
    hwl = np.tile([1.5, 1.6, 3.9], (k, 1))
    loc = np.stack([rng.uniform(-8, 8, k), np.full(k, 1.7), rng.uniform(8, 40, k)], axis=1)
    ry = rng.uniform(-np.pi, np.pi, k)
    bbox = box_to_image_bbox(box_corners(hwl, loc, ry), P)
    labels = Labels(np.array(["Car"] * k), np.zeros(k), np.zeros(k, np.int64), np.zeros(k), bbox, hwl, loc, ry)
    return calib, (375, 1242), scan, labels


def frustum_export_per_s(min_seconds: float = 2.0) -> tuple[float, str]:
    """Frustums per second for: project each frame's scan, cut its training frustums, write one shard."""
    from detection.export import write_shard
    from detection.frustum import FramePoints, FrustumSet, training_frustums

    frames, kind = _frames()
    rng = np.random.default_rng(0)

    def one_round(tmp: str) -> int:
        sets = []
        for i, (calib, shape, scan, labels) in enumerate(frames):
            fp = FramePoints.build(calib, shape, scan)
            sets.append(training_frustums(i, fp, labels, rng=rng))
        fs = FrustumSet.concat(sets)
        write_shard(Path(tmp) / "train_sparse.npz", fs)
        return len(fs)

    with tempfile.TemporaryDirectory() as tmp:
        one_round(tmp)  # warm-up: first touches of the large temporaries
        count, t0 = 0, time.perf_counter()
        while time.perf_counter() - t0 < min_seconds:
            count += one_round(tmp)
    return count / (time.perf_counter() - t0), kind


@torch.no_grad()
def infer_frustums_per_s(width: float, n_points: int, n_object_points: int, batch: int = 32,
                         min_seconds: float = 1.5) -> float:
    from detection.model import FPointNetV1

    torch.manual_seed(0)
    model = FPointNetV1(width, n_points, n_object_points).eval()
    pts = torch.randn(batch, n_points, 4)
    oh = torch.eye(3)[torch.arange(batch) % 3]
    model(pts, oh)  # warm-up
    count, t0 = 0, time.perf_counter()
    while time.perf_counter() - t0 < min_seconds:
        model(pts, oh)
        count += batch
    return count / (time.perf_counter() - t0)


def random_training_frustums(f: int, n: int, seed: int = 0):
    """A labelled FrustumSet of ``f`` frustums of ``n`` points: a box of each class in turn at 8-40 m ahead, half
    its points on the box (labelled object), half behind it."""
    from detection.frustum import FrustumSet

    rng = np.random.default_rng(seed)
    types = np.array(["Car", "Pedestrian", "Cyclist"])[np.arange(f) % 3].astype("<U16")
    hwl = np.array([[1.5, 1.6, 3.9], [1.75, 0.66, 0.84], [1.74, 0.6, 1.76]])[np.arange(f) % 3]
    loc = np.stack([rng.uniform(-2, 2, f), np.full(f, 1.6), rng.uniform(8, 40, f)], axis=1)
    pts = np.empty((f, n, 4), np.float32)
    half = n // 2
    centre = loc - np.stack([np.zeros(f), hwl[:, 0] / 2, np.zeros(f)], axis=1)
    pts[:, :half, :3] = centre[:, None, :] + rng.uniform(-0.4, 0.4, (f, half, 3))
    pts[:, half:, :3] = centre[:, None, :] + [0, 0, 6] + rng.uniform(-3, 3, (f, n - half, 3))
    pts[..., 3] = rng.uniform(0, 1, (f, n))
    seg = np.zeros((f, n), np.uint8)
    seg[:, :half] = 1
    box3d = np.concatenate([hwl, loc, rng.uniform(-np.pi, np.pi, (f, 1))], axis=1)
    return FrustumSet(np.arange(f, dtype=np.int64), types, np.tile([100.0, 100, 200, 200], (f, 1)), np.zeros(f),
                      pts, np.ones((f, n), bool), seg, np.ones(f), box3d, np.full(f, n, np.int64))


def train_frustums_per_s_cpu(width: float, n_points: int, n_object_points: int, threads: int = 1,
                             frustums: int = 1536) -> float:
    """Frustums per second of the second epoch of :func:`detection.train.train` on the CPU (see the module)."""
    from detection.train import TrainConfig, train
    from pipeline.config.detection import DetectionConfig

    dc = DetectionConfig()
    before = torch.get_num_threads()
    torch.set_num_threads(threads)
    try:
        cfg = TrainConfig(width=width, n_points=n_points, n_object_points=n_object_points, epochs=2,
                          batch_size=dc.batch_size, class_balance=dc.class_balance, device="cpu")
        res = train(random_training_frustums(frustums, n_points), cfg)
        return float(res.history[-1]["frustums_per_s"])
    finally:
        torch.set_num_threads(before)


def train_steps_per_s_gpu(batch: int = 32, steps: int = 30):
    """Steps per second (a :class:`~pipeline.bench.Measured`), or None with the reason without CUDA."""
    from pipeline.bench import Measured
    from pipeline.timing import time_call

    if not torch.cuda.is_available():
        return Measured.missing("no CUDA device on this machine (torch.cuda.is_available() is False)")
    from detection.losses import Targets, fpointnet_loss
    from detection.model import FPointNetV1

    dev = torch.device("cuda")
    torch.manual_seed(0)
    model = FPointNetV1(**FULL).to(dev).train()
    opt = torch.optim.Adam(model.parameters(), lr=1e-3)
    n = FULL["n_points"]
    pts = torch.randn(batch, n, 4, device=dev)
    oh = torch.eye(3, device=dev)[torch.arange(batch, device=dev) % 3]
    tg = Targets((torch.rand(batch, n, device=dev) < 0.3).long(), torch.randn(batch, 3, device=dev),
                 torch.randint(0, 12, (batch,), device=dev), torch.zeros(batch, device=dev),
                 torch.randint(0, 8, (batch,), device=dev), torch.zeros(batch, 3, device=dev))

    def step():
        loss = fpointnet_loss(model(pts, oh), tg, model.mean_sizes).total
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()

    t = time_call(step, dev, warmup=5, runs=steps)
    return Measured(t.hz, {**{k: v for k, v in t.to_json().items() if k != "hz"}, "precision": "fp32"})


def measure() -> dict[str, object]:
    from pipeline.bench import Measured

    export, kind = frustum_export_per_s()
    threads = {"threads": torch.get_num_threads()}  # the CPU figures state torch's intra-op threads
    return {
        "frustum_export_per_s": export,
        "frustum_export_on_real_samples": 1.0 if kind == "real" else 0.0,
        "fpointnet_infer_frustums_per_s_cpu": Measured(infer_frustums_per_s(**LIGHT_CPU), threads),
        "fpointnet_cpu_width": LIGHT_CPU["width"],
        "fpointnet_cpu_n_points": float(LIGHT_CPU["n_points"]),
        "fpointnet_infer_frustums_per_s_cpu_full": Measured(infer_frustums_per_s(**FULL), threads),
        "fpointnet_train_frustums_per_s_cpu": Measured(train_frustums_per_s_cpu(**LIGHT_CPU, threads=1),
                                                       {"threads": 1}),
        "fpointnet_train_frustums_per_s_cpu_2threads": Measured(train_frustums_per_s_cpu(**LIGHT_CPU, threads=2),
                                                                {"threads": 2}),
        "fpointnet_train_frustums_per_s_cpu_n1024": Measured(train_frustums_per_s_cpu(
            LIGHT_CPU["width"], 1024, 512, threads=1, frustums=768), {"threads": 1}),
        "fpointnet_train_steps_per_s_gpu_b32": train_steps_per_s_gpu(),
    }
