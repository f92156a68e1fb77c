"""F-PointNet v1 (Qi et al., CVPR 2018) in torch: instance segmentation, T-Net, amodal box estimation.

Input: frustum points (B, N, C) in the frustum frame (x, y, z [m], intensity; C = 4) and the class one-hot
(B, K), K = 3 for Car / Pedestrian / Cyclist. Layers (widths at ``width`` 1.0; every hidden width is scaled by
``width`` and rounded; every shared MLP / FC layer but the last of each head is Conv1d / Linear with bias,
then BatchNorm, then ReLU):

- segmentation PointNet: 64, 64, 64 (point feature), 128, 1024, max-pool, concat one-hot; per point
  [64 + 1024 + K] -> 512, 256, 128, 128, dropout 0.5, -> 2 logits (background, object);
- masking: points with object logit > background logit; their xyz centroid is subtracted, and M points
  (``n_object_points``, 512) are drawn from them (without replacement when there are M or more, else all once
  plus repeats; a frustum with no masked point draws from all its points);
- T-Net: 128, 128, 256, max-pool, concat one-hot, FC 256, 128 -> 3 (centre residual);
- box PointNet on the points minus that residual: 128, 128, 256, 512, max-pool, concat one-hot, FC 512, 256 ->
  ``3 + 2 NH + 4 NS`` = centre (3), heading scores (NH), heading residuals normalised by pi/NH (NH), size scores
  (NS), size residuals normalised by the cluster mean size (NS x 3); NH = 12, NS = 8 (see :func:`output_layout`).

The box centre is the box net's 3 outputs plus the stage-1 centre (mask centroid + T-Net residual).

Computation: the shared MLPs keep their ``Conv1d`` parameters (the checkpoint layout) but run as matrix
products on point rows, (B * N, C), with BatchNorm over the rows: the same arithmetic as a 1x1 convolution over
(B, C, N) without transposes. The first layer of the segmentation head applies its weight to the point
feature and to the (per frustum) global feature + one-hot separately and adds them, instead of concatenating
the global feature to every point: the same result with 17 times fewer multiplications in that layer.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Optional

import numpy as np
import torch
from torch import nn
from torch.nn import functional as F

from detection.boxes import MEAN_SIZE_LWH, NUM_HEADING_BIN
from pipeline.errors import DataError


def output_layout(num_heading_bins: int = NUM_HEADING_BIN, num_size_clusters: int = MEAN_SIZE_LWH.shape[0]
                  ) -> dict[str, slice]:
    """Slices of the box net's output vector: center, heading_scores, heading_residuals, size_scores,
    size_residuals (the last one NS x 3 values, cluster-major)."""
    nh, ns = num_heading_bins, num_size_clusters
    return {
        "center": slice(0, 3),
        "heading_scores": slice(3, 3 + nh),
        "heading_residuals": slice(3 + nh, 3 + 2 * nh),
        "size_scores": slice(3 + 2 * nh, 3 + 2 * nh + ns),
        "size_residuals": slice(3 + 2 * nh + ns, 3 + 2 * nh + 4 * ns),
    }


@dataclass
class FPointNetOutput:
    """What one forward pass gives (B frustums, N points, M object points, NH bins, NS clusters; frustum frame, m).

    Attributes:
        mask_logits: (B, N, 2) background / object logits.
        mask: (B, N) bool, object logit > background logit.
        mask_center: (B, 3) centroid of the masked points (0 when none).
        stage1_center: (B, 3) mask centroid + T-Net residual.
        center: (B, 3) box centre = stage1_center + box-net centre output.
        heading_scores: (B, NH); heading_residuals_normalized (B, NH) in units of pi/NH;
        heading_residuals: (B, NH) [rad].
        size_scores: (B, NS); size_residuals_normalized (B, NS, 3) in units of the cluster mean;
        size_residuals: (B, NS, 3) [m].
        box_output: (B, 3 + 2 NH + 4 NS) raw box-net output.
    """

    mask_logits: torch.Tensor
    mask: torch.Tensor
    mask_center: torch.Tensor
    stage1_center: torch.Tensor
    center: torch.Tensor
    heading_scores: torch.Tensor
    heading_residuals_normalized: torch.Tensor
    heading_residuals: torch.Tensor
    size_scores: torch.Tensor
    size_residuals_normalized: torch.Tensor
    size_residuals: torch.Tensor
    box_output: torch.Tensor


def _conv(cin: int, cout: int) -> nn.Sequential:
    return nn.Sequential(nn.Conv1d(cin, cout, 1), nn.BatchNorm1d(cout), nn.ReLU(inplace=True))


def _fc(cin: int, cout: int) -> nn.Sequential:
    return nn.Sequential(nn.Linear(cin, cout), nn.BatchNorm1d(cout), nn.ReLU(inplace=True))


def _point_layer(layer: nn.Sequential, rows: torch.Tensor, add: Optional[torch.Tensor] = None) -> torch.Tensor:
    """One shared-MLP layer (Conv1d 1x1 [-BN-ReLU]) on point rows (R, C_in) -> (R, C_out)."""
    conv = layer[0] if isinstance(layer, nn.Sequential) else layer
    y = F.linear(rows, conv.weight[:, :, 0], conv.bias)
    if add is not None:
        y = y + add
    if isinstance(layer, nn.Sequential):
        y = F.relu(layer[1](y), inplace=True)
    return y


def _point_mlp(layers: nn.Sequential, rows: torch.Tensor) -> torch.Tensor:
    """A shared MLP (Conv1d layers, dropout passed through as a module) on point rows (R, C)."""
    for layer in layers:
        rows = layer(rows) if isinstance(layer, nn.Dropout) else _point_layer(layer, rows)
    return rows


def gather_object_points(points: torch.Tensor, mask: torch.Tensor, m: int,
                         generator: Optional[torch.Generator] = None) -> torch.Tensor:
    """Draw ``m`` points (B, m, C) per frustum from the masked ones (B, N, C), (B, N) bool.

    At least ``m`` masked: ``m`` distinct ones at random; fewer: each once, then random repeats of them;
    none: drawn from all N points the same way.
    """
    b, n, _ = points.shape
    keys = torch.rand(b, n, device=points.device, generator=generator)
    count = mask.sum(dim=1)
    use = torch.where((count > 0)[:, None], mask, torch.ones_like(mask))
    keys = torch.where(use, keys, keys + 2.0)  # chosen points first, in random order
    order = torch.argsort(keys, dim=1)
    avail = use.sum(dim=1, keepdim=True)  # (B, 1) >= 1
    j = torch.arange(m, device=points.device)[None, :].expand(b, m)
    rep = (torch.rand(b, m, device=points.device, generator=generator) * avail).long().clamp(max=n - 1)
    rep = torch.minimum(rep, avail - 1)
    pos = torch.where(j < avail, j, rep)
    idx = torch.gather(order, 1, pos)
    return torch.gather(points, 1, idx[..., None].expand(b, m, points.shape[2]))


class FPointNetV1(nn.Module):
    """F-PointNet v1; see the module docstring. ``width`` scales hidden widths (1.0 = the paper's model)."""

    def __init__(self, width: float = 1.0, n_points: int = 1024, n_object_points: int = 512, in_channels: int = 4,
                 n_classes: int = 3, num_heading_bins: int = NUM_HEADING_BIN,
                 mean_sizes_lwh: np.ndarray = MEAN_SIZE_LWH, dropout: float = 0.5):
        super().__init__()
        # DataError, not ValueError: a checkpoint's model_config reaches here unchecked (detection.train.load_model)
        if width <= 0 or n_points < 1 or n_object_points < 1:
            raise DataError(f"bad F-PointNet size: width {width}, n_points {n_points}, "
                            f"n_object_points {n_object_points}")

        def w(c: int) -> int:
            return max(1, int(round(c * width)))

        self.width, self.n_points, self.n_object_points = float(width), int(n_points), int(n_object_points)
        self.in_channels, self.n_classes = int(in_channels), int(n_classes)
        self.num_heading_bins = int(num_heading_bins)
        ms = np.asarray(mean_sizes_lwh, dtype=np.float32).reshape(-1, 3)
        self.num_size_clusters = int(ms.shape[0])
        self.register_buffer("mean_sizes", torch.from_numpy(ms.copy()))
        k = self.n_classes
        # instance segmentation
        self.seg_point = nn.Sequential(_conv(in_channels, w(64)), _conv(w(64), w(64)), _conv(w(64), w(64)))
        self.seg_global = nn.Sequential(_conv(w(64), w(128)), _conv(w(128), w(1024)))
        self.seg_head = nn.Sequential(
            _conv(w(64) + w(1024) + k, w(512)), _conv(w(512), w(256)), _conv(w(256), w(128)),
            _conv(w(128), w(128)), nn.Dropout(dropout), nn.Conv1d(w(128), 2, 1))
        # T-Net
        self.tnet_conv = nn.Sequential(_conv(3, w(128)), _conv(w(128), w(128)), _conv(w(128), w(256)))
        self.tnet_fc = nn.Sequential(_fc(w(256) + k, w(256)), _fc(w(256), w(128)), nn.Linear(w(128), 3))
        # amodal box estimation
        n_out = 3 + 2 * self.num_heading_bins + 4 * self.num_size_clusters
        self.box_conv = nn.Sequential(_conv(3, w(128)), _conv(w(128), w(128)), _conv(w(128), w(256)),
                                      _conv(w(256), w(512)))
        self.box_fc = nn.Sequential(_fc(w(512) + k, w(512)), _fc(w(512), w(256)), nn.Linear(w(256), n_out))

    def config(self) -> dict:
        """Constructor arguments (to rebuild the model for a checkpoint)."""
        return {"width": self.width, "n_points": self.n_points, "n_object_points": self.n_object_points,
                "in_channels": self.in_channels, "n_classes": self.n_classes,
                "num_heading_bins": self.num_heading_bins}

    def forward(self, points: torch.Tensor, one_hot: torch.Tensor,
                generator: Optional[torch.Generator] = None) -> FPointNetOutput:
        """points (B, N, C) frustum frame, one_hot (B, K) -> :class:`FPointNetOutput`."""
        if points.ndim != 3 or points.shape[2] != self.in_channels:
            raise ValueError(f"points must be (B, N, {self.in_channels}), got {tuple(points.shape)}")
        if one_hot.shape != (points.shape[0], self.n_classes):
            raise ValueError(f"one_hot must be ({points.shape[0]}, {self.n_classes}), got {tuple(one_hot.shape)}")
        b, n, c = points.shape
        m = self.n_object_points
        point_feat = _point_mlp(self.seg_point, points.reshape(b * n, c))  # (B N, 64w)
        global_feat = _point_mlp(self.seg_global, point_feat).reshape(b, n, -1).max(dim=1).values  # (B, 1024w)
        # seg head layer 1 on concat(point, global, one-hot): the global part once per frustum, added per point
        first = self.seg_head[0][0]
        cp = point_feat.shape[1]
        g = F.linear(torch.cat([global_feat, one_hot.to(global_feat.dtype)], dim=1), first.weight[:, cp:, 0])
        h = F.linear(point_feat, first.weight[:, :cp, 0], first.bias).reshape(b, n, -1).add_(g[:, None, :])
        h = F.relu(self.seg_head[0][1](h.reshape(b * n, -1)), inplace=True)
        mask_logits = _point_mlp(self.seg_head[1:], h).reshape(b, n, 2)

        mask = mask_logits[..., 1] > mask_logits[..., 0]
        xyz = points[..., :3]
        mf = mask.to(xyz.dtype)[..., None]
        mask_center = (xyz * mf).sum(dim=1) / mf.sum(dim=1).clamp(min=1.0)
        obj = gather_object_points(xyz - mask_center[:, None, :], mask, m, generator)

        t = _point_mlp(self.tnet_conv, obj.reshape(b * m, 3)).reshape(b, m, -1).max(dim=1).values
        center_delta = self.tnet_fc(torch.cat([t, one_hot], dim=1))
        stage1_center = mask_center + center_delta
        obj = obj - center_delta[:, None, :]

        f = _point_mlp(self.box_conv, obj.reshape(b * m, 3)).reshape(b, m, -1).max(dim=1).values
        box = self.box_fc(torch.cat([f, one_hot], dim=1))
        lay = output_layout(self.num_heading_bins, self.num_size_clusters)
        h_norm = box[:, lay["heading_residuals"]]
        s_norm = box[:, lay["size_residuals"]].reshape(b, self.num_size_clusters, 3)
        return FPointNetOutput(
            mask_logits=mask_logits, mask=mask, mask_center=mask_center, stage1_center=stage1_center,
            center=box[:, lay["center"]] + stage1_center,
            heading_scores=box[:, lay["heading_scores"]], heading_residuals_normalized=h_norm,
            heading_residuals=h_norm * (np.pi / self.num_heading_bins),
            size_scores=box[:, lay["size_scores"]], size_residuals_normalized=s_norm,
            size_residuals=s_norm * self.mean_sizes[None], box_output=box,
        )


@dataclass
class BoxPrediction:
    """Decoded boxes in the frustum frame (numpy, B rows).

    Attributes:
        center: (B, 3) [m]; heading: (B,) [rad] in [0, 2 pi) plus residual; size_lwh: (B, 3) [m];
        heading_class, size_class: (B,) int64; mask_prob: (B,) mean object probability of the masked points
        (0 when none); heading_prob, size_prob: (B,) softmax probability of the chosen bin / cluster.
    """

    center: np.ndarray
    heading: np.ndarray
    size_lwh: np.ndarray
    heading_class: np.ndarray
    size_class: np.ndarray
    mask_prob: np.ndarray
    heading_prob: np.ndarray
    size_prob: np.ndarray


@torch.no_grad()
def decode_output(out: FPointNetOutput, mean_sizes_lwh: np.ndarray = MEAN_SIZE_LWH) -> BoxPrediction:
    """Arg-max heading bin and size cluster with their residuals, and the confidences F-PointNet scores with.

    ``mean_sizes_lwh`` (NS, 3) must be the model's cluster means (its ``mean_sizes`` buffer).
    """
    nh = out.heading_scores.shape[1]
    hp = torch.softmax(out.heading_scores, dim=1)
    sp = torch.softmax(out.size_scores, dim=1)
    hcls, scls = hp.argmax(dim=1), sp.argmax(dim=1)
    ar = torch.arange(hcls.shape[0], device=hcls.device)
    heading = hcls.to(out.center.dtype) * (2 * np.pi / nh) + out.heading_residuals[ar, hcls]
    ms = np.asarray(mean_sizes_lwh, dtype=np.float64).reshape(-1, 3)
    if ms.shape[0] != out.size_scores.shape[1]:
        raise ValueError(f"{ms.shape[0]} mean sizes for {out.size_scores.shape[1]} size clusters")
    size = ms[scls.cpu().numpy()] + out.size_residuals[ar, scls].cpu().numpy().astype(np.float64)
    seg_p = torch.softmax(out.mask_logits, dim=2)[..., 1]
    mf = out.mask.to(seg_p.dtype)
    mask_prob = (seg_p * mf).sum(dim=1) / mf.sum(dim=1).clamp(min=1.0)
    return BoxPrediction(
        center=out.center.cpu().numpy().astype(np.float64), heading=heading.cpu().numpy().astype(np.float64),
        size_lwh=size, heading_class=hcls.cpu().numpy(), size_class=scls.cpu().numpy(),
        mask_prob=mask_prob.cpu().numpy().astype(np.float64), heading_prob=hp[ar, hcls].cpu().numpy(),
        size_prob=sp[ar, scls].cpu().numpy(),
    )


def count_parameters(model: nn.Module) -> int:
    """Trainable parameters (BatchNorm running statistics are buffers, not counted)."""
    return sum(p.numel() for p in model.parameters() if p.requires_grad)
