"""Which runtime executes a DenseLiDAR unit: torch (a ``.pt`` checkpoint) or onnxruntime (an exported ``.onnx``).

Both return an object with the :class:`~pipeline.completion.infer.Completer` interface (``predict(inputs)``,
``__call__(rgb, sparse, ...)``, ``complete(rgb, sparse, K)``), so every caller (``pipeline complete``,
``pipeline run completion``, the benchmarks) chooses the runtime with one argument.
"""

from __future__ import annotations

import os
from collections import OrderedDict
from pathlib import Path

BACKENDS = ("torch", "onnxruntime")


def load_completer(weights: os.PathLike | str, backend: str = "torch", device: str = "auto"):
    """The completer for ``weights`` run by ``backend`` (``torch``: a checkpoint; ``onnxruntime``: an .onnx file)."""
    if backend == "torch":
        from pipeline.completion.infer import Completer

        return Completer.from_checkpoint(weights, device=device)
    if backend == "onnxruntime":
        from pipeline.completion.onnx_infer import OnnxCompleter

        return OnnxCompleter.from_onnx(weights, device=device)
    raise ValueError(f"backend must be one of {', '.join(BACKENDS)}, got {backend!r}")


CACHE_SIZE = 4
"""Completers :func:`cached_completer` keeps per process (the indoor study scores two units on every frame)."""
_CACHED: "OrderedDict[tuple, object]" = OrderedDict()


def cached_completer(weights: os.PathLike | str, backend: str = "torch", device: str = "auto"):
    """:func:`load_completer` of ``weights``, loaded once per process and again when the file changes (per-frame
    workers call this per frame); the :data:`CACHE_SIZE` most recently used are kept."""
    st = Path(weights).stat()
    key = (str(Path(weights).resolve()), st.st_size, st.st_mtime_ns, backend, device)
    if key in _CACHED:
        _CACHED.move_to_end(key)
    else:
        _CACHED[key] = load_completer(weights, backend, device)
        while len(_CACHED) > CACHE_SIZE:
            _CACHED.popitem(last=False)
    return _CACHED[key]
