"""``run detection``'s bird's-eye figures: each input's points with the ground truth and the predicted boxes."""

from __future__ import annotations

from pathlib import Path
from typing import Mapping, Sequence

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


__all__ = ["write_figures"]
