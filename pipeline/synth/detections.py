"""SIMULATED 2D detector output in F-PointNet's ``rgb_detection_val.txt`` format.

No detector is run: the boxes are the ground-truth 2D boxes of the synthetic world, perturbed the way a
real 2D detector errs, so that the F-PointNet stage can be exercised with detector-like input:

- **misses**: the chance of a miss grows with occlusion, truncation and small height;
- **jitter**: every box edge moves by Gaussian noise proportional to the box size;
- **scores**: high for easy objects, lower for hard ones; false positives get low scores;
- **confusion**: vans are reported as cars (the detector knows Pedestrian / Car / Cyclist only), now and
  then a cyclist as a pedestrian; far or tiny objects (DontCare regions) are sometimes detected too;
- **false positives**: a Poisson number per frame, boxes of plausible size near the horizon.

Detections of the real samples look alike (``kitti-samples/object/rgb_detections``): many boxes per frame,
scores down to about 0.01.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Optional, Sequence

import numpy as np


@dataclass(frozen=True)
class DetectorModel:
    """Error rates of the simulated detector."""

    miss_easy: float = 0.03
    miss_hard: float = 0.45
    jitter: float = 0.05
    false_positives_per_frame: float = 1.2
    van_as_car: float = 0.6
    cyclist_as_pedestrian: float = 0.05
    dontcare_detected: float = 0.3


@dataclass(frozen=True)
class GtObject:
    """A ground-truth object for the simulator: class, 2D box (x1, y1, x2, y2), occlusion, truncation."""

    kind: str
    bbox: np.ndarray
    occluded: int
    truncated: float
    dontcare: bool = False


def _difficulty(o: GtObject) -> float:
    """0 (easy) .. 1 (hard) from box height, occlusion and truncation."""
    h = o.bbox[3] - o.bbox[1]
    small = np.clip((60.0 - h) / 45.0, 0.0, 1.0)
    return float(np.clip(0.45 * small + 0.3 * o.occluded / 2 + 0.5 * o.truncated, 0.0, 1.0))


def _jitter(box: np.ndarray, rng: np.random.Generator, frac: float, W: int, H: int) -> Optional[np.ndarray]:
    w, h = box[2] - box[0], box[3] - box[1]
    b = box + rng.normal(0.0, frac, 4) * np.array([w, h, w, h])
    b = np.clip(b, [0, 0, 0, 0], [W - 1, H - 1, W - 1, H - 1])
    if b[2] - b[0] < 2 or b[3] - b[1] < 2:
        return None
    return np.round(b, 2)


def simulate_detections(objects: Sequence[GtObject], image_shape: tuple[int, int], rng: np.random.Generator,
                        model: DetectorModel = DetectorModel()) -> list[tuple[str, float, np.ndarray]]:
    """Simulated detections (class, score, box (4,)) of one frame, given its ground-truth objects."""
    H, W = image_shape
    out: list[tuple[str, float, np.ndarray]] = []
    for o in objects:
        kind = o.kind
        if kind == "Van":
            if rng.random() >= model.van_as_car:
                continue
            kind = "Car"
        elif kind == "Cyclist" and rng.random() < model.cyclist_as_pedestrian:
            kind = "Pedestrian"
        if kind not in ("Car", "Pedestrian", "Cyclist"):
            continue
        if o.dontcare:
            if rng.random() >= model.dontcare_detected:
                continue
            diff = 1.0
        else:
            diff = _difficulty(o)
            if rng.random() < model.miss_easy + (model.miss_hard - model.miss_easy) * diff:
                continue
        box = _jitter(o.bbox, rng, model.jitter * (1 + diff), W, H)
        if box is None:
            continue
        score = float(np.clip(rng.beta(9 - 6 * diff, 1 + 3 * diff), 0.01, 0.9999))
        out.append((kind, round(score, 6), box))
    for _ in range(rng.poisson(model.false_positives_per_frame)):
        kind = str(rng.choice(["Car", "Pedestrian", "Cyclist"], p=[0.6, 0.3, 0.1]))
        h = float(rng.uniform(15, 90))
        w = h * (rng.uniform(1.0, 2.2) if kind == "Car" else rng.uniform(0.35, 0.7))
        cx = rng.uniform(w / 2, W - 1 - w / 2)
        bottom = float(np.clip(0.47 * H + h * rng.uniform(0.3, 1.0), h, H - 1))
        box = np.round(np.array([cx - w / 2, bottom - h, cx + w / 2, bottom]), 2)
        out.append((kind, round(float(np.clip(rng.beta(1.5, 6), 0.01, 0.99)), 6), box))
    return out
