"""Which runtime executes a DenseLiDAR unit: torch (a ``.pt`` checkpoint) or onnxruntime (an exported ``.onnx``).

Both return an object with the :class:`~pipeline.completion.infer.Completer` interface (``predict(inputs)``,
``__call__(rgb, sparse, ...)``, ``complete(rgb, sparse, K)``), so every caller (``pipeline complete``,
``pipeline run completion``, the benchmarks) chooses the runtime with one argument.
"""

from __future__ import annotations

import os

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
