"""F-PointNet v1 loss (Qi et al., CVPR 2018, section 4.3), without the original code's double-counted size residual.

    L = L_mask + w_box * (L_center + L_stage1 + L_hcls + L_scls + 20 L_hres + 20 L_sres + 10 L_corner)

- L_mask: mean softmax cross entropy of the per-point background / object logits;
- L_center: Huber (delta 2) of |centre - centre_gt|; L_stage1: Huber (delta 1) of |stage-1 centre - centre_gt|;
- L_hcls, L_scls: cross entropy of the heading bin and size cluster;
- L_hres: Huber (delta 1) of the ground-truth bin's predicted normalised residual minus the target residual / (pi/NH);
- L_sres: Huber (delta 1) of the norm of the ground-truth cluster's predicted normalised size residual minus the
  target residual / cluster mean;
- L_corner: Huber (delta 1) of the smaller of the summed corner distances between the predicted box (predicted
  centre; ground-truth bin and cluster with their predicted residuals) and the ground-truth box, or its twin
  turned by pi.

F-PointNet's ``get_box3d_corners`` adds the predicted size residual to the mean size twice
(``mean + residual + residual``) before the corner loss; here the box size is ``mean + residual``, so a prediction
equal to the ground truth has zero corner loss. Each loss is a mean over the batch.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch
import torch.nn.functional as F

from detection.boxes import BoxTargets, box_corners_torch
from detection.model import FPointNetOutput


@dataclass(frozen=True)
class LossWeights:
    """Weights and Huber deltas of the F-PointNet loss (defaults: the paper's / code's)."""

    box: float = 1.0
    corner: float = 10.0
    residual: float = 20.0
    center_delta: float = 2.0
    stage1_delta: float = 1.0
    residual_delta: float = 1.0
    corner_delta: float = 1.0


@dataclass
class Targets:
    """Training targets of B frustums as tensors (see :class:`detection.boxes.BoxTargets`).

    Attributes:
        mask_label: (B, N) int64 0/1; center: (B, 3) [m]; heading_class: (B,) int64; heading_residual: (B,) [rad];
        size_class: (B,) int64; size_residual: (B, 3) [m].
    """

    mask_label: torch.Tensor
    center: torch.Tensor
    heading_class: torch.Tensor
    heading_residual: torch.Tensor
    size_class: torch.Tensor
    size_residual: torch.Tensor

    @staticmethod
    def from_numpy(seg_label: np.ndarray, boxes: BoxTargets, device: torch.device | str = "cpu") -> "Targets":
        """Targets from seg labels (B, N) and :class:`BoxTargets` of B boxes."""
        if seg_label.shape[0] != len(boxes):
            raise ValueError(f"{seg_label.shape[0]} label rows for {len(boxes)} boxes")

        def t(a, dtype):
            return torch.as_tensor(np.asarray(a), dtype=dtype, device=device)

        return Targets(t(seg_label, torch.int64), t(boxes.center, torch.float32), t(boxes.heading_class, torch.int64),
                       t(boxes.heading_residual, torch.float32), t(boxes.size_class, torch.int64),
                       t(boxes.size_residual, torch.float32))


@dataclass
class LossTerms:
    """Every term (scalar tensors) and the weighted total."""

    mask: torch.Tensor
    center: torch.Tensor
    stage1_center: torch.Tensor
    heading_class: torch.Tensor
    heading_residual: torch.Tensor
    size_class: torch.Tensor
    size_residual: torch.Tensor
    corner: torch.Tensor
    total: torch.Tensor

    def as_floats(self) -> dict[str, float]:
        return {k: float(v.detach()) for k, v in self.__dict__.items()}


def huber(error: torch.Tensor, delta: float) -> torch.Tensor:
    """Mean Huber loss of ``error``: 0.5 e^2 for |e| <= delta, delta (|e| - delta / 2) beyond."""
    return F.huber_loss(error, torch.zeros_like(error), delta=delta, reduction="mean")


def corner_distance(center: torch.Tensor, heading: torch.Tensor, size_lwh: torch.Tensor, center_gt: torch.Tensor,
                    heading_gt: torch.Tensor, size_gt: torch.Tensor) -> torch.Tensor:
    """(B,) min over the ground-truth box and its heading + pi twin of the summed distances of the 8 corners."""
    pred = box_corners_torch(center, heading, size_lwh)
    gt = box_corners_torch(center_gt, heading_gt, size_gt)
    gt_flip = box_corners_torch(center_gt, heading_gt + np.pi, size_gt)
    d = torch.linalg.vector_norm(pred - gt, dim=2).sum(dim=1)
    d_flip = torch.linalg.vector_norm(pred - gt_flip, dim=2).sum(dim=1)
    return torch.minimum(d, d_flip)


def fpointnet_loss(out: FPointNetOutput, tg: Targets, mean_sizes_lwh: torch.Tensor,
                   weights: LossWeights = LossWeights()) -> LossTerms:
    """The F-PointNet v1 loss of a forward pass against targets; ``mean_sizes_lwh`` (NS, 3) = the model's buffer."""
    b, nh = out.heading_scores.shape
    if tg.mask_label.shape != out.mask_logits.shape[:2] or tg.center.shape != (b, 3):
        raise ValueError(f"targets (mask {tuple(tg.mask_label.shape)}, center {tuple(tg.center.shape)}) do not fit "
                         f"the output (mask {tuple(out.mask_logits.shape[:2])}, batch {b})")
    ar = torch.arange(b, device=out.center.device)
    mask = F.cross_entropy(out.mask_logits.reshape(-1, 2), tg.mask_label.reshape(-1))
    center = huber(torch.linalg.vector_norm(tg.center - out.center, dim=1), weights.center_delta)
    stage1 = huber(torch.linalg.vector_norm(tg.center - out.stage1_center, dim=1), weights.stage1_delta)

    hcls = F.cross_entropy(out.heading_scores, tg.heading_class)
    per_bin = np.pi / nh  # half a bin: the unit of the normalised residual
    h_res_pred = out.heading_residuals_normalized[ar, tg.heading_class]
    hres = huber(h_res_pred - tg.heading_residual / per_bin, weights.residual_delta)

    scls = F.cross_entropy(out.size_scores, tg.size_class)
    mean_gt = mean_sizes_lwh[tg.size_class]  # (B, 3)
    s_res_pred = out.size_residuals_normalized[ar, tg.size_class]  # (B, 3)
    sres = huber(torch.linalg.vector_norm(tg.size_residual / mean_gt - s_res_pred, dim=1), weights.residual_delta)

    bin_centre = tg.heading_class.to(out.center.dtype) * (2 * np.pi / nh)
    heading_pred = bin_centre + out.heading_residuals[ar, tg.heading_class]
    size_pred = mean_gt + out.size_residuals[ar, tg.size_class]  # mean + residual, once
    heading_gt = bin_centre + tg.heading_residual
    size_gt = mean_gt + tg.size_residual
    corner = huber(corner_distance(out.center, heading_pred, size_pred, tg.center, heading_gt, size_gt),
                   weights.corner_delta)

    box = center + stage1 + hcls + scls + weights.residual * (hres + sres) + weights.corner * corner
    total = mask + weights.box * box
    return LossTerms(mask, center, stage1, hcls, hres, scls, sres, corner, total)
