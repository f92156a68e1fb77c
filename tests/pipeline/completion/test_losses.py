"""DenseLiDAR's loss terms on hand-made maps."""

from __future__ import annotations

import math

import pytest
import torch
from torch.nn import functional as F

from pipeline.completion.losses import (
    depth_loss,
    gaussian_window,
    gradient_loss,
    ssim,
    ssim_loss,
    ssim_map,
    total_loss,
)


def smooth_depth(seed: int = 0, shape=(2, 1, 32, 48), base: float = 40.0) -> torch.Tensor:
    g = torch.Generator().manual_seed(seed)
    low = torch.rand(shape[0], 1, 4, 6, generator=g, dtype=torch.float64)
    return (base + 20 * F.interpolate(low, size=shape[2:], mode="bilinear", align_corners=False)).float()


def test_ssim_of_identical_maps_is_one():
    d = smooth_depth()
    assert ssim(d, d).item() == pytest.approx(1.0, abs=1e-6)
    assert ssim_loss(d, d).item() == pytest.approx(0.0, abs=1e-6)
    assert ssim(d, d + 0.5 * torch.rand_like(d)).item() < 0.99


def test_ssim_of_constant_maps_is_the_luminance_term():
    # sigma = 0 for both: SSIM = (2ab + C1) / (a^2 + b^2 + C1) with C1 = 0.01^2 (L = 1 m)
    a, b = 10.0, 11.0
    x, y = torch.full((1, 1, 16, 16), a), torch.full((1, 1, 16, 16), b)
    expected = (2 * a * b + 1e-4) / (a * a + b * b + 1e-4)
    assert ssim(x, y).item() == pytest.approx(expected, rel=1e-6)
    # L = 10 m: C1 = 0.1^2
    assert ssim(x, y, data_range_m=10.0).item() == pytest.approx((220 + 1e-2) / (221 + 1e-2), rel=1e-6)


def test_ssim_matches_a_plain_float64_computation():
    x, y = smooth_depth(1), smooth_depth(2)
    x = x + 0.3 * torch.rand_like(x)
    g = gaussian_window().view(1, 1, 1, -1)
    win = g * g.transpose(2, 3)  # 11x11 Gaussian, sigma 1.5

    def blur(t):
        return F.conv2d(F.pad(t, (5, 5, 5, 5), mode="reflect"), win)

    X, Y = x.double(), y.double()
    mx, my = blur(X), blur(Y)
    vx, vy, cxy = blur(X * X) - mx ** 2, blur(Y * Y) - my ** 2, blur(X * Y) - mx * my
    c1, c2 = 1e-4, 9e-4
    ref = (2 * mx * my + c1) * (2 * cxy + c2) / ((mx ** 2 + my ** 2 + c1) * (vx + vy + c2))
    torch.testing.assert_close(ssim_map(x, y), ref, rtol=0, atol=1e-7)
    assert abs(gaussian_window().sum().item() - 1) < 1e-12
    w = gaussian_window()
    assert w[6].item() / w[5].item() == pytest.approx(math.exp(-1 / (2 * 1.5 ** 2)))


def test_constant_offset_has_zero_gradient_loss():
    d = smooth_depth()
    assert gradient_loss(d + 3.25, d).item() == 0.0


def test_gradient_loss_of_a_ramp_and_its_mask():
    pseudo = torch.full((1, 1, 4, 5), 20.0)
    ramp = torch.arange(5, dtype=torch.float32).view(1, 1, 1, 5) * 0.5
    assert gradient_loss(pseudo + ramp, pseudo).item() == pytest.approx(0.5)  # 0.5 m/px in x, 0 in y
    # a pixel without pseudo GT drops the pairs it belongs to; a 2 m spike there is not seen
    pseudo[0, 0, 1, 2] = 0.0
    pred = pseudo + ramp
    pred[0, 0, 1, 2] += 2.0
    assert gradient_loss(pred, pseudo).item() == pytest.approx(0.5)


def test_depth_loss_counts_gt_pixels_only():
    gt = torch.tensor([0.0, 2.0, 3.0]).view(1, 1, 1, 3)
    pred = torch.tensor([5.0, 1.0, 1.0]).view(1, 1, 1, 3)
    assert depth_loss(pred, gt).item() == pytest.approx((1 + 4) / 2)
    assert depth_loss(pred, torch.zeros_like(gt)).item() == 0.0
    # with an L1 term of weight 0.5 m: (1 + 4) / 2 + 0.5 * (1 + 2) / 2 m^2, on the GT pixels only
    assert depth_loss(pred, gt, 0.5).item() == pytest.approx(2.5 + 0.75)
    terms = total_loss(pred, gt, structural=False, l1_weight_m=0.5)
    assert terms.total.item() == pytest.approx(3.25) and terms.depth.item() == pytest.approx(3.25)
    with pytest.raises(ValueError, match="l1_weight_m"):
        total_loss(pred, gt, structural=False, l1_weight_m=-1.0)


def test_total_loss_combines_the_terms_and_backpropagates():
    gt_dense = smooth_depth(3)
    gt = torch.where(torch.rand_like(gt_dense) < 0.2, gt_dense, torch.zeros_like(gt_dense))
    pred = (gt_dense + 0.2 * torch.randn_like(gt_dense)).requires_grad_()
    terms = total_loss(pred, gt, gt_dense, lam=2.0)
    assert terms.total.item() == pytest.approx((terms.depth + 2.0 * (terms.grad + terms.ssim)).item(), rel=1e-6)
    assert terms.grad.item() > 0 and terms.ssim.item() > 0
    terms.total.backward()
    assert pred.grad is not None and torch.isfinite(pred.grad).all() and pred.grad.abs().sum() > 0
    off = total_loss(pred, gt, gt_dense, structural=False)
    assert off.total.item() == pytest.approx(off.depth.item())
    assert off.grad.item() == pytest.approx(terms.grad.item())  # still logged
    assert total_loss(pred, gt, None, structural=False).total.item() == pytest.approx(off.depth.item())


def test_losses_stay_float32_under_bf16_autocast():
    d = smooth_depth()
    pred = d + 0.1
    ref = total_loss(pred, d, d)
    with torch.autocast("cpu", dtype=torch.bfloat16):
        got = total_loss(pred, d, d)
    assert got.total.dtype == torch.float32
    assert got.total.item() == pytest.approx(ref.total.item(), rel=1e-6)


def test_bad_inputs():
    d = smooth_depth()
    with pytest.raises(ValueError, match=r"\(B, 1, H, W\)"):
        depth_loss(d[:, 0], d[:, 0])
    with pytest.raises(ValueError, match="shape"):
        gradient_loss(d, d[:, :, :16])
    with pytest.raises(ValueError, match="pseudo GT"):
        total_loss(d, d, None)
    with pytest.raises(ValueError, match="lambda"):
        total_loss(d, d, d, lam=-1.0)
