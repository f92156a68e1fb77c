"""F-PointNet inference: frustums -> boxes in camera coordinates -> KITTI result labels (16 columns).

Each frustum gives one box: arg-max heading bin and size cluster with their residuals, decoded from the frustum
frame back to rect (:func:`detection.boxes.decode_boxes`). Its score is

    score = p_2d * p_mask * p_heading * p_size

with p_2d the 2D detector's score, p_mask the mean object probability of the points the network masked, and
p_heading, p_size the softmax probabilities of the chosen bin and cluster (F-PointNet ranks by the sum of the logs
of the last three; the product keeps the ranking and stays in [0, 1]). A frustum with no masked point scores 0.
The 2D box of a result line is the detection box; alpha follows from the box and its location
(:func:`pipeline.kitti.geometry.observation_angle`); truncation and occlusion are written as -1.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Iterable, Optional

import numpy as np
import torch

from detection.boxes import DETECT_CLASSES, decode_boxes, one_hot
from detection.frustum import FrustumSet
from detection.model import FPointNetV1, decode_output
from pipeline.kitti.files import Labels
from pipeline.kitti.geometry import observation_angle


@dataclass(frozen=True)
class Detections3D:
    """F boxes predicted from F frustums (rect frame, KITTI conventions).

    Attributes:
        frame_ids: (F,) int64; types: (F,) names; box2d: (F, 4) [px]; dimensions: (F, 3) h, w, l [m];
        location: (F, 3) bottom centre [m]; rotation_y: (F,) [rad]; score: (F,) in [0, 1];
        mask_prob, heading_prob, size_prob: (F,) the confidences in the score; n_masked: (F,) masked points.
    """

    frame_ids: np.ndarray
    types: np.ndarray
    box2d: np.ndarray
    dimensions: np.ndarray
    location: np.ndarray
    rotation_y: np.ndarray
    score: np.ndarray
    mask_prob: np.ndarray
    heading_prob: np.ndarray
    size_prob: np.ndarray
    n_masked: np.ndarray

    def __len__(self) -> int:
        return int(self.frame_ids.shape[0])


@torch.no_grad()
def predict(model: FPointNetV1, frustums: FrustumSet, batch_size: int = 32, device: str | torch.device = "cpu",
            classes: tuple[str, ...] = DETECT_CLASSES, seed: int = 0) -> Detections3D:
    """Run the model (eval mode) over every frustum; boxes back in rect. ``seed`` fixes the object-point draw."""
    if frustums.n_points != model.n_points:
        raise ValueError(f"frustums hold {frustums.n_points} points, the model was built for {model.n_points}")
    model = model.to(device).eval()
    pts_all = frustums.points_frustum()
    oh_all = one_hot(list(frustums.types), classes)
    gen = torch.Generator(device=device).manual_seed(seed)
    parts = []
    for s in range(0, len(frustums), batch_size):
        out = model(torch.from_numpy(pts_all[s:s + batch_size]).to(device),
                    torch.from_numpy(oh_all[s:s + batch_size]).to(device), generator=gen)
        pred = decode_output(out, model.mean_sizes.cpu().numpy())
        parts.append((pred, out.mask.sum(dim=1).cpu().numpy()))
    f = len(frustums)
    if f == 0:
        z = np.zeros(0)
        return Detections3D(frustums.frame_ids, frustums.types, frustums.box2d, np.zeros((0, 3)), np.zeros((0, 3)),
                            z, z, z, z, z, np.zeros(0, np.int64))
    cat = {k: np.concatenate([getattr(p, k) for p, _ in parts]) for k in
           ("center", "heading", "size_lwh", "mask_prob", "heading_prob", "size_prob")}
    n_masked = np.concatenate([m for _, m in parts]).astype(np.int64)
    dims, loc, ry = decode_boxes(cat["center"], cat["heading"], cat["size_lwh"], frustums.rot_angle)
    score = frustums.scores * cat["mask_prob"] * cat["heading_prob"] * cat["size_prob"]
    score = np.where(n_masked > 0, score, 0.0)
    return Detections3D(frustums.frame_ids.copy(), frustums.types.copy(), frustums.box2d.copy(), dims, loc, ry,
                        score.astype(np.float64), cat["mask_prob"], cat["heading_prob"].astype(np.float64),
                        cat["size_prob"].astype(np.float64), n_masked)


def labels_by_frame(dets: Detections3D, frame_ids: Optional[Iterable[int]] = None) -> dict[int, Labels]:
    """KITTI result labels (with scores) per frame; frames in ``frame_ids`` without a detection get empty labels."""
    frames = sorted(set(int(v) for v in dets.frame_ids) | set(int(v) for v in (frame_ids or [])))
    out: dict[int, Labels] = {}
    for fid in frames:
        sel = np.nonzero(dets.frame_ids == fid)[0]
        if sel.size == 0:
            out[fid] = Labels.empty(with_score=True)
            continue
        loc, ry = dets.location[sel], dets.rotation_y[sel]
        out[fid] = Labels(
            type=dets.types[sel].astype("<U16"), truncated=np.full(sel.size, -1.0),
            occluded=np.full(sel.size, -1, np.int64), alpha=observation_angle(loc, ry), bbox=dets.box2d[sel],
            dimensions=dets.dimensions[sel], location=loc, rotation_y=ry, score=dets.score[sel],
        )
    return out
