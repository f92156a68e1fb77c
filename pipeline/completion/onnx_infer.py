"""Run an exported DenseLiDAR unit (``pipeline export onnx``) on onnxruntime, with :class:`Completer`'s interface.

:class:`OnnxCompleter` is a :class:`~pipeline.completion.infer.Completer` whose network is an onnxruntime
``InferenceSession``: the frame preparation (pseudo depth, rectification), the padding to multiples of 16 and
crop back, the clip to [``min_depth_m``, 255 m] and the post-processing are Completer's own code; only the forward
pass differs. The settings come from the model's metadata (see :mod:`pipeline.completion.onnx_export`).

Providers: ``CPUExecutionProvider``; ``CUDAExecutionProvider`` (an ``onnxruntime-gpu`` install) for a ``cuda``
device, or for ``auto`` when it is available and a GPU is present. Threads: ``threads`` if given, else
``OMP_NUM_THREADS`` if set, else onnxruntime's default (one per physical core), as
``SessionOptions.intra_op_num_threads``; operators run one after another (``inter_op_num_threads = 1``).
"""

from __future__ import annotations

import os
import time
from pathlib import Path
from typing import Optional

import numpy as np
import torch

from pipeline.completion.dataset import FrameInputs
from pipeline.completion.infer import NETWORK_INPUTS, Completer
from pipeline.completion.onnx_export import OUTPUT_NAME, read_metadata
from pipeline.errors import DataError
from pipeline.torchutil import SetupError

CUDA_PROVIDER = "CUDAExecutionProvider"
CPU_PROVIDER = "CPUExecutionProvider"


def _onnxruntime():
    try:
        import onnxruntime
    except ImportError:
        raise SetupError("the onnxruntime backend needs onnxruntime: pip install -e '.[onnx]'") from None
    return onnxruntime


def thread_count(threads: Optional[int] = None) -> int:
    """Intra-op threads: ``threads`` if given, else ``OMP_NUM_THREADS`` (a positive integer) if set, else 0
    (onnxruntime's default, one per physical core)."""
    if threads is not None:
        if isinstance(threads, bool) or not isinstance(threads, int) or threads < 1:
            raise ValueError(f"threads must be a positive integer, got {threads!r}")
        return threads
    env = os.environ.get("OMP_NUM_THREADS", "").strip()
    return int(env) if env.isdigit() and int(env) > 0 else 0


def session_options(threads: Optional[int] = None):
    """onnxruntime ``SessionOptions`` with :func:`thread_count` intra-op threads, sequential execution, full
    graph optimisation and only errors logged."""
    ort = _onnxruntime()
    so = ort.SessionOptions()
    so.intra_op_num_threads = thread_count(threads)
    so.inter_op_num_threads = 1
    so.execution_mode = ort.ExecutionMode.ORT_SEQUENTIAL
    so.graph_optimization_level = ort.GraphOptimizationLevel.ORT_ENABLE_ALL
    so.log_severity_level = 3
    return so


def providers_for(device: str = "auto") -> tuple[list, torch.device]:
    """onnxruntime providers for ``device`` (``auto``, ``cpu``, ``cuda``, ``cuda:N``) and the device they run on.

    SetupError for a CUDA device when this onnxruntime has no CUDA provider, or an unknown device name.
    """
    available = _onnxruntime().get_available_providers()
    has_cuda = CUDA_PROVIDER in available
    if device == "auto":
        device = "cuda" if has_cuda and torch.cuda.is_available() else "cpu"
    try:
        dev = torch.device(device)
    except RuntimeError:
        raise SetupError(f"device must be auto, cpu, cuda or cuda:N, got {device!r}") from None
    if dev.type == "cuda":
        if not has_cuda:
            raise SetupError(f"device {device!r} requested, but this onnxruntime has no {CUDA_PROVIDER} "
                             "(install onnxruntime-gpu)")
        return [(CUDA_PROVIDER, {"device_id": dev.index or 0}), CPU_PROVIDER], dev
    if dev.type != "cpu":
        raise SetupError(f"the onnxruntime backend runs on cpu or cuda, got {device!r}")
    return [CPU_PROVIDER], dev


def make_session(model: os.PathLike | str | bytes, device: str = "auto", threads: Optional[int] = None):
    """An ``InferenceSession`` of ``model`` (a path or the serialised bytes) and the device it runs on."""
    ort = _onnxruntime()
    providers, dev = providers_for(device)
    src = model if isinstance(model, bytes) else str(model)
    return ort.InferenceSession(src, session_options(threads), providers=providers), dev


class OnnxCompleter(Completer):
    """An exported DenseLiDAR unit on onnxruntime; everything but the forward pass is :class:`Completer`'s.

    Attributes (besides Completer's settings): ``session`` (the ``InferenceSession``), ``path``,
    ``threads`` (its intra-op thread setting, 0 = onnxruntime's default) and ``providers``.
    """

    def __init__(self, session, meta: dict, device: torch.device, path: Optional[os.PathLike | str] = None,
                 threads: int = 0):
        self.session = session
        self.device = device
        self.use_autocast = False
        self.path = None if path is None else Path(path)
        self.threads = threads
        self.set_meta(meta)
        self.input_names = tuple(i.name for i in session.get_inputs())

    @property
    def providers(self) -> list[str]:
        return list(self.session.get_providers())

    @classmethod
    def from_onnx(cls, path: os.PathLike | str, device: str = "auto", threads: Optional[int] = None) -> "OnnxCompleter":
        """Load a model written by ``pipeline export onnx``; DataError naming ``path`` for anything else."""
        path = Path(path)
        if not path.is_file():
            raise DataError("ONNX model not found", path)
        n = thread_count(threads)
        try:
            session, dev = make_session(path, device, threads)
        except SetupError:
            raise
        except Exception as e:  # noqa: BLE001 - onnxruntime raises its own types for a bad file
            first = (str(e).splitlines() or [""])[0][:160]
            raise DataError(f"not a valid ONNX model ({e.__class__.__name__}: {first})", path) from None
        meta = read_metadata(session.get_modelmeta().custom_metadata_map, path)
        names = [i.name for i in session.get_inputs()]
        outputs = [o.name for o in session.get_outputs()]
        if not set(names) <= set(NETWORK_INPUTS) or "rgb" not in names or OUTPUT_NAME not in outputs:
            raise DataError(f"inputs {names} / outputs {outputs} are not those of an exported unit "
                            f"({', '.join(NETWORK_INPUTS)} -> {OUTPUT_NAME})", path)
        return cls(session, meta, dev, path, n)

    def run_network(self, args: list[np.ndarray]) -> np.ndarray:
        """The raw network output (1, 1, H', W') [m] for :meth:`network_inputs`-style arrays (NETWORK_INPUTS order)."""
        feeds = {name: a for name, a in zip(NETWORK_INPUTS, args) if name in self.input_names}
        return self.session.run([OUTPUT_NAME], feeds)[0]

    def predict(self, inputs: FrameInputs) -> tuple[np.ndarray, float]:
        """Dense depth (H, W) float32 [m] for prepared inputs, and the network seconds (as :meth:`Completer.predict`)."""
        args = [a.numpy() for a in self.network_inputs(inputs)]
        H, W = inputs.sparse.shape
        t0 = time.perf_counter()
        out = self.run_network(args)
        seconds = time.perf_counter() - t0
        return self.clip_depth(out[0, 0, :H, :W]), seconds
