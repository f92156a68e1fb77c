"""The DCU: parameter count, the residual wiring, input checks, width multiplier, bf16 autocast."""

from __future__ import annotations

import pytest
import torch

from pipeline.completion.model import (
    BASELINE_SWITCHES,
    DCU,
    PAPER_SWITCHES,
    Switches,
    autocast,
    build_dcu,
    count_parameters,
    paper_parameter_count,
)
from pipeline.errors import DataError


def spec_parameter_count() -> int:
    """Parameters of the DCU counted by hand from the channel table of REFERENCE section 3.

    Residual block (i -> o): 3x3 conv i*o*9, 3x3 conv o*o*9, 3x3 shortcut i*o*9, three BNs 2*o each.
    Up-projection (i -> o): two 5x5 convs 2*i*o*25, a 3x3 conv o*o*9, three BNs 2*o each.
    Side prediction (i): 3x3 conv to 1 channel with bias (9i + 1), 4x4 transposed conv 1 -> 1 (16).
    Head: 1x1 conv 97 -> 1 with bias.
    """
    def res(i, o):
        return 18 * i * o + 9 * o * o + 6 * o

    def up(i, o):
        return 50 * i * o + 9 * o * o + 6 * o

    depth = [(2, 32), (32, 97), (97, 193), (193, 385), (385, 513), (513, 512)]
    rgb = [(3, 32), (32, 64), (64, 128), (128, 128), (128, 256), (256, 256), (256, 256), (256, 256),
           (256, 512), (512, 512)]
    decoder = [(512, 256), (513, 128), (385, 64), (193, 32)]
    sides = [512, 513, 385, 193]
    return (sum(res(i, o) for i, o in depth + rgb) + sum(up(i, o) for i, o in decoder)
            + sum(9 * i + 1 + 16 for i in sides) + 97 + 1)


def test_parameter_count_at_width_one():
    n = paper_parameter_count(1.0)
    assert n == spec_parameter_count()
    # DeepLiDAR's own unit has 47.8 M (REFERENCE section 6); its blocks are these, only its side heads
    # differ (2-channel surface-normal predictions: a few thousand parameters), so 0.5% is ample and
    # still rejects a missing 3x3 conv on any of the 1/16-resolution blocks (>= 2.3 M each)
    assert abs(n - 47.8e6) / 47.8e6 < 0.005
    assert paper_parameter_count(0.25) < n / 12  # parameters scale about with width^2


def inputs(B=2, H=32, W=64, seed=0):
    g = torch.Generator().manual_seed(seed)
    rgb = torch.rand(B, 3, H, W, generator=g)
    pseudo = 5 + 40 * torch.rand(B, 1, H, W, generator=g)
    sparse = torch.where(torch.rand(B, 1, H, W, generator=g) < 0.1, pseudo + 0.3, torch.zeros(()))
    return rgb, sparse, pseudo


def randomise_bn(model: torch.nn.Module) -> None:
    g = torch.Generator().manual_seed(1)
    for m in model.modules():
        if isinstance(m, torch.nn.BatchNorm2d):
            m.running_mean.copy_(torch.rand(m.running_mean.shape, generator=g) - 0.5)
            m.running_var.copy_(0.5 + torch.rand(m.running_var.shape, generator=g))
            m.weight.data.copy_(0.5 + torch.rand(m.weight.shape, generator=g))
            m.bias.data.copy_(torch.rand(m.bias.shape, generator=g) - 0.5)


@pytest.mark.parametrize("train", [False, True])
def test_zero_residual_head_returns_the_pseudo_depth_exactly(train):
    torch.manual_seed(0)
    m = DCU(width=0.25)
    randomise_bn(m)
    torch.nn.init.zeros_(m.head.weight)
    torch.nn.init.zeros_(m.head.bias)
    m.train(train)
    rgb, sparse, pseudo = inputs()
    assert torch.equal(m(rgb, sparse, pseudo), pseudo)
    with torch.autocast("cpu", dtype=torch.bfloat16):  # the residual is added in float32
        out = m(rgb, sparse, pseudo)
    assert out.dtype == torch.float32 and torch.equal(out, pseudo)
    # and the head is all that separates the output from the pseudo depth
    torch.nn.init.constant_(m.head.bias, 0.5)
    assert torch.allclose(m(rgb, sparse, pseudo), pseudo + 0.5)


def test_residual_unit_starts_at_the_pseudo_depth_and_depends_on_every_input():
    torch.manual_seed(0)
    m = DCU(width=0.25).eval()
    rgb, sparse, pseudo = inputs()
    assert torch.equal(m(rgb, sparse, pseudo), pseudo)  # head initialised to zero
    torch.nn.init.normal_(m.head.weight, std=0.1)
    base = m(rgb, sparse, pseudo)
    assert not torch.allclose(base, pseudo)
    assert not torch.allclose(m(torch.flip(rgb, dims=[3]), sparse, pseudo), base)
    assert not torch.allclose(m(rgb, torch.zeros_like(sparse), pseudo), base)
    # the pseudo depth enters twice: as input and as the base of the residual
    assert not torch.allclose(m(rgb, sparse, pseudo + 1) - 1, base)


def test_direct_unit_predicts_depth_from_sparse_and_mask():
    torch.manual_seed(0)
    m = build_dcu(0.25, BASELINE_SWITCHES).eval()
    assert m.hparams == {"width": 0.25, "residual": False, "depth_input": "sparse_mask"}
    rgb, sparse, pseudo = inputs()
    out = m(rgb, sparse)  # no pseudo depth needed
    assert out.shape == sparse.shape and out.dtype == torch.float32
    assert torch.equal(m(rgb, sparse, pseudo), out)  # and a given one is ignored
    assert not torch.allclose(m(rgb, 2 * sparse), out)


def test_switches_map_to_the_model():
    assert PAPER_SWITCHES.depth_input == "sparse_pseudo"
    m = build_dcu(0.25, Switches(rectification=False, structural_loss=False, residual=True))
    assert m.residual and m.depth_input == "sparse_pseudo"
    # figures name a unit for what it is (paper Table 3's rows): never "DenseLiDAR" with a design off
    assert (PAPER_SWITCHES.label, BASELINE_SWITCHES.label) == ("DenseLiDAR", "single DCU")
    assert Switches(rectification=True, structural_loss=False, residual=True).label == \
        "single DCU + rectification + residual"
    assert Switches(structural_loss=False).label != "DenseLiDAR"


def test_every_parameter_gets_a_gradient():
    torch.manual_seed(0)
    m = DCU(width=0.2)
    torch.nn.init.normal_(m.head.weight, std=0.1)
    rgb, sparse, pseudo = inputs(H=16, W=32)
    m(rgb, sparse, pseudo).square().mean().backward()
    missing = [n for n, p in m.named_parameters() if p.grad is None or not torch.isfinite(p.grad).all()]
    assert not missing


@pytest.mark.parametrize("width", [0.25, 0.3, 0.5])
def test_width_multiplier_keeps_the_additions_aligned(width):
    m = DCU(width=width).eval()
    ch = m.channels
    r, (u5, u4, u3, u2), d = ch["rgb"], ch["decoder"], ch["depth"]
    assert d[1:] == (r[1] + u2 + 1, r[3] + u3 + 1, r[5] + u4 + 1, r[7] + u5 + 1, r[9])
    rgb, sparse, pseudo = inputs(B=1, H=16, W=48)
    assert m(rgb, sparse, pseudo).shape == (1, 1, 16, 48)
    assert count_parameters(m) < paper_parameter_count(1.0)


def test_folded_inference_copy_matches_eval():
    torch.manual_seed(0)
    m = DCU(width=0.25)
    randomise_bn(m)
    torch.nn.init.normal_(m.head.weight, std=0.1)
    m.eval()
    rgb, sparse, pseudo = inputs()
    f = m.for_inference()
    assert not any(isinstance(x, torch.nn.BatchNorm2d) for x in f.modules())
    with torch.inference_mode():
        torch.testing.assert_close(f(rgb, sparse, pseudo), m(rgb, sparse, pseudo), rtol=1e-4, atol=1e-3)
    assert any(isinstance(x, torch.nn.BatchNorm2d) for x in m.modules())  # the original is untouched


def test_bf16_autocast_on_cpu_stays_close():
    torch.manual_seed(0)
    m = DCU(width=0.25).eval()
    torch.nn.init.normal_(m.head.weight, std=0.1)
    rgb, sparse, pseudo = inputs()
    dtypes = {}
    for name in ("0", "1"):
        m.depth_enc[int(name)].register_forward_hook(lambda mod, i, o, name=name: dtypes.__setitem__(name, o.dtype))
    with torch.inference_mode():
        ref = m(rgb, sparse, pseudo)
        with torch.autocast("cpu", dtype=torch.bfloat16):
            got = m(rgb, sparse, pseudo)
    # the depth stem sees metres in float32; the blocks after it run in bf16
    assert dtypes == {"0": torch.float32, "1": torch.bfloat16}
    assert got.dtype == torch.float32
    residual = (ref - pseudo).abs().mean()
    assert (got - ref).abs().mean() < 0.1 * residual  # bf16 keeps ~3 significant digits
    assert not torch.is_autocast_enabled("cpu")
    with autocast(torch.device("cpu")):  # the project's helper: float32 on CPU
        assert not torch.is_autocast_enabled("cpu")


@pytest.mark.skipif(not torch.cuda.is_available(), reason="needs CUDA")
def test_cuda_bf16_matches_cpu():
    torch.manual_seed(0)
    m = DCU(width=0.25).eval()
    torch.nn.init.normal_(m.head.weight, std=0.1)
    rgb, sparse, pseudo = inputs()
    with torch.inference_mode():
        ref = m(rgb, sparse, pseudo)
        mc = m.cuda()
        with autocast(torch.device("cuda")):
            got = mc(rgb.cuda(), sparse.cuda(), pseudo.cuda()).cpu()
    assert got.dtype == torch.float32
    assert (got - ref).abs().mean() < 0.1 * (ref - pseudo).abs().mean()


def test_bad_inputs_raise_contract_errors():
    # tensors a caller got wrong: ValueError / TypeError with a traceback, not the CLI's one-line DataError
    m = DCU(width=0.25)
    rgb, sparse, pseudo = inputs()
    with pytest.raises(ValueError, match="divisible by 16"):
        m(rgb[..., :30, :], sparse[..., :30, :], pseudo[..., :30, :])
    with pytest.raises(ValueError, match=r"\[0, 1\]"):
        m(rgb * 255, sparse, pseudo)
    with pytest.raises(ValueError, match="like rgb"):
        m(rgb, sparse[..., :16], pseudo)
    with pytest.raises(ValueError, match="pseudo depth"):
        m(rgb, sparse)
    with pytest.raises(ValueError, match=r"\(B, 3, H, W\)"):
        m(rgb[:, :1], sparse, pseudo)
    with pytest.raises(TypeError, match="float"):
        m((rgb * 255).to(torch.uint8), sparse, pseudo)
    # hyper-parameters can come from a checkpoint's meta: DataError (Completer.from_checkpoint)
    with pytest.raises(DataError, match="width"):
        DCU(width=0.0)
