"""The ``speed`` block of ``pipeline run completion``: frames per second, measured honestly, on this machine.

Per-frame timings of the prediction pass would mix cold first frames, worker processes and (with ``--shard``)
other machines; so the figures are measured apart, by the process that writes the summary (the final, unsharded
run), on the split's first frame: :func:`pipeline.completion.speed.completion_speed` (network only and end to
end, fp32 and bf16; warm-up, median, CUDA synchronised before each clock read), each figure with the device's
name and torch's thread count.
"""

from __future__ import annotations

from typing import Any, Optional

from pipeline.report import markdown_table

DEFAULT_RUNS = 5
DEFAULT_WARMUP = 2


def run_speed(comp, item: tuple[str, Any], runs: int = DEFAULT_RUNS, warmup: int = DEFAULT_WARMUP) -> dict[str, Any]:
    """The speed block for completer ``comp`` on ``item`` = (relative GT path, DepthFrame); ``runs`` 0: not timed."""
    from pipeline.completion.dataset import load_frame
    from pipeline.completion.speed import completion_speed, speed_json

    rel, frame = item
    if runs < 1:
        return {"frame": rel, "figures": {}, "skipped": "not timed (--speed-runs 0)"}
    rgb, sparse, _ = load_frame(frame, with_gt=False)
    doc = speed_json(completion_speed(comp, rgb, sparse, warmup=warmup, runs=runs), rel, sparse.shape)
    return {**doc, "measured_by": "the process that wrote this summary (the final, unsharded run)"}


def speed_markdown(speed: Optional[dict[str, Any]]) -> str:
    """The speed section of ``summary.md``: one row per scope and precision."""
    if not speed or not speed.get("figures"):
        return "Speed: " + (speed or {}).get("skipped", "not measured") + "\n"
    rows = []
    for name, f in speed["figures"].items():
        fps = "-" if f["fps"] is None else f"{f['fps']:.4g}"
        how = f.get("reason") or (f"{f['method']}, median of {f['runs']} after {f['warmup']} warm-up, "
                                  f"torch threads {f['threads']}")
        rows.append([name, fps, "yes" if f["includes_cpu_stages"] else "no", f.get("device_name") or "-", how])
    h, w = speed.get("frame_hw", ("?", "?"))
    return (f"Speed on frame {speed['frame']} ({w}x{h}), median frames per second; network: forward pass only (the "
            "paper's 50 Hz is network-only), end_to_end: with pseudo depth, rectification and post-processing on "
            "the CPU:\n\n" + markdown_table(["figure", "fps", "CPU stages", "device", "how"], rows) + "\n")
