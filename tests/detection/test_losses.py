"""F-PointNet loss: corner loss properties, hand-computed terms, size residual counted once."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from detection.boxes import MEAN_SIZE_LWH, encode_boxes
from detection.losses import LossWeights, Targets, corner_distance, fpointnet_loss, huber
from detection.model import FPointNetOutput, FPointNetV1

MEAN = torch.from_numpy(MEAN_SIZE_LWH).float()


@pytest.fixture
def one_thread(one_torch_thread):
    """Torch on one thread (the shared fixture)."""


def _targets(b=4, n=16, seed=0) -> Targets:
    rng = np.random.default_rng(seed)
    types = [["Car", "Pedestrian", "Cyclist", "Car"][i % 4] for i in range(b)]
    hwl = np.array([[1.5, 1.7, 4.2], [1.8, 0.6, 0.8], [1.7, 0.6, 1.8], [1.4, 1.6, 3.5]])[np.arange(b) % 4]
    loc = np.stack([rng.uniform(-5, 5, b), rng.uniform(1, 2, b), rng.uniform(10, 40, b)], axis=1)
    phi = np.pi / 2 - np.arctan2(loc[:, 2], loc[:, 0])
    boxes = encode_boxes(types, hwl, loc, rng.uniform(-np.pi, np.pi, b), phi)
    return Targets.from_numpy((rng.random((b, n)) < 0.4).astype(np.int64), boxes)


def _perfect_output(tg: Targets, mask_scale=0.0) -> FPointNetOutput:
    """An output whose box equals the targets exactly (residuals included) and whose masks are uninformative."""
    b, n = tg.mask_label.shape
    nh, ns = 12, 8
    ar = torch.arange(b)
    h_norm = torch.zeros(b, nh)
    h_norm[ar, tg.heading_class] = tg.heading_residual / (np.pi / nh)
    s_norm = torch.zeros(b, ns, 3)
    s_norm[ar, tg.size_class] = tg.size_residual / MEAN[tg.size_class]
    h_scores = torch.full((b, nh), -50.0)
    h_scores[ar, tg.heading_class] = 50.0
    s_scores = torch.full((b, ns), -50.0)
    s_scores[ar, tg.size_class] = 50.0
    logits = torch.zeros(b, n, 2)
    logits[..., 1] = mask_scale * (2 * tg.mask_label.float() - 1)
    return FPointNetOutput(
        mask_logits=logits, mask=logits[..., 1] > logits[..., 0], mask_center=torch.zeros(b, 3),
        stage1_center=tg.center.clone(), center=tg.center.clone(), heading_scores=h_scores,
        heading_residuals_normalized=h_norm, heading_residuals=h_norm * (np.pi / nh), size_scores=s_scores,
        size_residuals_normalized=s_norm, size_residuals=s_norm * MEAN[None], box_output=torch.zeros(b, 59))


def test_perfect_prediction_has_zero_box_losses():
    tg = _targets()
    assert torch.all(tg.size_residual.abs().sum(dim=1) > 0.05)  # non-zero size residuals ...
    terms = fpointnet_loss(_perfect_output(tg), tg, MEAN)
    # ... yet a zero corner loss: with the original's mean + 2 x residual the corners would differ
    for name in ("center", "stage1_center", "heading_residual", "size_residual", "corner"):
        assert float(getattr(terms, name)) == pytest.approx(0.0, abs=1e-9), name
    assert float(terms.heading_class) < 1e-30 and float(terms.size_class) < 1e-30
    assert float(terms.mask) == pytest.approx(np.log(2.0))  # zero logits: CE = ln 2
    assert float(terms.total) == pytest.approx(np.log(2.0), abs=1e-6)


def test_shape_mismatches_are_contract_errors():
    tg = _targets(b=4)
    with pytest.raises(ValueError, match="3 label rows for 4 boxes"):
        Targets.from_numpy(np.zeros((3, 16), np.int64), encode_boxes(
            ["Car"] * 4, np.ones((4, 3)), np.ones((4, 3)) * 10, np.zeros(4), np.zeros(4)))
    with pytest.raises(ValueError, match="do not fit"):
        fpointnet_loss(_perfect_output(_targets(b=3)), tg, MEAN)


def test_size_residual_enters_the_corner_loss_once():
    tg = _targets()
    out = _perfect_output(tg)
    # the original code's corners use mean + residual + residual: that box is not the ground-truth box
    doubled = MEAN[tg.size_class] + 2 * tg.size_residual
    ar = torch.arange(len(tg.center))
    heading = tg.heading_class.float() * (np.pi / 6) + out.heading_residuals[ar, tg.heading_class]
    d = corner_distance(out.center, heading, doubled, tg.center, heading, MEAN[tg.size_class] + tg.size_residual)
    assert torch.all(d > 0.05)
    assert float(fpointnet_loss(out, tg, MEAN).corner) == 0.0


def test_hand_computed_terms():
    tg = _targets()
    out = _perfect_output(tg)
    out.center = tg.center + torch.tensor([3.0, 0.0, 0.0])  # |error| 3 m, delta 2: 2 * (3 - 1) = 4
    out.stage1_center = tg.center + torch.tensor([0.0, 0.0, 0.5])  # 0.5 m, delta 1: 0.125
    w = LossWeights()
    terms = fpointnet_loss(out, tg, MEAN, w)
    assert float(terms.center) == pytest.approx(4.0)
    assert float(terms.stage1_center) == pytest.approx(0.125)
    # a translated box: every corner moves by 3 m, summed distance 24, Huber(24, 1) = 23.5
    assert float(terms.corner) == pytest.approx(23.5, rel=1e-5)
    expect = (terms.mask + terms.center + terms.stage1_center + terms.heading_class + terms.size_class
              + 20 * (terms.heading_residual + terms.size_residual) + 10 * terms.corner)
    assert float(terms.total) == pytest.approx(float(expect))
    assert float(terms.total) == pytest.approx(np.log(2) + 4 + 0.125 + 235, rel=1e-5)
    # a wrong heading residual, 0.2 of a half-bin off: Huber 0.02 averaged over the batch
    out2 = _perfect_output(tg)
    ar = torch.arange(4)
    out2.heading_residuals_normalized = out2.heading_residuals_normalized.clone()
    out2.heading_residuals_normalized[ar, tg.heading_class] += 0.2
    assert float(fpointnet_loss(out2, tg, MEAN).heading_residual) == pytest.approx(0.02, rel=1e-5)


def test_corner_loss_identical_and_flipped():
    g = torch.Generator().manual_seed(0)
    c = torch.randn(6, 3, generator=g) * 5
    h = torch.rand(6, generator=g) * 6
    s = torch.rand(6, 3, generator=g) + 0.5
    zero = corner_distance(c, h, s, c, h, s)
    assert torch.all(zero.abs() < 1e-5)
    flipped = corner_distance(c, h + np.pi, s, c, h, s)
    assert torch.all(flipped.abs() < 1e-5)
    # for any prediction the loss does not change when the prediction turns by pi
    c2, h2, s2 = c + torch.randn(6, 3, generator=g), h + torch.randn(6, generator=g), s * 1.2
    np.testing.assert_allclose(corner_distance(c2, h2, s2, c, h, s), corner_distance(c2, h2 + np.pi, s2, c, h, s),
                               rtol=1e-5)
    # turning the ground truth by 90 degrees is not free
    assert torch.all(corner_distance(c, h + np.pi / 2, s, c, h, s) > 0.1)
    assert float(huber(torch.tensor([0.5, 3.0]), 2.0)) == pytest.approx((0.125 + 4.0) / 2)


def test_a_light_model_fits_one_batch(one_thread):
    """60 Adam steps on one batch: object points (1 m blob at the box centre) vs clutter 6 m behind."""
    torch.manual_seed(0)
    tg = _targets(b=8, n=128)
    lab = tg.mask_label.float()[..., None]
    pts = torch.randn(8, 128, 4) * 0.5
    pts[..., :3] += tg.center[:, None, :] + (1 - lab) * torch.tensor([0.0, 0.0, 6.0])
    model = FPointNetV1(width=0.25, n_points=128, n_object_points=32, dropout=0.0)
    opt = torch.optim.Adam(model.parameters(), lr=1e-3)
    one_hot = torch.eye(3)[[0, 1, 2, 0, 0, 1, 2, 0]]
    losses = []
    for _ in range(60):
        out = model(pts, one_hot)
        terms = fpointnet_loss(out, tg, model.mean_sizes)
        opt.zero_grad()
        terms.total.backward()
        opt.step()
        losses.append(terms.as_floats())
    assert losses[-1]["total"] < 0.2 * losses[0]["total"]
    assert losses[-1]["center"] < 0.1 * losses[0]["center"]
    assert float((out.mask == tg.mask_label.bool()).float().mean()) > 0.95
