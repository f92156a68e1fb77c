"""Inputs of the DenseLiDAR unit for one frame, and the training set of random crops.

``prepare_inputs`` is pure (arrays in, arrays out): pseudo depth of the sparse scan, rectification, pseudo GT.
``load_frame`` reads one depth-completion frame (RGB, sparse, GT) and checks that the sizes agree.
``CompletionCrops`` serves the paper's training crops (``crop_w`` x ``crop_h`` below the top ``top_crop``
rows, random horizontal flips) as float32 tensors; RGB in [0, 1], depths in metres. It can keep every frame's
prepared inputs in memory, so that an epoch costs the network only.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from typing import Optional, Sequence

import numpy as np
import torch

from pipeline.completion.pseudo_depth import pseudo_depth, pseudo_gt
from pipeline.completion.rectify import rectify
from pipeline.errors import DataError
from pipeline.kitti.files import read_depth_png, read_image
from pipeline.kitti.layouts import DepthFrame


@dataclass(frozen=True)
class FrameInputs:
    """Full-frame arrays of one frame: RGB (H, W, 3) uint8 and (H, W) float32 depths [m], 0 = no value."""

    rgb: np.ndarray
    sparse: np.ndarray
    sparse_in: np.ndarray  # what the unit sees: rectified (or raw, with rectification off) sparse depth
    pseudo: np.ndarray
    gt: Optional[np.ndarray] = None
    pseudo_gt: Optional[np.ndarray] = None


def prepare_inputs(rgb: np.ndarray, sparse: np.ndarray, gt: Optional[np.ndarray] = None, *,
                   rectification: bool = True, rectify_threshold_m: float = 1.0) -> FrameInputs:
    """Pseudo depth, (optionally) rectified sparse depth and pseudo GT of one frame.

    ValueError unless the arrays share one (H, W): a caller's contract (:func:`load_frame` checks the files).
    """
    if rgb.shape[:2] != sparse.shape or (gt is not None and gt.shape != sparse.shape):
        raise ValueError(f"RGB {rgb.shape[:2]}, sparse {sparse.shape} and GT "
                         f"{None if gt is None else gt.shape} must have the same (H, W)")
    pseudo = pseudo_depth(sparse)
    sparse_in = rectify(sparse, pseudo, rectify_threshold_m) if rectification else sparse
    return FrameInputs(rgb, sparse, sparse_in, pseudo, gt, None if gt is None else pseudo_gt(gt))


def load_frame(frame: DepthFrame, with_gt: bool = True) -> tuple[np.ndarray, np.ndarray, Optional[np.ndarray]]:
    """Read RGB (H, W, 3) uint8, sparse and (if ``with_gt``) GT depth [m] of a frame; sizes must agree."""
    rgb = read_image(frame.rgb)
    sparse = read_depth_png(frame.sparse)
    if rgb.shape[:2] != sparse.shape:
        raise DataError(f"RGB is {rgb.shape[1]}x{rgb.shape[0]} but the sparse depth {frame.sparse} is "
                        f"{sparse.shape[1]}x{sparse.shape[0]}", frame.rgb)
    gt = None
    if with_gt and frame.groundtruth is not None:
        gt = read_depth_png(frame.groundtruth)
        if gt.shape != sparse.shape:
            raise DataError(f"GT is {gt.shape[1]}x{gt.shape[0]} but the sparse depth is "
                            f"{sparse.shape[1]}x{sparse.shape[0]}", frame.groundtruth)
    return rgb, sparse, gt


def to_tensors(inputs: FrameInputs) -> dict[str, torch.Tensor]:
    """(C, H, W) float32 tensors: ``rgb`` in [0, 1], ``sparse``, ``pseudo``, and ``gt`` / ``pseudo_gt`` if present."""
    out = {
        "rgb": torch.from_numpy(np.ascontiguousarray(inputs.rgb.transpose(2, 0, 1))).float().div_(255.0),
        "sparse": torch.from_numpy(np.ascontiguousarray(inputs.sparse_in))[None].float(),
        "pseudo": torch.from_numpy(np.ascontiguousarray(inputs.pseudo))[None].float(),
    }
    if inputs.gt is not None:
        out["gt"] = torch.from_numpy(np.ascontiguousarray(inputs.gt))[None].float()
        out["pseudo_gt"] = torch.from_numpy(np.ascontiguousarray(inputs.pseudo_gt))[None].float()
    return out


def crop_window(shape: tuple[int, int], crop_h: int, crop_w: int, top_crop: int,
                rng: np.random.Generator, path: Optional[os.PathLike | str] = None) -> tuple[int, int]:
    """Random top-left (row, col) of a crop_h x crop_w window lying below the top ``top_crop`` rows.

    DataError (naming ``path``, the frame's file) for a frame too small: its size comes from a user's file.
    """
    H, W = shape
    top = min(top_crop, max(H - crop_h, 0))
    if H - top < crop_h or W < crop_w:
        raise DataError(f"frame {W}x{H} is too small for {crop_w}x{crop_h} crops below row {top_crop}", path)
    return int(rng.integers(top, H - crop_h + 1)), int(rng.integers(0, W - crop_w + 1))


#: bytes a prepared frame keeps per pixel in the input cache: RGB uint8 x 3 and four float32 depth maps
CACHE_BYTES_PER_PIXEL = 3 + 4 * 4


class CompletionCrops(torch.utils.data.Dataset):
    """Random training crops of depth-completion frames: ``crops_per_frame`` per frame and epoch, each with its
    own window and flip (seeded by seed, epoch and sample index, so the same on every run and rank).

    With ``cache_gib`` > 0 and a training set that fits, every frame's prepared inputs are computed once at
    construction (:meth:`fits_cache`) and crops are cut from memory; otherwise each crop reads and prepares
    its frame. Both give the same tensors.
    """

    def __init__(self, frames: Sequence[DepthFrame], crop_h: int, crop_w: int, top_crop: int, *,
                 rectification: bool = True, rectify_threshold_m: float = 1.0, seed: int = 0,
                 crops_per_frame: int = 1, cache_gib: float = 0.0, progress: bool = False):
        frames = [f for f in frames if f.groundtruth is not None]
        if not frames:
            raise DataError("no training frames with ground truth")
        if crops_per_frame < 1:
            raise ValueError(f"crops_per_frame must be >= 1, got {crops_per_frame}")
        self.frames = list(frames)
        self.crop = (crop_h, crop_w, top_crop)
        self.rectification = rectification
        self.rectify_threshold_m = rectify_threshold_m
        self.seed = seed
        self.crops_per_frame = int(crops_per_frame)
        self.epoch = 0
        self._cache: Optional[list[dict[str, torch.Tensor]]] = None
        if cache_gib > 0 and self.fits_cache(cache_gib):
            self._cache = [self._prepared(i) for i in _progress(range(len(self.frames)), progress,
                                                                "preparing training inputs")]

    def fits_cache(self, cache_gib: float) -> bool:
        """Whether the prepared inputs of every frame (sized by the first frame) take at most ``cache_gib``."""
        h, w = read_depth_png(self.frames[0].sparse).shape
        return len(self.frames) * h * w * CACHE_BYTES_PER_PIXEL <= cache_gib * 2 ** 30

    @property
    def cached(self) -> bool:
        return self._cache is not None

    def set_epoch(self, epoch: int) -> None:
        self.epoch = epoch

    def __len__(self) -> int:
        return len(self.frames) * self.crops_per_frame

    def _prepared(self, f: int) -> dict[str, torch.Tensor]:
        rgb, sparse, gt = load_frame(self.frames[f])
        inputs = prepare_inputs(rgb, sparse, gt, rectification=self.rectification,
                                rectify_threshold_m=self.rectify_threshold_m)
        t = to_tensors(inputs)
        # RGB stays uint8 (a quarter of the memory); it is scaled like to_tensors' when cropped
        t["rgb"] = torch.from_numpy(np.ascontiguousarray(inputs.rgb.transpose(2, 0, 1)))
        return t

    def __getitem__(self, i: int) -> dict[str, torch.Tensor]:
        f = i // self.crops_per_frame
        full = self._cache[f] if self._cache is not None else self._prepared(f)
        rng = np.random.default_rng([self.seed, self.epoch, i])
        crop_h, crop_w, top_crop = self.crop
        r, c = crop_window(tuple(full["sparse"].shape[1:]), crop_h, crop_w, top_crop, rng, self.frames[f].sparse)
        flip = bool(rng.integers(2))
        out = {}
        for k, t in full.items():
            t = t[:, r : r + crop_h, c : c + crop_w]
            if k == "rgb":
                t = t.float().div_(255.0)
            out[k] = torch.flip(t, dims=[2]).contiguous() if flip else t.contiguous()
        return out


def _progress(it, enabled: bool, desc: str):
    if not enabled:
        return it
    from tqdm import tqdm

    return tqdm(it, desc=desc, unit="frame")
