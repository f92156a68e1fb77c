"""``pipeline export onnx``: a trained DenseLiDAR unit as an ONNX model, for deployment on onnxruntime.

The library function is :func:`pipeline.completion.onnx_export.export_onnx` (dynamic H and W, the checkpoint's
inference settings and sha256 in the model's metadata, verified against torch before the atomic write); the
model runs with ``pipeline run completion --backend onnxruntime --weights MODEL.onnx`` or
``pipeline.completion.backends.load_completer(path, "onnxruntime")``.
"""

from __future__ import annotations

import argparse
from pathlib import Path


def register(groups) -> None:
    p = groups["export"].add_parser(
        "onnx", help="export a completion checkpoint to ONNX (dynamic height and width)",
        description="Export a DenseLiDAR completion checkpoint to an ONNX model with dynamic height and width "
        "(multiples of 16; inputs rgb, sparse, pseudo, output depth), its inference settings and the checkpoint's "
        "sha256 in the model's metadata. The export is compared with torch on two frame sizes before it is written.")
    p.add_argument("--weights", type=Path, default=None,
                   help="completion checkpoint (.pt; default: the shipped pipeline/weights/completion_default.pt)")
    p.add_argument("--out", type=Path, required=True, help="ONNX file to write (replaced atomically)")
    p.add_argument("--opset", type=int, default=None, help="ONNX opset (default: 18)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from pipeline.completion.onnx_export import OPSET, export_onnx
    from pipeline.runs.depth_maps import SHIPPED_COMPLETION_WEIGHTS

    weights = args.weights if args.weights is not None else SHIPPED_COMPLETION_WEIGHTS
    res = export_onnx(weights, args.out, opset=OPSET if args.opset is None else args.opset)
    sizes = ", ".join(f"{h}x{w}" for h, w in res.verified_sizes)
    m = res.metadata
    print(f"wrote {res.path} ({res.bytes / 1e6:.1f} MB, opset {res.opset}) from {res.source} "
          f"(sha256 {res.source_sha256[:12]}...)")
    print(f"width {m['width']}, rectification {m['rectification']}, min_depth_m {m['min_depth_m']}; "
          f"onnxruntime vs torch at {sizes} (H x W): max |diff| {res.max_abs_diff_m * 1e3:.4f} mm")
    return 0
