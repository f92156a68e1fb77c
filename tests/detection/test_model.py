"""F-PointNet v1: parameter count from the layer sizes, output layout, masking and object-point sampling."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from detection.boxes import MEAN_SIZE_LWH
from detection.model import FPointNetV1, count_parameters, decode_output, gather_object_points, output_layout
from pipeline.errors import DataError


@pytest.fixture(autouse=True)
def _one_thread(one_torch_thread):
    """Torch on one thread (the shared fixture), for every test here."""


def _conv_bn(cin, cout):
    return cin * cout + cout + 2 * cout  # 1x1 conv weights + bias, BatchNorm weight + bias


def _linear(cin, cout):
    return cin * cout + cout


def _expected_params(w=lambda c: c, c_in=4, k=3, nh=12, ns=8):
    seg = (_conv_bn(c_in, w(64)) + _conv_bn(w(64), w(64)) + _conv_bn(w(64), w(64)) + _conv_bn(w(64), w(128))
           + _conv_bn(w(128), w(1024)) + _conv_bn(w(64) + w(1024) + k, w(512)) + _conv_bn(w(512), w(256))
           + _conv_bn(w(256), w(128)) + _conv_bn(w(128), w(128)) + _linear(w(128), 2))
    tnet = (_conv_bn(3, w(128)) + _conv_bn(w(128), w(128)) + _conv_bn(w(128), w(256))
            + _conv_bn(w(256) + k, w(256)) + _conv_bn(w(256), w(128)) + _linear(w(128), 3))
    box = (_conv_bn(3, w(128)) + _conv_bn(w(128), w(128)) + _conv_bn(w(128), w(256)) + _conv_bn(w(256), w(512))
           + _conv_bn(w(512) + k, w(512)) + _conv_bn(w(512), w(256)) + _linear(w(256), 3 + 2 * nh + 4 * ns))
    return seg + tnet + box


def test_parameter_count_full_width():
    # by hand: segmentation 893,890 + T-Net 151,683 + box net 595,899 (e.g. conv5 128->1024: 131,072 + 1,024 + 2,048)
    assert _expected_params() == 893_890 + 151_683 + 595_899 == 1_641_472
    assert count_parameters(FPointNetV1(width=1.0)) == 1_641_472


def test_parameter_count_light_width():
    m = FPointNetV1(width=0.25, n_points=256, n_object_points=128)
    assert count_parameters(m) == _expected_params(w=lambda c: int(round(c * 0.25)))
    assert count_parameters(m) < 150_000


def test_output_layout_and_shapes():
    torch.manual_seed(0)
    m = FPointNetV1(width=0.25, n_points=64, n_object_points=32).eval()
    n_out = 3 + 2 * 12 + 4 * 8
    assert n_out == 59
    lay = output_layout()
    assert [(s.start, s.stop) for s in lay.values()] == [(0, 3), (3, 15), (15, 27), (27, 35), (35, 59)]
    last = m.box_fc[-1]
    with torch.no_grad():
        last.weight.zero_()
        last.bias.copy_(torch.arange(n_out, dtype=torch.float32))
    pts = torch.randn(2, 64, 4)
    with torch.no_grad():
        out = m(pts, torch.eye(3)[[0, 2]])
    assert out.mask_logits.shape == (2, 64, 2) and out.mask.shape == (2, 64) and out.box_output.shape == (2, 59)
    ar = torch.arange(n_out, dtype=torch.float32)
    np.testing.assert_allclose(out.center - out.stage1_center, ar[0:3].expand(2, 3), atol=1e-5)
    np.testing.assert_allclose(out.heading_scores, ar[3:15].expand(2, 12))
    np.testing.assert_allclose(out.heading_residuals_normalized, ar[15:27].expand(2, 12))
    np.testing.assert_allclose(out.heading_residuals, ar[15:27].expand(2, 12) * np.pi / 12, rtol=1e-6)
    np.testing.assert_allclose(out.size_scores, ar[27:35].expand(2, 8))
    np.testing.assert_allclose(out.size_residuals_normalized, ar[35:59].reshape(8, 3).expand(2, 8, 3))
    np.testing.assert_allclose(out.size_residuals, (ar[35:59].reshape(8, 3) * torch.from_numpy(
        MEAN_SIZE_LWH).float()).expand(2, 8, 3), rtol=1e-6)
    # the masked points' centroid
    for b in range(2):
        sel = pts[b, out.mask[b], :3]
        want = sel.mean(dim=0) if sel.shape[0] else torch.zeros(3)
        np.testing.assert_allclose(out.mask_center[b], want, atol=1e-5)
    # decoding: arg-max bin 11 (largest score) with its residual, cluster 7 (Misc) with its residual
    pred = decode_output(out)
    np.testing.assert_array_equal(pred.heading_class, [11, 11])
    np.testing.assert_allclose(pred.heading, 11 * np.pi / 6 + 26 * np.pi / 12, rtol=1e-6)
    np.testing.assert_array_equal(pred.size_class, [7, 7])
    np.testing.assert_allclose(pred.size_lwh[0], MEAN_SIZE_LWH[7] * (1 + np.array([56, 57, 58])), rtol=1e-6)


def test_shape_checks():
    m = FPointNetV1(width=0.25).eval()
    with pytest.raises(ValueError, match=r"\(B, N, 4\)"):
        m(torch.zeros(2, 64, 3), torch.zeros(2, 3))
    with pytest.raises(ValueError, match="one_hot"):
        m(torch.zeros(2, 64, 4), torch.zeros(3, 3))
    # a bad size can come from a checkpoint's model_config: DataError (load_model names the file)
    with pytest.raises(DataError, match="F-PointNet size"):
        FPointNetV1(width=0.0)


def test_gather_object_points():
    g = torch.Generator().manual_seed(0)
    pts = torch.arange(40, dtype=torch.float32).reshape(1, 20, 2).repeat(3, 1, 1)
    mask = torch.zeros(3, 20, dtype=torch.bool)
    mask[0, [2, 5, 11]] = True  # fewer than m: each once, then repeats
    mask[1, :15] = True  # more than m: m distinct
    # row 2: none masked -> drawn from all points
    out = gather_object_points(pts, mask, 8, g)
    ids = (out[..., 0] / 2).long()
    assert set(ids[0].tolist()) == {2, 5, 11}
    assert len(set(ids[1].tolist())) == 8 and max(ids[1].tolist()) < 15
    assert len(set(ids[2].tolist())) == 8


def test_train_mode_gradients_reach_every_layer():
    torch.manual_seed(0)
    m = FPointNetV1(width=0.25, n_points=64, n_object_points=32).train()
    out = m(torch.randn(4, 64, 4), torch.eye(3)[[0, 1, 2, 0]])
    (out.mask_logits.sum() + out.center.sum() + out.box_output.sum()).backward()
    assert all(p.grad is not None and torch.isfinite(p.grad).all() for p in m.parameters())
