"""``figure.png`` next to the data: one frame's RGB, sparse depth, dense truth and its penetration pixels.

The figure is made from the written files (read back with the KITTI readers), so it shows what a user gets:
panel 1 the camera image, 2 the projected scan (``velodyne_raw``), 3 the dense ray-cast depth, 4 the image with
the sparse pixels that lie more than 1 m behind the dense truth (LiDAR points seen through nearer objects,
because the LiDAR sits above and behind the camera) marked red, and the semi-dense ground truth's pixels
faintly green.
"""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from pipeline.fsutil import atomic_path
from pipeline.kitti.files import read_depth_png, read_image
from pipeline.synth.presets import drive_name

FIGURE = "figure.png"


def depth_colour(depth_m: np.ndarray, max_m: float = 80.0) -> np.ndarray:
    """(H, W, 3) uint8 RGB: inverse depth through the turbo colour map (near red, far blue), black where 0."""
    valid = depth_m > 0
    inv = np.zeros_like(depth_m)
    inv[valid] = np.clip(2.0 / np.maximum(depth_m[valid], 2.0), 1.0 / max_m, 1.0)
    q = (255 * (inv - 1.0 / max_m) / (1.0 - 1.0 / max_m)).astype(np.uint8)
    rgb = cv2.applyColorMap(q, cv2.COLORMAP_TURBO)[:, :, ::-1].copy()
    rgb[~valid] = 0
    return rgb


def compose(rgb: np.ndarray, sparse_m: np.ndarray, dense_m: np.ndarray, gt_m: np.ndarray,
            margin_m: float = 1.0) -> np.ndarray:
    """The four panels stacked (4H + titles, W, 3) uint8 RGB."""
    H, W = dense_m.shape
    sp = depth_colour(cv2.dilate(sparse_m, np.ones((3, 3), np.uint8)))
    pen = (sparse_m > 0) & (dense_m > 0) & (sparse_m - dense_m > margin_m)
    marked = (rgb.astype(np.float32) * 0.55).astype(np.uint8)
    marked[gt_m > 0] = (0.6 * marked[gt_m > 0] + 0.4 * np.array([0, 200, 0])).astype(np.uint8)
    big = cv2.dilate(pen.astype(np.uint8), np.ones((3, 3), np.uint8)) > 0
    marked[big] = (255, 30, 30)
    share = pen.sum() / max(((sparse_m > 0) & (dense_m > 0)).sum(), 1)
    panels = [(rgb, "RGB (image_02)"),
              (sp, f"sparse LiDAR depth (velodyne_raw), {100 * (sparse_m > 0).mean():.2f} % of pixels"),
              (depth_colour(dense_m), "dense ray-cast depth (proj_depth/dense)"),
              (marked, f"red: sparse pixels > {margin_m:g} m behind the dense truth ({100 * share:.2f} % of sparse); "
                       f"green: semi-dense groundtruth ({100 * (gt_m > 0).mean():.1f} %)")]
    rows = []
    for img, title in panels:
        bar = np.full((28, W, 3), 255, np.uint8)
        cv2.putText(bar, title, (8, 20), cv2.FONT_HERSHEY_SIMPLEX, 0.6, (0, 0, 0), 1, cv2.LINE_AA)
        rows += [bar, img]
    return np.vstack(rows)


def write_figure(root: Path, oid: str, drive: int, frame: int, split: str) -> Path:
    """Write ``root/figure.png`` for depth-completion frame ``frame`` of drive ``drive`` (object frame ``oid``)."""
    d = Path(root) / "depth_completion" / split / drive_name(drive)
    name = f"{frame:010d}.png"
    rgb = read_image(d / "image_02" / "data" / name)
    sparse = read_depth_png(d / "proj_depth" / "velodyne_raw" / "image_02" / name)
    dense = read_depth_png(d / "proj_depth" / "dense" / "image_02" / name)
    gt = read_depth_png(d / "proj_depth" / "groundtruth" / "image_02" / name)
    img = compose(rgb, sparse, dense, gt)
    out = Path(root) / FIGURE
    with atomic_path(out) as tmp:
        cv2.imwrite(str(tmp), img[:, :, ::-1])
    return out
