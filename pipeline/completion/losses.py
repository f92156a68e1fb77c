"""DenseLiDAR's training loss (paper eq. 1-5): L = L_depth + lambda * (L_grad + L_SSIM).

- L_depth: mean over pixels with ground truth (GT > 0) of (GT - prediction)^2 [m^2], pooled over the batch;
  the prediction is pseudo + residual in the residual configuration.
- L_grad: mean |d/dx| + mean |d/dy| of (prediction - pseudo GT), forward differences [m / px]; a pair of
  neighbours counts where the pseudo GT has a value at both.
- L_SSIM: (1 - SSIM(prediction, pseudo GT)) / 2, SSIM with an 11x11 Gaussian window (sigma 1.5),
  C1 = (0.01 L)^2, C2 = (0.03 L)^2 for a dynamic range L [m] (``data_range_m``, 1 m by default), averaged over
  pixels where the pseudo GT has a value. Its moments are taken in float64 around each map's mean: with
  depths of tens of metres, E[x^2] - E[x]^2 in float32 loses about 1e-4 m^2, as much as C2.

Every term is computed in float32 or above with autocast off. Tensors are (B, 1, H, W) in metres.
"""

from __future__ import annotations

import math
from typing import NamedTuple, Optional

import torch
from torch.nn import functional as F

SSIM_WINDOW = 11
SSIM_SIGMA = 1.5


class LossTerms(NamedTuple):
    """The total loss (to back-propagate) and its terms (for logging; the structural ones are detached when
    they are not part of the total)."""

    total: torch.Tensor
    depth: torch.Tensor
    grad: torch.Tensor
    ssim: torch.Tensor


def _check(name: str, t: torch.Tensor, like: Optional[torch.Tensor] = None) -> None:
    if t.ndim != 4 or t.shape[1] != 1:
        raise ValueError(f"{name} must be (B, 1, H, W), got {tuple(t.shape)}")
    if like is not None and t.shape != like.shape:
        raise ValueError(f"{name} must have the prediction's shape {tuple(like.shape)}, got {tuple(t.shape)}")


def _no_autocast(t: torch.Tensor):
    return torch.autocast(device_type=t.device.type, enabled=False)


def depth_loss(pred: torch.Tensor, gt: torch.Tensor, l1_weight_m: float = 0.0) -> torch.Tensor:
    """Mean squared error [m^2] over the pixels where ``gt`` > 0 (0 when the batch has none), plus
    ``l1_weight_m`` [m] times their mean absolute error [m] (0: the paper's L2 loss alone)."""
    _check("pred", pred)
    _check("gt", gt, pred)
    with _no_autocast(pred):
        valid = gt > 0
        diff = torch.where(valid, gt.float() - pred.float(), torch.zeros((), device=pred.device))
        n = valid.sum().clamp(min=1)
        mse = diff.square().sum() / n
        return mse + l1_weight_m * diff.abs().sum() / n if l1_weight_m else mse


def gradient_loss(pred: torch.Tensor, pseudo_gt: torch.Tensor) -> torch.Tensor:
    """mean |d/dx (pred - pseudo_gt)| + mean |d/dy (pred - pseudo_gt)| over neighbour pairs where the pseudo
    GT has a value at both pixels; 0 for a constant offset."""
    _check("pred", pred)
    _check("pseudo_gt", pseudo_gt, pred)
    with _no_autocast(pred):
        e = pred.float() - pseudo_gt.float()
        v = pseudo_gt > 0
        total = pred.new_zeros((), dtype=torch.float32)
        for dim in (3, 2):
            n = e.shape[dim]
            if n < 2:
                continue
            de = (e.narrow(dim, 1, n - 1) - e.narrow(dim, 0, n - 1)).abs()
            vv = v.narrow(dim, 1, n - 1) & v.narrow(dim, 0, n - 1)
            total = total + torch.where(vv, de, torch.zeros((), device=de.device)).sum() / vv.sum().clamp(min=1)
        return total


def gaussian_window(size: int = SSIM_WINDOW, sigma: float = SSIM_SIGMA) -> torch.Tensor:
    """Normalised 1-D Gaussian (size,) float64."""
    x = torch.arange(size, dtype=torch.float64) - (size - 1) / 2
    g = torch.exp(-(x ** 2) / (2 * sigma ** 2))
    return g / g.sum()


def ssim_map(x: torch.Tensor, y: torch.Tensor, data_range_m: float = 1.0,
             window: int = SSIM_WINDOW, sigma: float = SSIM_SIGMA) -> torch.Tensor:
    """Per-pixel SSIM (B, 1, H, W) float64 of two depth maps (B, 1, H, W) [m]; Gaussian window, reflect padding."""
    _check("x", x)
    _check("y", y, x)
    if not (math.isfinite(data_range_m) and data_range_m > 0):
        raise ValueError(f"data_range_m must be > 0, got {data_range_m}")
    if min(x.shape[2], x.shape[3]) <= window // 2:
        raise ValueError(f"SSIM needs maps larger than {window // 2} px, got {tuple(x.shape[2:])}")
    with _no_autocast(x):
        x64, y64 = x.double(), y.double()
        # moments around each map pair's mean (a constant per image) keep the variances exact enough
        c = y64.detach().mean(dim=(2, 3), keepdim=True)
        xs, ys = x64 - c, y64 - c
        g = gaussian_window(window, sigma).to(x.device)
        gx, gy = g.view(1, 1, 1, -1), g.view(1, 1, -1, 1)
        p = window // 2

        def blur(t: torch.Tensor) -> torch.Tensor:
            t = F.pad(t, (p, p, p, p), mode="reflect")
            return F.conv2d(F.conv2d(t, gx), gy)

        mx, my = blur(xs), blur(ys)
        vx = blur(xs * xs) - mx * mx
        vy = blur(ys * ys) - my * my
        cxy = blur(xs * ys) - mx * my
        c1, c2 = (0.01 * data_range_m) ** 2, (0.03 * data_range_m) ** 2
        mux, muy = mx + c, my + c  # the luminance term uses the absolute means
        return ((2 * mux * muy + c1) * (2 * cxy + c2)) / ((mux * mux + muy * muy + c1) * (vx + vy + c2))


def ssim(x: torch.Tensor, y: torch.Tensor, valid: Optional[torch.Tensor] = None, data_range_m: float = 1.0) -> torch.Tensor:
    """Mean SSIM (float32 scalar) of two depth maps, over ``valid`` pixels (all when None)."""
    m = ssim_map(x, y, data_range_m)
    if valid is None:
        return m.mean().float()
    return (torch.where(valid, m, torch.zeros((), dtype=m.dtype, device=m.device)).sum()
            / valid.sum().clamp(min=1)).float()


def ssim_loss(pred: torch.Tensor, pseudo_gt: torch.Tensor, data_range_m: float = 1.0) -> torch.Tensor:
    """(1 - SSIM(pred, pseudo_gt)) / 2, SSIM averaged where the pseudo GT has a value."""
    return (1.0 - ssim(pred, pseudo_gt, pseudo_gt > 0, data_range_m)) / 2


def structural_loss(pred: torch.Tensor, pseudo_gt: torch.Tensor, data_range_m: float = 1.0) -> torch.Tensor:
    """L_grad + L_SSIM against the pseudo GT."""
    return gradient_loss(pred, pseudo_gt) + ssim_loss(pred, pseudo_gt, data_range_m)


def total_loss(pred: torch.Tensor, gt: torch.Tensor, pseudo_gt: Optional[torch.Tensor] = None,
               lam: float = 1.0, structural: bool = True, data_range_m: float = 1.0,
               l1_weight_m: float = 0.0) -> LossTerms:
    """L_depth + lam * (L_grad + L_SSIM), or L_depth alone with ``structural=False``.

    Args:
        pred: predicted depth (B, 1, H, W) [m] (pseudo + residual for the residual unit).
        gt: sparse ground truth (B, 1, H, W) [m], 0 = no value.
        pseudo_gt: pseudo GT (B, 1, H, W) [m]; needed for the structural terms (logged when given).
        lam: weight lambda of the structural loss (the paper: 1).
        structural: include the structural loss in the total (the ablation switch).
        l1_weight_m: weight [m] of an L1 term added to L_depth (:func:`depth_loss`; 0 = the paper's).
    """
    if not (math.isfinite(lam) and lam >= 0):
        raise ValueError(f"lambda must be a finite value >= 0, got {lam}")
    if not (math.isfinite(l1_weight_m) and l1_weight_m >= 0):
        raise ValueError(f"l1_weight_m must be a finite value >= 0, got {l1_weight_m}")
    ld = depth_loss(pred, gt, l1_weight_m)
    zero = ld.new_zeros(())
    if pseudo_gt is None:
        if structural:
            raise ValueError("the structural loss needs the pseudo GT, got None")
        return LossTerms(ld, ld, zero, zero)
    if structural:
        lg, ls = gradient_loss(pred, pseudo_gt), ssim_loss(pred, pseudo_gt, data_range_m)
        return LossTerms(ld + lam * (lg + ls), ld, lg, ls)
    with torch.no_grad():
        lg, ls = gradient_loss(pred, pseudo_gt), ssim_loss(pred, pseudo_gt, data_range_m)
    return LossTerms(ld, ld, lg, ls)
