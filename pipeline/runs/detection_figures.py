"""``run detection``'s bird's-eye figures: each input's points with the ground truth and the predicted boxes."""

from __future__ import annotations

from pathlib import Path
from typing import Mapping, Optional, Sequence

import numpy as np

from pipeline.config.detection import DetectionConfig
from pipeline.kitti.layouts import ObjectFrame
from pipeline.runs.detection_report import CLASSES


def write_figures(fig_dir: Path, frames: Sequence[ObjectFrame], sources: Mapping[str, tuple[str, str]],
                  results: Mapping[str, dict], depth_maps, cfg: DetectionConfig) -> list[Path]:
    """Bird's-eye views of the first frames with ground truth: each input's points, GT (green), predictions (red).

    Args:
        fig_dir: folder of the figures ``bev_<frame>_<input>.png``.
        frames: the split's frames, in order; the first ``cfg.figure_frames`` with ground truth of
            :data:`CLASSES` are drawn.
        sources: input -> (frustum source, policy), as ``detection.input_source`` gives it; one figure per input.
        results: input -> {frame number: Labels of that frame's detections}.
        depth_maps: where the cached depth maps lie (:class:`pipeline.runs.depth_maps.DepthMaps`, ``.path(kind, id)``).
        cfg: the detection config (``figure_frames``, ``figure_min_score``).
    """
    from detection.frustum import FramePoints
    from pipeline.kitti.calib import read_object_calib
    from pipeline.kitti.files import read_depth_png, read_labels, read_png_info, read_velodyne
    from pipeline.kitti.geometry import box_corners, depth_map_to_rect
    from pipeline.viz import save_bev_clouds

    written: list[Path] = []
    for frame in frames:
        if len(written) >= cfg.figure_frames * len(sources):
            break
        gt = read_labels(frame.label_2)
        gt = gt.select(np.isin(gt.type, CLASSES))
        if len(gt) == 0:
            continue
        calib = read_object_calib(frame.calib)
        info = read_png_info(frame.image_2)
        sparse = FramePoints.build(calib, (info.height, info.width), read_velodyne(frame.velodyne)).sparse_rect
        gt_corners = box_corners(gt.dimensions, gt.location, gt.rotation_y)
        for name, (source, policy) in sources.items():
            pts = sparse[:, :3]
            caption = "scan"
            if source != "sparse":
                dense = depth_map_to_rect(read_depth_png(depth_maps.path(source, frame.frame_id)), calib.P[2])[0]
                pts = np.concatenate([pts, dense]) if policy == "sparse_fill" else dense
                caption = f"{source} depth" + (" + scan" if policy == "sparse_fill" else "")
            det = results[name].get(int(frame.frame_id))
            boxes = [(gt_corners, "lime")]
            n_det = 0
            if det is not None and len(det):
                keep = det.select(det.score >= cfg.figure_min_score)
                n_det = len(keep)
                if n_det:
                    boxes.append((box_corners(keep.dimensions, keep.location, keep.rotation_y), "red"))
            path = fig_dir / f"bev_{frame.frame_id}_{name}.png"
            save_bev_clouds(path, [(caption, pts)], boxes=boxes,
                            title=f"frame {frame.frame_id}, input {name}\nGT green ({len(gt)}), predicted red "
                            f"({n_det}, score >= {cfg.figure_min_score:g})")
            written.append(path)
    return written


def write_ap_figure(path: Path, summary) -> Optional[Path]:
    """Moderate AP_3D per class and input (bars: mean over seeds, error bars: their std) and, beside it, each
    input's difference to sparse LiDAR with its bootstrap interval. ``summary``: a DetectionSummary."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from pipeline.viz import save_figure

    names = list(summary.inputs)
    if not names:
        return None
    mod = 1
    fig, axes = plt.subplots(1, 2 if summary.deltas else 1, figsize=(11 if summary.deltas else 6, 3.8),
                             squeeze=False)
    ax = axes[0, 0]
    x = np.arange(len(CLASSES))
    w = 0.8 / len(names)
    for i, n in enumerate(names):
        b = summary.inputs[n]
        mean = [b.mean(c, "3d")[mod] for c in CLASSES]
        std = [b.std(c, "3d")[mod] for c in CLASSES]
        ax.bar(x + (i - (len(names) - 1) / 2) * w, [np.nan if v is None else v for v in mean], w,
               yerr=[0 if v is None else v for v in std], capsize=3, label=f"{n} ({b.seeds} seeds)")
    ax.set_xticks(x, CLASSES)
    ax.set_ylabel("moderate AP_3D (R40) [%]")
    ax.set_ylim(0, 100)
    ax.grid(axis="y", alpha=0.3)
    ax.legend(fontsize=8)
    ax.set_title(f"{summary.split}: {summary.data}", fontsize=8)
    if summary.deltas:
        ax = axes[0, 1]
        dn = list(summary.deltas)
        w = 0.8 / len(dn)
        for i, n in enumerate(dn):
            d = [summary.deltas[n][c]["delta"][mod] for c in CLASSES]
            lo = [summary.deltas[n][c]["ci95"][mod][0] for c in CLASSES]
            hi = [summary.deltas[n][c]["ci95"][mod][1] for c in CLASSES]
            err = np.array([[dv - lv for dv, lv in zip(d, lo)], [hv - dv for dv, hv in zip(d, hi)]])
            ax.errorbar(x + (i - (len(dn) - 1) / 2) * w, d, yerr=err, fmt="o", capsize=4, label=f"{n} - sparse")
        ax.axhline(0, color="k", lw=0.8)
        ax.set_xticks(x, CLASSES)
        ax.set_ylabel("moderate AP_3D difference [points]")
        ax.set_title("paired bootstrap, 95 % intervals", fontsize=8)
        ax.grid(axis="y", alpha=0.3)
        ax.legend(fontsize=8)
    fig.tight_layout()
    return save_figure(fig, path, dpi=110)


def write_holdout_curves(csv_path: Path, png_path: Path, rows: Sequence[Mapping]) -> Optional[Path]:
    """The detectors' held-out learning curves: ``rows`` (:func:`detection_report.holdout_curve_rows`) as a CSV and
    a figure with one panel per input, the held-out box error [1 - share of boxes at the KITTI 3D IoU] against the
    epoch for every seed, a star on each kept epoch. Nothing is written when no row has a held-out value."""
    import csv
    import io

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from pipeline.fsutil import write_text_atomic
    from pipeline.runs.detection_report import HOLDOUT_COLUMNS
    from pipeline.viz import save_figure

    rows = [r for r in rows if np.isfinite(r["holdout_box_error"])]
    if not rows:
        return None
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=HOLDOUT_COLUMNS, lineterminator="\n")
    w.writeheader()
    for r in rows:
        w.writerow({k: (f"{r[k]:.3g}" if k == "lr" else f"{r[k]:.4f}") if isinstance(r[k], float) else r[k]
                    for k in HOLDOUT_COLUMNS})
    write_text_atomic(csv_path, buf.getvalue())
    names = list(dict.fromkeys(r["input"] for r in rows))
    fig, axes = plt.subplots(1, len(names), figsize=(3.5 * len(names) + 0.5, 3.3), sharey=True, squeeze=False)
    for ax, name in zip(axes[0], names):
        for seed in dict.fromkeys(r["seed"] for r in rows if r["input"] == name):
            mine = [r for r in rows if r["input"] == name and r["seed"] == seed]
            kept = [r for r in mine if r["kept"]]
            label = f"seed {seed}" + (f" (kept {kept[0]['epoch']}: {kept[0]['holdout_box_error']:.3f})" if kept else "")
            ax.plot([r["epoch"] for r in mine], [r["holdout_box_error"] for r in mine], marker="o", ms=3,
                    label=label)
            for r in kept:
                ax.plot(r["epoch"], r["holdout_box_error"], "k*", ms=10, zorder=5)
        ax.set_title(name)
        ax.set_xlabel("epoch")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
    axes[0, 0].set_ylabel("held-out box error")
    fig.suptitle("F-PointNet held-out learning curves (* = kept epoch)", fontsize=10)
    fig.tight_layout()
    return save_figure(fig, png_path)


__all__ = ["write_figures", "write_ap_figure", "write_holdout_curves"]
