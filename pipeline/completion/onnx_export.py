"""Export a trained DenseLiDAR unit to ONNX, for deployment on onnxruntime (or any ONNX runtime).

The exported graph is the inference network of :class:`~pipeline.completion.infer.Completer` (batch norms
folded into the convs), traced with torch's ONNX exporter (``torch.onnx.export(..., dynamo=True)``):

- inputs ``rgb`` (1, 3, H, W) float32 in [0, 1], ``sparse`` (1, 1, H, W) float32 [m] (the rectified sparse depth
  the unit sees; 0 = no value) and ``pseudo`` (1, 1, H, W) float32 [m] (IP-Basic's pseudo depth), exactly what
  :meth:`Completer.network_inputs` makes of a frame;
- output ``depth`` (1, 1, H, W) float32 [m], before the clip to [``min_depth_m``, 255 m] (the runtime applies it);
- H and W are dynamic: any multiples of 16 (the caller pads, as :class:`Completer` does).

The settings inference needs are stored in the model's ``metadata_props`` under ``denselidar.*`` keys, each
value JSON: ``width``, ``residual``, ``depth_input``, ``rectification``, ``rectify_threshold_m``,
``min_depth_m``, and ``source_sha256`` / ``source_name`` of the checkpoint; ``denselidar.exporter`` marks a model
of this exporter (:func:`read_metadata` refuses models without it). Every export is verified before it is
written: onnxruntime's output is compared with torch's on random frames of two sizes, neither of them the
traced one.

Needs the ``onnx`` extra (``onnx``, ``onnxruntime``, ``onnxscript``).
"""

from __future__ import annotations

import hashlib
import json
import logging
import os
import types
import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import Mapping, Optional, Sequence

import numpy as np
import torch

from pipeline.completion.infer import NETWORK_INPUTS, Completer, check_inference_meta
from pipeline.completion.model import DCU, DIVISOR
from pipeline.errors import DataError
from pipeline.fsutil import atomic_path
from pipeline.torchutil import SetupError

OUTPUT_NAME = "depth"
OPSET = 18
PREFIX = "denselidar."
EXPORTER = "denselidar-suite pipeline.completion.onnx_export"
FORMAT_VERSION = 1
#: The checkpoint meta an exported model carries (inference settings and the unit's hyper-parameters).
META_KEYS = ("width", "residual", "depth_input", "rectification", "rectify_threshold_m", "min_depth_m")
TRACE_SIZE = (64, 128)
VERIFY_SIZES = ((48, 160), (96, 96))
VERIFY_TOLERANCE_M = 1e-3
MAX_SIDE = 16 * 1024  # the largest H or W the exported model declares


class ExportError(RuntimeError):
    """The exported graph does not reproduce the torch unit (a bug of the exporter, not of the user's file)."""


@dataclass(frozen=True)
class OnnxExport:
    """What :func:`export_onnx` wrote."""

    path: Path
    source: Path
    source_sha256: str
    metadata: dict  # the ``denselidar.*`` values, decoded
    opset: int
    verified_sizes: tuple  # the (H, W) at which onnxruntime was compared with torch
    max_abs_diff_m: float  # the largest |onnxruntime - torch| over them [m]
    bytes: int


def sha256_file(path: os.PathLike | str, chunk: int = 1 << 20) -> str:
    """sha256 (hex) of a file's bytes."""
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(chunk), b""):
            h.update(block)
    return h.hexdigest()


def _need_export_packages() -> None:
    missing = []
    for name in ("onnx", "onnxscript", "onnxruntime"):
        try:
            __import__(name)
        except ImportError:
            missing.append(name)
    if missing:
        raise SetupError(f"ONNX export needs {', '.join(missing)}: pip install -e '.[onnx]'")


def _unchecked(model: DCU) -> DCU:
    """``model`` with its input checks off, for tracing: the RGB range check reads tensor values, which an
    exported graph cannot; the runtime (:class:`~pipeline.completion.onnx_infer.OnnxCompleter`) feeds prepared
    inputs, as :class:`Completer` does."""
    model.check_inputs = types.MethodType(lambda self, rgb, sparse, pseudo: None, model)
    return model


def random_inputs(H: int, W: int, seed: int = 0) -> list[torch.Tensor]:
    """A plausible network input of size (H, W): RGB in [0, 1], pseudo depth in [5, 65] m, 5 % of it as sparse."""
    g = torch.Generator().manual_seed(seed)
    rgb = torch.rand(1, 3, H, W, generator=g)
    pseudo = 5 + 60 * torch.rand(1, 1, H, W, generator=g)
    sparse = torch.where(torch.rand(1, 1, H, W, generator=g) < 0.05, pseudo, torch.zeros(()))
    return [rgb, sparse, pseudo]


def to_onnx_model(model: DCU, metadata: Optional[Mapping[str, str]] = None, opset: int = OPSET):
    """The ``onnx.ModelProto`` of an inference-ready unit (eval mode, batch norms folded: ``DCU.for_inference()``),
    with dynamic H and W (multiples of 16) and ``metadata`` as its ``metadata_props``. ``model`` is not changed."""
    import copy

    _need_export_packages()
    import onnx

    net = _unchecked(copy.deepcopy(model).eval())
    h = torch.export.Dim("h16", min=1, max=MAX_SIDE // DIVISOR)
    w = torch.export.Dim("w16", min=1, max=MAX_SIDE // DIVISOR)
    dims = {2: DIVISOR * h, 3: DIVISOR * w}
    quiet = logging.getLogger("torch.onnx")  # the exporter logs what it skips (torchvision ops) and renames
    level = quiet.level
    quiet.setLevel(logging.ERROR)
    try:
        with torch.inference_mode(False), torch.no_grad(), warnings.catch_warnings():
            warnings.simplefilter("ignore")
            program = torch.onnx.export(net, tuple(random_inputs(*TRACE_SIZE)), input_names=list(NETWORK_INPUTS),
                                        output_names=[OUTPUT_NAME], dynamic_shapes={k: dims for k in NETWORK_INPUTS},
                                        opset_version=opset, dynamo=True, verbose=False)
    finally:
        quiet.setLevel(level)
    proto = program.model_proto
    if metadata:
        onnx.helper.set_model_props(proto, dict(metadata))
    return proto


def export_metadata(completer: Completer, source: os.PathLike | str, source_sha256: str) -> dict[str, str]:
    """The ``metadata_props`` of a model exported from ``completer`` (loaded from checkpoint ``source``)."""
    values = {**completer.meta, "rectification": completer.rectification,
              "rectify_threshold_m": completer.rectify_threshold_m, "min_depth_m": completer.min_depth_m}
    props = {PREFIX + k: json.dumps(values[k]) for k in META_KEYS}
    props.update({PREFIX + "exporter": EXPORTER, PREFIX + "format_version": str(FORMAT_VERSION),
                  PREFIX + "source_sha256": json.dumps(source_sha256),
                  PREFIX + "source_name": json.dumps(Path(source).name)})
    return props


def read_metadata(props: Mapping[str, str], path: os.PathLike | str) -> dict:
    """The meta of an exported model from its ``metadata_props`` (``denselidar.*``, prefix removed, values decoded).

    DataError naming ``path`` for a model this exporter did not write, or whose values are not usable.
    """
    if props.get(PREFIX + "exporter") != EXPORTER:
        raise DataError("not a DenseLiDAR model exported by `pipeline export onnx` (no denselidar.exporter entry "
                        "in its metadata)", path)
    if props.get(PREFIX + "format_version") != str(FORMAT_VERSION):
        raise DataError(f"exported in format {props.get(PREFIX + 'format_version')!r}, this version reads "
                        f"{FORMAT_VERSION}", path)
    meta = {}
    for key, text in props.items():
        if key.startswith(PREFIX) and key not in (PREFIX + "exporter", PREFIX + "format_version"):
            try:
                meta[key[len(PREFIX):]] = json.loads(text)
            except json.JSONDecodeError:
                raise DataError(f"metadata {key} is not JSON: {text[:60]!r}", path) from None
    missing = [k for k in META_KEYS if k not in meta]
    if missing:
        raise DataError(f"metadata lacks {', '.join(PREFIX + k for k in missing)}", path)
    try:
        check_inference_meta(meta)
    except (ValueError, TypeError) as e:
        raise DataError(f"metadata is not usable ({e})", path) from None
    return meta


def verify_export(model: DCU, session, sizes: Sequence[tuple[int, int]] = VERIFY_SIZES) -> float:
    """The largest |onnxruntime - torch| [m] of an exported model's onnxruntime ``session`` against ``model`` on
    random frames of each (H, W) in ``sizes``; ExportError when it exceeds :data:`VERIFY_TOLERANCE_M` or a shape
    differs."""
    names = {i.name for i in session.get_inputs()}
    worst = 0.0
    for k, (H, W) in enumerate(sizes):
        args = random_inputs(H, W, seed=1 + k)
        with torch.inference_mode():
            want = model(*args).numpy()
        got = session.run([OUTPUT_NAME], {n: a.numpy() for n, a in zip(NETWORK_INPUTS, args) if n in names})[0]
        if got.shape != want.shape:
            raise ExportError(f"exported model gives {got.shape} at {H}x{W}, torch {want.shape}")
        worst = max(worst, float(np.abs(got - want).max()))
    if not worst <= VERIFY_TOLERANCE_M:
        raise ExportError(f"exported model differs from torch by {worst:.3g} m (tolerance {VERIFY_TOLERANCE_M} m)")
    return worst


def export_onnx(weights: os.PathLike | str, out: os.PathLike | str, *, opset: int = OPSET,
                verify_sizes: Sequence[tuple[int, int]] = VERIFY_SIZES) -> OnnxExport:
    """Export the completion checkpoint ``weights`` to the ONNX file ``out`` (written atomically, verified first).

    DataError naming ``weights`` when it is not a usable completion checkpoint; SetupError without the
    ``onnx`` extra.
    """
    weights, out = Path(weights), Path(out)
    if out.is_dir():
        raise DataError("is a folder; give the .onnx file to write", out)
    _need_export_packages()
    import onnx

    from pipeline.completion.onnx_infer import OnnxCompleter

    completer = Completer.from_checkpoint(weights, device="cpu")  # DataError naming the file; BN folded
    sha = sha256_file(weights)
    props = export_metadata(completer, weights, sha)
    proto = to_onnx_model(completer.model, props, opset)
    with atomic_path(out) as tmp:
        onnx.save_model(proto, str(tmp))
        exported = OnnxCompleter.from_onnx(tmp, device="cpu", threads=1)  # reads the metadata back
        worst = verify_export(completer.model, exported.session, verify_sizes)
    meta = exported.meta
    return OnnxExport(out, weights, sha, meta, opset, tuple(tuple(s) for s in verify_sizes), worst,
                      out.stat().st_size)
