"""Speed of DenseLiDAR's core: the IP-Basic pseudo depth and the DCU forward pass, at 352x1216.

Figures:
- ``pseudo_depth_hz_1core``: IP-Basic fast fill in the paper configuration (extrapolation + Gaussian) on the
  real sparse depth of KITTI object frame 000001, cropped to 352x1216 (bottom rows, centre columns), with
  OpenCV and torch on one thread (median of per-call times). ``pseudo_depth_bilateral_hz_1core`` and
  ``pseudo_depth_multiscale_hz_1core`` time the bilateral and multi-scale variants (no extrapolation).
  None without ``../shared/kitti-samples``.
- ``completion_params_paper``: parameters of the unit at width 1.0.
- ``completion_fps_cpu_light`` (width :data:`LIGHT_WIDTH`), ``completion_fps_cpu_paper`` and
  ``completion_s_per_frame_cpu_paper`` (width 1.0): the network alone on one 352x1216 frame, float32, torch's
  threads (stated in the figure's details), BN folded, channels-last, inference mode (median of a few runs after
  a warm-up). ``completion_fps_cpu_paper_end_to_end``: the whole method on the CPU (pseudo depth, rectification,
  network, post-processing).
- ``completion_fps_cpu_light_onnxruntime``: the light unit of ``completion_fps_cpu_light`` (same weights, same
  inputs) exported to ONNX (:mod:`pipeline.completion.onnx_export`) and run by onnxruntime with as many intra-op
  threads as torch had (``onnxruntime_threads`` in its details), the same warm-up and median; None with the reason
  without the ``onnx`` extra.
- ``completion_fps_gpu_paper_fp32`` and ``completion_fps_gpu_paper_bf16``: the network alone (inputs already on
  the device), width 1.0 at 352x1216, float32 and under bf16 autocast: the paper's "50 Hz" is such a
  network-only figure. ``completion_fps_gpu_paper_{fp32,bf16}_end_to_end``: the whole method with the network on
  CUDA and pseudo depth, rectification and post-processing on the CPU. None without CUDA, with the reason.

Every timed figure goes through :func:`pipeline.timing.time_call` (warm-up, then the median; on CUDA with events,
the device synchronised before each clock read) and is a :class:`~pipeline.bench.Measured` whose details say how:
method, synchronised or not, device name, torch threads, precision and whether the CPU stages are included.

Allocator note (REFERENCE section 3): the IP-Basic timings quoted there held only with large allocations
kept off fresh mmaps, ``GLIBC_TUNABLES=glibc.malloc.mmap_threshold=268435456:glibc.malloc.trim_threshold=
1073741824``; with glibc's default each 1.7 MB temporary is page-faulted anew and the time doubles and
swings. :class:`~pipeline.completion.pseudo_depth.IPBasicFill` reuses its buffers, so it depends on this
much less, but ``make bench`` should still export that tunable (it must be set before Python starts).
"""

from __future__ import annotations

from pathlib import Path
from typing import Optional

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


def _frame() -> tuple[np.ndarray, np.ndarray, str]:
    """RGB (352, 1216, 3) uint8, sparse depth (352, 1216) [m] and what they are, for the end-to-end figures: the
    real object frame 000001 (RGB cropped as the sparse depth), or a synthetic 5 %-dense frame without samples."""
    sparse = _frame_sparse()
    if sparse is not None:
        from pipeline.kitti.files import read_image

        rgb = read_image(SAMPLES / "object" / "training" / "image_2" / "000001.png")
        x0 = (rgb.shape[1] - W) // 2
        return np.ascontiguousarray(rgb[rgb.shape[0] - H:, x0:x0 + W]), sparse, "KITTI object frame 000001"
    rng = np.random.default_rng(0)
    depth = (5 + 60 * rng.random((H, W))).astype(np.float32)
    sparse = np.where(rng.random((H, W)) < 0.05, depth, 0).astype(np.float32)
    return rng.integers(0, 256, (H, W, 3), dtype=np.uint8), sparse, "synthetic 5 %-dense frame (no samples)"


def _details(timing, **more) -> dict:
    """A timing's fields (and ``more``) as a figure's details."""
    return {**{k: v for k, v in timing.to_json().items() if k != "hz"}, **more}


def measure_pseudo_depth(n: int = 400) -> dict[str, object]:
    """IP-Basic rates [Hz] on one core (OpenCV and torch limited to one thread while timing)."""
    import cv2
    import torch

    from pipeline.completion.pseudo_depth import PAPER_FILL, FillConfig, IPBasicFill

    names = {"pseudo_depth_hz_1core": PAPER_FILL,
             "pseudo_depth_bilateral_hz_1core": FillConfig(extrapolate=False, blur="bilateral"),
             "pseudo_depth_multiscale_hz_1core": FillConfig(multiscale=True, extrapolate=False, blur="bilateral")}
    from pipeline.bench import Measured
    from pipeline.timing import time_call

    sparse = _frame_sparse()
    if sparse is None:
        return {k: Measured.missing(f"no KITTI samples at {SAMPLES}") for k in names}
    cv_threads, torch_threads = cv2.getNumThreads(), torch.get_num_threads()
    cv2.setNumThreads(1)
    torch.set_num_threads(1)
    try:
        out = {}
        for name, cfg in names.items():
            fill = IPBasicFill(sparse.shape, cfg)
            dst = np.empty_like(sparse)
            t = time_call(lambda f=fill, d=dst: f(sparse, out=d), "cpu", warmup=20, runs=n)
            out[name] = Measured(t.hz, _details(t, opencv_threads=1, includes_cpu_stages=True))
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


def forward_timing(width: float, device: str = "cpu", precision: str = "fp32", warmup: int = 1, runs: int = 2):
    """:class:`~pipeline.timing.Timing` of the network alone (352x1216, inputs on ``device``, BN folded,
    channels-last, inference mode) at ``width``, float32 or under bf16 autocast (CUDA only)."""
    import torch

    from pipeline.completion.model import DCU
    from pipeline.timing import time_call
    from pipeline.torchutil import autocast

    dev = torch.device(device)
    if precision == "bf16" and dev.type != "cuda":
        raise ValueError("bf16 autocast runs on CUDA only (the CPU would time float32 under the bf16 name)")
    if dev.type == "cuda":
        torch.backends.cudnn.benchmark = True
    torch.manual_seed(0)
    model = DCU(width=width).for_inference().to(dev, memory_format=torch.channels_last)
    rgb, sparse, pseudo = _inputs(dev)

    def forward():
        with torch.inference_mode(), autocast(dev, precision == "bf16"):
            model(rgb, sparse, pseudo)

    return time_call(forward, dev, warmup=warmup, runs=runs)  # warm-up: oneDNN primitives / cuDNN algorithms


def onnxruntime_forward_timing(width: float, warmup: int = 1, runs: int = 3, threads: Optional[int] = None):
    """:class:`~pipeline.timing.Timing` of the network of :func:`forward_timing` on the CPU (same seed, so the same
    weights; the same 352x1216 inputs), exported to ONNX and run by onnxruntime with ``threads`` intra-op threads
    (default: torch's thread count, so that both runtimes get the same number). SetupError without the onnx extra."""
    import torch

    from pipeline.completion.infer import NETWORK_INPUTS
    from pipeline.completion.model import DCU
    from pipeline.completion.onnx_export import OUTPUT_NAME, to_onnx_model
    from pipeline.completion.onnx_infer import make_session
    from pipeline.timing import time_call

    torch.manual_seed(0)
    model = DCU(width=width).for_inference()
    proto = to_onnx_model(model)
    session, _ = make_session(proto.SerializeToString(), "cpu", threads or torch.get_num_threads())
    feeds = {name: t.contiguous().numpy() for name, t in zip(NETWORK_INPUTS, _inputs("cpu"))}
    return time_call(lambda: session.run([OUTPUT_NAME], feeds), "cpu", warmup=warmup, runs=runs)


def _onnxruntime_light_figure(light) -> object:
    """``completion_fps_cpu_light_onnxruntime``: as the torch figure ``light`` (a Timing), on onnxruntime with as
    many threads, warm-up calls and timed runs; None with the reason without the onnx extra."""
    from pipeline.bench import Measured
    from pipeline.torchutil import SetupError

    net = {"precision": "fp32", "includes_cpu_stages": False, "width": LIGHT_WIDTH, "runtime": "onnxruntime"}
    try:
        t = onnxruntime_forward_timing(LIGHT_WIDTH, warmup=light.warmup, runs=light.runs, threads=light.threads)
    except SetupError as e:
        return Measured.missing(str(e), **net)
    import onnxruntime

    return Measured(t.hz, _details(t, onnxruntime=onnxruntime.__version__, onnxruntime_threads=light.threads, **net))


def end_to_end_timings(device: str, precisions=("fp32",), warmup: int = 1, runs: int = 2) -> dict[str, tuple]:
    """Per precision, the :class:`~pipeline.completion.speed.SpeedFigure` of the whole method (paper width, the
    network on ``device``, pseudo depth, rectification and post-processing on the CPU) and the frame's label."""
    import torch

    from pipeline.completion.infer import Completer
    from pipeline.completion.model import DCU
    from pipeline.completion.speed import completion_speed

    torch.manual_seed(0)
    model = DCU(width=1.0)
    comp = Completer(model, {**model.hparams, "rectification": True, "rectify_threshold_m": 1.0}, device=device)
    rgb, sparse, label = _frame()
    figs = completion_speed(comp, rgb, sparse, warmup=warmup, runs=runs, precisions=precisions,
                            scopes=("end_to_end",))
    return {f.precision: (f, label) for f in figs}


def _gpu_figures() -> dict[str, object]:
    """The GPU figures (network alone and end to end, fp32 and bf16), each None with the reason without CUDA."""
    import torch

    from pipeline.bench import Measured

    names = {(scope, p): f"completion_fps_gpu_paper_{p}" + ("_end_to_end" if scope == "end_to_end" else "")
             for scope in ("network", "end_to_end") for p in ("fp32", "bf16")}
    if not torch.cuda.is_available():
        return {name: Measured.missing("no CUDA device on this machine (torch.cuda.is_available() is False)",
                                       precision=p, includes_cpu_stages=scope == "end_to_end")
                for (scope, p), name in names.items()}
    out: dict[str, object] = {}
    for p in ("fp32", "bf16"):
        t = forward_timing(1.0, "cuda", p, warmup=10, runs=50)
        out[names["network", p]] = Measured(t.hz, _details(t, precision=p, includes_cpu_stages=False))
    for p, (f, label) in end_to_end_timings("cuda", ("fp32", "bf16"), warmup=3, runs=10).items():
        out[names["end_to_end", p]] = Measured(f.fps, {**f.to_json(), "frame": label})
    return out


def measure() -> dict[str, object]:
    from pipeline.bench import Measured
    from pipeline.completion.model import paper_parameter_count

    figures: dict[str, object] = dict(measure_pseudo_depth())
    figures["completion_params_paper"] = float(paper_parameter_count(1.0))
    light = forward_timing(LIGHT_WIDTH, "cpu", "fp32", warmup=1, runs=3)
    net = {"precision": "fp32", "includes_cpu_stages": False}
    figures["completion_fps_cpu_light"] = Measured(light.hz, _details(light, width=LIGHT_WIDTH, **net))
    figures["completion_fps_cpu_light_onnxruntime"] = _onnxruntime_light_figure(light)
    paper = forward_timing(1.0, "cpu", "fp32", warmup=1, runs=2)
    figures["completion_fps_cpu_paper"] = Measured(paper.hz, _details(paper, **net))
    figures["completion_s_per_frame_cpu_paper"] = Measured(paper.median_s, _details(paper, **net))
    f, label = end_to_end_timings("cpu", ("fp32",))["fp32"]
    figures["completion_fps_cpu_paper_end_to_end"] = Measured(f.fps, {**f.to_json(), "frame": label})
    figures.update(_gpu_figures())
    return figures
