"""One DeepLiDAR Depth Completion Unit (DCU) as DenseLiDAR uses it, in torch.

Two encoders of residual blocks, fused by addition at 1/16 resolution, and an up-projection decoder:

- depth branch on a 2-channel input, ``concat(sparse, pseudo)`` in the paper configuration (or
  ``concat(sparse, valid mask)``, DeepLiDAR's own DCU input, for the ablation baseline):
  2 -> 32 -> 97 -> 193 (/2) -> 385 (/4) -> 513 (/8) -> 512 (/16);
- RGB branch: 3 -> 32 -> 64 -> 128 (/2) -> 128 -> 256 (/4) -> 256 -> 256 (/8) -> 256 -> 512 (/16) -> 512;
- decoder: four up-projections 512 -> 256, 513 -> 128, 385 -> 64, 193 -> 32. After each, the RGB feature of
  the same size, the up-projected features and the upsampled side prediction of the coarser level are
  concatenated (256+256+1 = 513, 256+128+1 = 385, 128+64+1 = 193, 64+32+1 = 97 channels) and the depth
  feature of the same size is added; a 3x3 side prediction of each level is upsampled (transposed 4x4 / 2)
  into the next; a final 1x1 conv gives the output.

With ``residual=True`` the output is a residual R added to the pseudo depth (prediction = pseudo + R, in
float32); with ``residual=False`` the unit predicts depth directly. At ``width=1.0`` it has about 48 M
parameters (DeepLiDAR's unit: 47.8 M); ``width`` scales every channel count for light CPU models (the
depth-branch widths follow from the decoder's, so that the additions line up).

Blocks: a residual block is conv3x3-BN-ReLU, conv3x3-BN plus a conv3x3-BN shortcut, then ReLU; the first
conv and the shortcut share their input and stride and are computed as one conv with twice the outputs.
An up-projection (FCRN) is 2x unpooling, then a 5x5 conv-BN-ReLU-conv3x3-BN branch plus a 5x5 conv-BN
branch, summed and ReLU; unpooling followed by a 5x5 conv is exactly a stride-2 5x5 transposed conv, which
is how it is computed (no multiplications by the unpooled zeros), both branches in one.

Inputs: RGB (B, 3, H, W) in [0, 1]; sparse and pseudo depth (B, 1, H, W) in metres (0 = no value);
H and W divisible by 16. Output: depth (B, 1, H, W) float32 [m].

Precision: runs in float32 on CPU and under bf16 autocast on CUDA (``autocast``, re-exported from
:mod:`pipeline.torchutil`); the depth stem and the final addition stay in float32 under autocast.
For inference, :meth:`DCU.for_inference` folds the batch norms into the convs; channels-last memory format
is faster on both CPU (oneDNN) and CUDA.
"""

from __future__ import annotations

import copy
from dataclasses import dataclass
from typing import Optional

import torch
from torch import nn
from torch.nn import functional as F
from torch.nn.utils.fusion import fuse_conv_bn_eval

from pipeline.errors import DataError
from pipeline.torchutil import autocast  # noqa: F401  (bf16 on CUDA, float32 on CPU: the one helper)

DEPTH_INPUTS = ("sparse_pseudo", "sparse_mask")
#: The RGB encoder's channel counts at width 1 (conv1, conv2, conv3, conv3_1, conv4, conv4_1, conv5, conv5_1,
#: conv6, conv6_1) and the decoder's up-projection outputs (1/8, 1/4, 1/2, 1/1).
RGB_CHANNELS = (32, 64, 128, 128, 256, 256, 256, 256, 512, 512)
DECODER_CHANNELS = (256, 128, 64, 32)
DEPTH_STEM_CHANNELS = 32
DIVISOR = 16


@dataclass(frozen=True)
class Switches:
    """DenseLiDAR's ablation switches (paper Table 3); all on is the paper's method.

    Attributes:
        rectification: feed the rectified sparse depth (else the raw sparse depth); used by the data side.
        structural_loss: add lambda * (L_grad + L_SSIM) against the pseudo GT; used by the loss.
        residual: predict a residual on the pseudo depth (else depth directly); used by the model. The pseudo
            depth enters the network input together with it: off, the unit takes DeepLiDAR's own input,
            the sparse depth and its valid mask, so the baseline sees the raw sparse depth only.
    """

    rectification: bool = True
    structural_loss: bool = True
    residual: bool = True

    @property
    def depth_input(self) -> str:
        """The depth-branch input the model takes under these switches (see :data:`DEPTH_INPUTS`)."""
        return "sparse_pseudo" if self.residual else "sparse_mask"

    @property
    def label(self) -> str:
        """What a unit trained with these switches is, for figures: ``DenseLiDAR`` (all on), ``single DCU``
        (all off, the baseline) or the baseline plus the designs that are on (paper Table 3's rows)."""
        on = [name for name, v in (("rectification", self.rectification), ("structural loss", self.structural_loss),
                                   ("residual", self.residual)) if v]
        return "DenseLiDAR" if len(on) == 3 else " + ".join(["single DCU", *on])


PAPER_SWITCHES = Switches()
BASELINE_SWITCHES = Switches(rectification=False, structural_loss=False, residual=False)


def scaled(channels: int, width: float) -> int:
    """A channel count scaled by ``width`` (rounded, at least 4)."""
    return max(4, int(round(channels * width)))


class ResBlock(nn.Module):
    """conv3x3(stride)-BN-ReLU-conv3x3-BN plus a conv3x3(stride)-BN shortcut, then ReLU."""

    def __init__(self, cin: int, cout: int, stride: int = 1):
        super().__init__()
        self.cout = cout
        self.conv_in = nn.Conv2d(cin, 2 * cout, 3, stride, 1, bias=False)  # [main conv1 | shortcut]
        self.bn_in = nn.BatchNorm2d(2 * cout)
        self.conv2 = nn.Conv2d(cout, cout, 3, 1, 1, bias=False)
        self.bn2 = nn.BatchNorm2d(cout)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        main, short = self.bn_in(self.conv_in(x)).split(self.cout, dim=1)
        y = self.bn2(self.conv2(F.relu(main)))
        if torch.is_grad_enabled():
            return F.relu(y + short)
        return y.add_(short).relu_()  # inference: no extra full-size temporaries

    def fold_bn_(self) -> None:
        """Fold the (eval-mode) batch norms into the convs, in place."""
        self.conv_in, self.bn_in = fuse_conv_bn_eval(self.conv_in, self.bn_in), nn.Identity()
        self.conv2, self.bn2 = fuse_conv_bn_eval(self.conv2, self.bn2), nn.Identity()


class UpProjection(nn.Module):
    """FCRN up-projection x2: unpool + 5x5 conv-BN-ReLU-3x3 conv-BN, plus unpool + 5x5 conv-BN; sum, ReLU."""

    def __init__(self, cin: int, cout: int):
        super().__init__()
        self.cout = cout
        self.up = nn.ConvTranspose2d(cin, 2 * cout, 5, stride=2, padding=2, output_padding=1, bias=False)
        self.bn_up = nn.BatchNorm2d(2 * cout)
        self.conv = nn.Conv2d(cout, cout, 3, 1, 1, bias=False)
        self.bn = nn.BatchNorm2d(cout)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        main, short = self.bn_up(self.up(x)).split(self.cout, dim=1)
        y = self.bn(self.conv(F.relu(main)))
        if torch.is_grad_enabled():
            return F.relu(y + short)
        return y.add_(short).relu_()

    def fold_bn_(self) -> None:
        """Fold the (eval-mode) batch norms into the convs, in place."""
        self.up, self.bn_up = fuse_conv_bn_eval(self.up, self.bn_up, transpose=True), nn.Identity()
        self.conv, self.bn = fuse_conv_bn_eval(self.conv, self.bn), nn.Identity()


class SidePrediction(nn.Module):
    """A 3x3 conv to one channel at this level, upsampled x2 by a 4x4 stride-2 transposed conv."""

    def __init__(self, cin: int):
        super().__init__()
        self.pred = nn.Conv2d(cin, 1, 3, 1, 1)
        self.up = nn.ConvTranspose2d(1, 1, 4, 2, 1, bias=False)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.up(self.pred(x))


class DCU(nn.Module):
    """One DeepLiDAR depth completion unit (see the module docstring).

    Args:
        width: channel multiplier (1.0 = the paper's unit, about 48 M parameters).
        residual: add the output to the pseudo depth (DenseLiDAR) instead of predicting depth directly.
        depth_input: ``"sparse_pseudo"`` (depth branch on concat(sparse, pseudo)) or ``"sparse_mask"``
            (concat(sparse, sparse > 0), DeepLiDAR's input).
    """

    def __init__(self, width: float = 1.0, residual: bool = True, depth_input: str = "sparse_pseudo"):
        super().__init__()
        # DataError, not ValueError: a checkpoint's meta reaches here unchecked (Completer.from_checkpoint)
        if not (isinstance(width, (int, float)) and 0 < width <= 4):
            raise DataError(f"width must be in (0, 4], got {width!r}")
        if depth_input not in DEPTH_INPUTS:
            raise DataError(f"depth_input must be one of {DEPTH_INPUTS}, got {depth_input!r}")
        self.width = float(width)
        self.residual = bool(residual)
        self.depth_input = depth_input
        r = [scaled(c, width) for c in RGB_CHANNELS]
        u5, u4, u3, u2 = (scaled(c, width) for c in DECODER_CHANNELS)
        # depth-branch widths equal the decoder's concatenations they are added to
        s0, s1, s2, s3, s4 = r[1] + u2 + 1, r[3] + u3 + 1, r[5] + u4 + 1, r[7] + u5 + 1, r[9]
        self.channels = {"rgb": tuple(r), "decoder": (u5, u4, u3, u2),
                         "depth": (scaled(DEPTH_STEM_CHANNELS, width), s0, s1, s2, s3, s4)}

        stem = self.channels["depth"][0]
        self.depth_enc = nn.ModuleList([
            ResBlock(2, stem), ResBlock(stem, s0), ResBlock(s0, s1, 2), ResBlock(s1, s2, 2),
            ResBlock(s2, s3, 2), ResBlock(s3, s4, 2)])
        strides = (1, 1, 2, 1, 2, 1, 2, 1, 2, 1)
        cins = (3,) + tuple(r[:-1])
        self.rgb_enc = nn.ModuleList([ResBlock(ci, co, st) for ci, co, st in zip(cins, r, strides)])

        self.up5, self.up4 = UpProjection(s4, u5), UpProjection(s3, u4)
        self.up3, self.up2 = UpProjection(s2, u3), UpProjection(s1, u2)
        self.side6, self.side5 = SidePrediction(s4), SidePrediction(s3)
        self.side4, self.side3 = SidePrediction(s2), SidePrediction(s1)
        self.head = nn.Conv2d(s0, 1, 1)
        if self.residual:  # start from the pseudo depth: R = 0
            nn.init.zeros_(self.head.weight)
            nn.init.zeros_(self.head.bias)

    def for_inference(self) -> "DCU":
        """An eval-mode copy with every batch norm folded into its conv (same outputs up to rounding, faster)."""
        m = copy.deepcopy(self).eval()
        for mod in m.modules():
            if isinstance(mod, (ResBlock, UpProjection)):
                mod.fold_bn_()
        return m

    @property
    def hparams(self) -> dict:
        """What a checkpoint must record to rebuild this unit."""
        return {"width": self.width, "residual": self.residual, "depth_input": self.depth_input}

    def check_inputs(self, rgb: torch.Tensor, sparse: torch.Tensor, pseudo: Optional[torch.Tensor]) -> None:
        """Raise ValueError (shape, size, RGB range) or TypeError (dtype) unless the inputs are what :meth:`forward`
        takes (a caller's contract: files reach here only through checked readers)."""
        if rgb.ndim != 4 or rgb.shape[1] != 3:
            raise ValueError(f"rgb must be (B, 3, H, W), got {tuple(rgb.shape)}")
        B, _, H, W = rgb.shape
        needs_pseudo = self.residual or self.depth_input == "sparse_pseudo"
        maps = [("sparse", sparse)] + ([("pseudo", pseudo)] if needs_pseudo or pseudo is not None else [])
        if needs_pseudo and pseudo is None:
            raise ValueError("this unit needs the pseudo depth (residual output or sparse_pseudo input), got None")
        for name, t in maps:
            if t.ndim != 4 or tuple(t.shape) != (B, 1, H, W):
                raise ValueError(f"{name} must be (B, 1, H, W) = {(B, 1, H, W)} like rgb, got {tuple(t.shape)}")
        for name, t in [("rgb", rgb)] + maps:
            if not t.dtype.is_floating_point:
                raise TypeError(f"{name} must be a float tensor, got {t.dtype}")
        if H % DIVISOR or W % DIVISOR:
            raise ValueError(f"H and W must be divisible by {DIVISOR}, got H={H}, W={W} "
                             f"(crop or pad, e.g. to {H - H % DIVISOR}x{W - W % DIVISOR})")
        lo, hi = torch.aminmax(rgb.detach())
        if float(lo) < -1e-3 or float(hi) > 1.0 + 1e-3:
            raise ValueError(f"rgb must be in [0, 1] (uint8 / 255), got values in [{float(lo):.3g}, {float(hi):.3g}]")

    def forward(self, rgb: torch.Tensor, sparse: torch.Tensor, pseudo: Optional[torch.Tensor] = None) -> torch.Tensor:
        """Depth (B, 1, H, W) float32 [m] from RGB (B, 3, H, W) in [0, 1] and sparse / pseudo depth (B, 1, H, W) [m]."""
        self.check_inputs(rgb, sparse, pseudo)
        second = pseudo if self.depth_input == "sparse_pseudo" else (sparse > 0).to(sparse.dtype)
        x = torch.cat([sparse.float(), second.float()], dim=1)
        # the depth stem runs in float32 even under autocast: bf16 keeps 8 bits, 0.16 m at 40 m, too coarse
        # for the sparse - pseudo differences (< 1 m after rectification) it can form from its inputs
        with torch.autocast(device_type=x.device.type, enabled=False):
            x = self.depth_enc[0](x)
        d = [x]
        for blk in self.depth_enc[1:]:
            x = blk(x)
            d.append(x)
        s0, s1, s2, s3, s4 = d[1:]

        r = []
        y = rgb
        for blk in self.rgb_enc:
            y = blk(y)
            r.append(y)
        # RGB features at 1/1, 1/2, 1/4, 1/8 (after each level's second block) and 1/16
        r1, r2, r4, r8, r16 = r[1], r[3], r[5], r[7], r[9]

        f = r16 + s4  # fusion at 1/16
        # (cat does not keep its output for backward, so adding in place is safe in training too)
        f = torch.cat([r8, self.up5(f), self.side6(f)], 1).add_(s3)
        f = torch.cat([r4, self.up4(f), self.side5(f)], 1).add_(s2)
        f = torch.cat([r2, self.up3(f), self.side4(f)], 1).add_(s1)
        f = torch.cat([r1, self.up2(f), self.side3(f)], 1).add_(s0)
        out = self.head(f).float()
        if self.residual:
            out = pseudo.float() + out
        return out


def build_dcu(width: float = 1.0, switches: Switches = PAPER_SWITCHES) -> DCU:
    """The unit a set of ablation switches asks for."""
    return DCU(width=width, residual=switches.residual, depth_input=switches.depth_input)


def count_parameters(model: nn.Module) -> int:
    """Number of learnable parameters (BN running statistics excluded)."""
    return sum(p.numel() for p in model.parameters() if p.requires_grad)


def paper_parameter_count(width: float = 1.0) -> int:
    """Parameters of a unit at ``width``, counted on the meta device (nothing allocated, no forward pass)."""
    with torch.device("meta"):
        return count_parameters(DCU(width=width))
