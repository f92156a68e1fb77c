"""Speed of DenseLiDAR's core: the IP-Basic pseudo depth and the DCU forward pass, at 352x1216.

Figures:
- ``pseudo_depth_hz_1core``: IP-Basic fast fill in the paper configuration (extrapolation + Gaussian) on the
  real sparse depth of KITTI object frame 000001, cropped to 352x1216 (bottom rows, centre columns), with
  OpenCV and torch on one thread (median of per-call times). ``pseudo_depth_bilateral_hz_1core`` and
  ``pseudo_depth_multiscale_hz_1core`` time the bilateral and multi-scale variants (no extrapolation).
  None without ``../shared/kitti-samples``.
- ``completion_params_paper``: parameters of the unit at width 1.0.
- ``completion_fps_cpu_light`` (width :data:`LIGHT_WIDTH`), ``completion_fps_cpu_paper`` and
  ``completion_s_per_frame_cpu_paper`` (width 1.0): one 352x1216 frame, float32, all CPU threads, BN folded,
  channels-last, inference mode (best of a few runs after a warm-up).
- ``completion_fps_gpu_paper_bf16``: width 1.0 at 352x1216 under bf16 autocast on CUDA; None without CUDA.

Allocator note (REFERENCE section 3): the IP-Basic timings quoted there held only with large allocations
kept off fresh mmaps, ``GLIBC_TUNABLES=glibc.malloc.mmap_threshold=268435456:glibc.malloc.trim_threshold=
1073741824``; with glibc's default each 1.7 MB temporary is page-faulted anew and the time doubles and
swings. :class:`~pipeline.completion.pseudo_depth.IPBasicFill` reuses its buffers, so it depends on this
much less, but ``make bench`` should still export that tunable (it must be set before Python starts).
"""

from __future__ import annotations

import statistics
import time
from pathlib import Path
from typing import Callable, Optional

import numpy as np

REPO = Path(__file__).resolve().parents[2]
SAMPLES = (REPO / ".." / "shared" / "kitti-samples").resolve()
H, W = 352, 1216
#: The light width timed on CPU (about 3 M parameters, 1/16 of the paper unit's multiply-adds).
LIGHT_WIDTH = 0.25


def _frame_sparse() -> Optional[np.ndarray]:
    """Sparse depth (352, 1216) [m] of object frame 000001, or None without the samples."""
    train = SAMPLES / "object" / "training"
    if not (train / "velodyne" / "000001.bin").is_file():
        return None
    from pipeline.kitti.calib import read_object_calib
    from pipeline.kitti.files import read_png_info, read_velodyne
    from pipeline.kitti.geometry import sparse_depth_from_scan

    info = read_png_info(train / "image_2" / "000001.png")
    shape = (info.height, info.width)
    d = sparse_depth_from_scan(read_velodyne(train / "velodyne" / "000001.bin"),
                               read_object_calib(train / "calib" / "000001.txt"), shape)
    x0 = (shape[1] - W) // 2
    return np.ascontiguousarray(d[shape[0] - H:, x0:x0 + W])


def _median_call_s(fn: Callable[[], object], n: int, warmup: int = 20) -> float:
    for _ in range(warmup):
        fn()
    times = []
    for _ in range(n):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def measure_pseudo_depth(n: int = 400) -> dict[str, Optional[float]]:
    """IP-Basic rates [Hz] on one core (OpenCV and torch limited to one thread while timing)."""
    import cv2
    import torch

    from pipeline.completion.pseudo_depth import PAPER_FILL, FillConfig, IPBasicFill

    names = {"pseudo_depth_hz_1core": PAPER_FILL,
             "pseudo_depth_bilateral_hz_1core": FillConfig(extrapolate=False, blur="bilateral"),
             "pseudo_depth_multiscale_hz_1core": FillConfig(multiscale=True, extrapolate=False, blur="bilateral")}
    sparse = _frame_sparse()
    if sparse is None:
        return dict.fromkeys(names)
    cv_threads, torch_threads = cv2.getNumThreads(), torch.get_num_threads()
    cv2.setNumThreads(1)
    torch.set_num_threads(1)
    try:
        out = {}
        for name, cfg in names.items():
            fill = IPBasicFill(sparse.shape, cfg)
            dst = np.empty_like(sparse)
            out[name] = 1.0 / _median_call_s(lambda f=fill, d=dst: f(sparse, out=d), n)
        return out
    finally:
        cv2.setNumThreads(cv_threads)
        torch.set_num_threads(torch_threads)


def _inputs(device, seed: int = 0):
    import torch

    g = torch.Generator().manual_seed(seed)
    rgb = torch.rand(1, 3, H, W, generator=g)
    pseudo = 5 + 60 * torch.rand(1, 1, H, W, generator=g)
    sparse = torch.where(torch.rand(1, 1, H, W, generator=g) < 0.05, pseudo, torch.zeros(()))
    return [t.to(device).contiguous(memory_format=torch.channels_last) for t in (rgb, sparse, pseudo)]


def time_forward_cpu(width: float, runs: int = 2) -> float:
    """Best seconds per 352x1216 frame of a unit at ``width`` on the CPU (float32, all threads)."""
    import torch

    from pipeline.completion.model import DCU

    torch.manual_seed(0)
    model = DCU(width=width).for_inference().to(memory_format=torch.channels_last)
    rgb, sparse, pseudo = _inputs("cpu")
    best = float("inf")
    with torch.inference_mode():
        model(rgb, sparse, pseudo)  # warm-up: oneDNN primitive creation
        for _ in range(runs):
            t0 = time.perf_counter()
            model(rgb, sparse, pseudo)
            best = min(best, time.perf_counter() - t0)
    return best


def time_forward_gpu_bf16(width: float = 1.0, n: int = 50) -> Optional[float]:
    """Mean seconds per 352x1216 frame on CUDA under bf16 autocast, or None without CUDA."""
    import torch

    if not torch.cuda.is_available():
        return None
    from pipeline.completion.model import DCU, autocast

    torch.backends.cudnn.benchmark = True
    torch.manual_seed(0)
    model = DCU(width=width).for_inference().cuda().to(memory_format=torch.channels_last)
    rgb, sparse, pseudo = _inputs("cuda")
    with torch.inference_mode(), autocast(torch.device("cuda")):
        for _ in range(10):
            model(rgb, sparse, pseudo)
        torch.cuda.synchronize()
        t0 = time.perf_counter()
        for _ in range(n):
            model(rgb, sparse, pseudo)
        torch.cuda.synchronize()
    return (time.perf_counter() - t0) / n


def measure() -> dict[str, Optional[float]]:
    from pipeline.completion.model import paper_parameter_count

    figures: dict[str, Optional[float]] = dict(measure_pseudo_depth())
    figures["completion_params_paper"] = float(paper_parameter_count(1.0))
    figures["completion_fps_cpu_light"] = 1.0 / time_forward_cpu(LIGHT_WIDTH, runs=3)
    s = time_forward_cpu(1.0, runs=2)
    figures["completion_fps_cpu_paper"] = 1.0 / s
    figures["completion_s_per_frame_cpu_paper"] = s
    g = time_forward_gpu_bf16(1.0)
    figures["completion_fps_gpu_paper_bf16"] = None if g is None else 1.0 / g
    return figures
