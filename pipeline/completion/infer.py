"""Run a trained DenseLiDAR unit on full frames: pseudo depth, rectification, prediction, post-processing.

Frames of any size are zero-padded at the bottom and right to multiples of 16 for the network and cropped
back, so predictions have the frame's size (as KITTI's GT). Predictions are clipped to [``min_depth_m``,
255 m]: the floor is the nearest depth the sensor can measure (the checkpoint's ``min_depth_m``; 2 m, the LiDAR's
minimum range, for checkpoints that do not record one), the ceiling the largest a KITTI depth PNG holds.
"""

from __future__ import annotations

import math
import os
import time
from dataclasses import dataclass
from typing import Optional

import numpy as np
import torch
import torch.nn.functional as F

from pipeline.completion.dataset import FrameInputs, prepare_inputs, to_tensors
from pipeline.completion.model import DCU, DIVISOR
from pipeline.completion.postprocess import DYNAMIC, postprocess
from pipeline.completion.rectify import check_threshold
from pipeline.errors import DataError
from pipeline.torchutil import autocast, device_for, eval_mode, load_checkpoint, load_state_strict

MAX_DEPTH_M = 255.0  # the largest depth a KITTI uint16 PNG holds (65535 / 256)
MIN_DEPTH_M = 2.0  # the floor of checkpoints that record none: the LiDAR's minimum range


@dataclass(frozen=True)
class Completion:
    """One frame's completion: inputs and the dense prediction before / after post-processing, (H, W) [m]."""

    inputs: FrameInputs
    dense: np.ndarray
    dense_pp: np.ndarray
    seconds: float  # network time (forward pass, with transfers)
    seconds_prepare: float = 0.0  # pseudo depth, rectification, pseudo GT
    seconds_pp: float = 0.0  # post-processing


def pad_to_multiple(t: torch.Tensor, k: int = DIVISOR) -> torch.Tensor:
    """Zero-pad (B, C, H, W) at the bottom and right so that H and W are multiples of ``k``."""
    H, W = t.shape[-2:]
    return F.pad(t, (0, (-W) % k, 0, (-H) % k))


class Completer:
    """A DenseLiDAR unit ready for inference, with the settings its checkpoint was trained with."""

    def __init__(self, model: DCU, meta: dict, device: str = "auto", use_autocast: bool = True):
        self.device = device_for(device)
        self.model = model.for_inference().to(self.device)
        self.meta = dict(meta)
        self.rectification = bool(meta.get("rectification", True))
        self.rectify_threshold_m = float(meta.get("rectify_threshold_m", 1.0))
        self.min_depth_m = float(meta.get("min_depth_m", MIN_DEPTH_M))
        self.use_autocast = use_autocast

    @classmethod
    def from_checkpoint(cls, path: os.PathLike | str, device: str = "auto",
                        width: Optional[float] = None) -> "Completer":
        """Load a checkpoint written by ``train_completion``; ``width`` (if given) must match the checkpoint's."""
        state = load_checkpoint(path)
        meta = state["meta"]
        try:
            hp = {k: meta[k] for k in ("width", "residual", "depth_input")}
        except KeyError as e:
            raise DataError(f"checkpoint meta lacks {e.args[0]!r}: not a completion checkpoint", path) from None
        if width is not None and abs(float(width) - float(hp["width"])) > 1e-9:
            raise DataError(f"checkpoint has width {hp['width']}, but width {width} was asked for", path)
        try:  # the checkpoint's values reach the constructors: a bad one is the file's fault
            model = DCU(**hp)
            check_threshold(float(meta.get("rectify_threshold_m", 1.0)), "rectify_threshold_m")
            floor = float(meta.get("min_depth_m", MIN_DEPTH_M))
            if not (math.isfinite(floor) and 0 <= floor < MAX_DEPTH_M):
                raise ValueError(f"min_depth_m must be in [0, {MAX_DEPTH_M:g}), got {floor}")
        except (ValueError, TypeError, DataError) as e:
            raise DataError(f"checkpoint meta is not usable ({e})", path) from None
        load_state_strict(model, state, path)
        return cls(model, meta, device)

    def predict(self, inputs: FrameInputs) -> tuple[np.ndarray, float]:
        """Dense depth (H, W) float32 [m] for prepared inputs, and the network seconds."""
        t = {k: v[None] for k, v in to_tensors(inputs).items() if k in ("rgb", "sparse", "pseudo")}
        H, W = inputs.sparse.shape
        t0 = time.perf_counter()
        with eval_mode(self.model), autocast(self.device, self.use_autocast):
            args = [pad_to_multiple(t[k]).to(self.device) for k in ("rgb", "sparse", "pseudo")]
            out = self.model(*args)
        pred = out[0, 0, :H, :W].float().cpu().numpy()
        if self.device.type == "cuda":
            torch.cuda.synchronize(self.device)
        seconds = time.perf_counter() - t0
        return np.clip(pred, self.min_depth_m, MAX_DEPTH_M).astype(np.float32), seconds

    def __call__(self, rgb: np.ndarray, sparse: np.ndarray, gt: Optional[np.ndarray] = None,
                 pp_threshold=DYNAMIC) -> Completion:
        """Complete one frame: RGB (H, W, 3) uint8 and sparse depth (H, W) [m] (GT only carried along)."""
        t0 = time.perf_counter()
        inputs = prepare_inputs(rgb, sparse, gt, rectification=self.rectification,
                                rectify_threshold_m=self.rectify_threshold_m)
        t_prep = time.perf_counter() - t0
        dense, seconds = self.predict(inputs)
        t1 = time.perf_counter()
        dense_pp = postprocess(dense, inputs.pseudo, pp_threshold)
        return Completion(inputs, dense, dense_pp, seconds, t_prep, time.perf_counter() - t1)


_CACHED: dict = {}


def cached_completer(weights: os.PathLike | str, device: str = "auto") -> Completer:
    """The :class:`Completer` of a checkpoint, loaded once per process (per-frame workers call this per frame)."""
    key = (str(weights), device)
    if key not in _CACHED:
        _CACHED.clear()
        _CACHED[key] = Completer.from_checkpoint(weights, device=device)
    return _CACHED[key]
