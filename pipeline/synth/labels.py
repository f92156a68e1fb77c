"""KITTI labels computed from the rendered geometry (pure functions on arrays).

For every agent in view the renderer measures: its 3D box (rectified camera-0 frame), the pixels of image_2
where it is the nearest surface (instance ids from the ray cast), the pixels it would cover alone (cast
against its own mesh only), and the scan points inside its box. From those:

- **truncation**: the share of the box outside the image (of points spread through its volume, those that
  project outside the image or lie behind the camera);
- **occlusion**: from the visible fraction of the object's own in-image pixels (0 fully visible, 1 partly,
  2 largely occluded);
- **alpha**: :func:`pipeline.kitti.geometry.observation_angle`;
- **2D box**: around the visible pixels (pixel-centre coordinates, inside [0, W-1] x [0, H-1]).

An object becomes ``DontCare`` (a 2D region only, KITTI's convention) when the annotation could not be made:
fewer than ``min_points`` LiDAR points in its box (KITTI labelled in the point cloud), a visible box lower
than ``min_height_px``, or farther than ``max_depth_m``. Objects with fewer than ``min_visible_px`` visible
pixels get no line at all.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Optional, Sequence

import numpy as np

from pipeline.errors import DataError
from pipeline.kitti.files import Labels
from pipeline.kitti.geometry import observation_angle, rect_to_image, rotation_y


@dataclass(frozen=True)
class LabelRules:
    """When an object gets a class label, a DontCare region, or nothing; occlusion-level thresholds."""

    min_points: int = 5
    min_height_px: float = 15.0
    max_depth_m: float = 80.0
    min_visible_px: int = 10
    occlusion_fractions: tuple[float, float] = (0.8, 0.4)
    """Visible fraction >= the first: level 0; >= the second: level 1; below: level 2."""


@dataclass(frozen=True)
class ObjectView:
    """What the renderer measured of one object in one frame.

    Attributes:
        kind: class name (Car, Van, Pedestrian, Cyclist).
        dimensions: (3,) h, w, l [m]; location: (3,) bottom centre, rectified frame [m]; rotation_y [rad].
        visible_px: pixels of image_2 where the object is the nearest surface.
        full_px: in-image pixels the object covers when alone in the world.
        bbox_visible: (4,) x1, y1, x2, y2 around the visible pixels, or None.
        truncation: share of the box outside the image, in [0, 1].
        n_points: scan points inside the box.
    """

    kind: str
    dimensions: np.ndarray
    location: np.ndarray
    rotation_y: float
    visible_px: int
    full_px: int
    bbox_visible: Optional[np.ndarray]
    truncation: float
    n_points: int

    @property
    def visible_fraction(self) -> float:
        return self.visible_px / self.full_px if self.full_px > 0 else 0.0


def truncation(dimensions_hwl: np.ndarray, location: np.ndarray, rot_y: float, P: np.ndarray,
               image_shape: tuple[int, int], min_depth: float = 0.1, samples: int = 9) -> float:
    """Share of the box outside the image, in [0, 1]: of ``samples``^3 points spread evenly through the box
    volume, those that project outside [0, W-1] x [0, H-1] or lie behind the camera (depth <= ``min_depth``)."""
    H, W = image_shape
    h, w, l = (float(x) for x in dimensions_hwl)
    g = (np.arange(samples) + 0.5) / samples - 0.5
    a, b, c = np.meshgrid(g * l, -(g + 0.5) * h, g * w, indexing="ij")
    local = np.stack([a.ravel(), b.ravel(), c.ravel()], axis=1)  # box frame: x along l, y up (negative), z along w
    pts = local @ rotation_y(np.array([rot_y]))[0].T + np.asarray(location, dtype=np.float64)
    uv, dep = rect_to_image(pts, P)
    front = dep > min_depth
    inside = np.zeros(len(pts), bool)
    u, v = uv[front, 0], uv[front, 1]
    inside[front] = (u >= 0) & (u <= W - 1) & (v >= 0) & (v <= H - 1)
    return float(1.0 - inside.mean())


def occlusion_level(visible_fraction: float, thresholds: tuple[float, float] = (0.8, 0.4)) -> int:
    """KITTI occlusion state from the visible fraction of the object: 0, 1 or 2."""
    if visible_fraction >= thresholds[0]:
        return 0
    if visible_fraction >= thresholds[1]:
        return 1
    return 2


def bbox_of_pixels(rows: np.ndarray, cols: np.ndarray) -> np.ndarray:
    """(4,) x1, y1, x2, y2 around pixels (pixel-centre coordinates)."""
    if len(rows) == 0:
        raise DataError("no pixels to box")
    return np.array([cols.min(), rows.min(), cols.max(), rows.max()], dtype=np.float64)


def is_dontcare(view: ObjectView, rules: LabelRules) -> bool:
    """True if ``view`` can only be a DontCare region (see the module docstring)."""
    if view.bbox_visible is None:
        return True
    height = view.bbox_visible[3] - view.bbox_visible[1] + 1
    return (view.n_points < rules.min_points or height < rules.min_height_px
            or float(view.location[2]) > rules.max_depth_m)


def build_labels(views: Sequence[ObjectView], rules: LabelRules = LabelRules()) -> tuple[Labels, list[ObjectView]]:
    """label_2 content for ``views``; also the views that got a line, in the same order."""
    rows, kept = [], []
    for v in views:
        if v.visible_px < rules.min_visible_px or v.bbox_visible is None:
            continue
        kept.append(v)
        if is_dontcare(v, rules):
            rows.append(("DontCare", -1.0, -1, -10.0, v.bbox_visible, (-1.0, -1.0, -1.0), (-1000.0,) * 3, -10.0))
        else:
            alpha = float(observation_angle(v.location[None], np.array([v.rotation_y]))[0])
            rows.append((v.kind, round(v.truncation, 2), occlusion_level(v.visible_fraction, rules.occlusion_fractions),
                         alpha, v.bbox_visible, tuple(v.dimensions), tuple(v.location), v.rotation_y))
    if not rows:
        return Labels.empty(), kept
    order = sorted(range(len(rows)), key=lambda i: rows[i][0] == "DontCare")  # KITTI lists DontCare last
    rows = [rows[i] for i in order]
    kept = [kept[i] for i in order]
    return Labels(
        type=np.array([r[0] for r in rows], dtype="<U16"),
        truncated=np.array([r[1] for r in rows], np.float64),
        occluded=np.array([r[2] for r in rows], np.int64),
        alpha=np.array([r[3] for r in rows], np.float64),
        bbox=np.array([r[4] for r in rows], np.float64).reshape(-1, 4),
        dimensions=np.array([r[5] for r in rows], np.float64).reshape(-1, 3),
        location=np.array([r[6] for r in rows], np.float64).reshape(-1, 3),
        rotation_y=np.array([r[7] for r in rows], np.float64),
    ), kept
