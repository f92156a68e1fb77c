"""The indoor training set: random crops of NYUv2-layout frames, each with its own number of sampled points.

Frames are anything with ``name``, ``path`` and ``read()`` returning RGB (480, 640, 3) uint8 and depth
(480, 640) float32 metres (:class:`pipeline.nyu.layouts.NyuFrame`); the protocol's geometry
(:func:`pipeline.completion.indoor.protocol_frame`) is applied after reading. A sample ``i`` of epoch ``e``
draws, from ``rng([seed, e, i])``: its number of points N, log-uniform in [``samples_min``, ``samples_max``];
its crop window and flip; the seed of its N pixels. The points are drawn over the whole frame and the pseudo
depth is made on the whole frame, as at evaluation, before the crop is cut: a count means the same density in
training and in the tables. Tensors as :func:`pipeline.completion.dataset.to_tensors` (RGB in [0, 1], depths
(1, h, w) metres, ``pseudo_gt`` the dense GT).
"""

from __future__ import annotations

from typing import Any, Optional, Sequence

import numpy as np
import torch

from pipeline.completion.dataset import FrameInputs, crop_window, to_tensors
from pipeline.completion.indoor import log_uniform_count, prepare_indoor_inputs, protocol_frame, sample_frame_points
from pipeline.errors import DataError

#: bytes a frame keeps in the cache per pixel: RGB uint8 x 3 and the float32 depth
CACHE_BYTES_PER_PIXEL = 3 + 4
PROTOCOL_HW = {"paper": (480, 640), "ma": (228, 304)}


def frame_group(name: str) -> str:
    """The group a frame is held out with: its scene (``<scene>/<n>``, Ma's layout), else the frame itself."""
    return name.split("/", 1)[0] if "/" in name else name


def split_holdout_frames(frames: Sequence[Any], n: int) -> tuple[list, list]:
    """(training frames, held-out frames): whole groups (:func:`frame_group`) from the end of ``frames`` until at
    least ``n`` frames are held out; none with ``n`` 0. DataError when nothing would be left to train on."""
    frames = list(frames)
    if n <= 0:
        return frames, []
    cut = len(frames)
    while cut > 0 and len(frames) - cut < n:
        g = frame_group(frames[cut - 1].name)
        while cut > 0 and frame_group(frames[cut - 1].name) == g:
            cut -= 1
    if cut == 0:
        raise DataError(f"indoor.holdout_frames {n} leaves nothing to train on: the train split has "
                        f"{len(frames)} frame(s)")
    return frames[:cut], frames[cut:]


class IndoorCrops(torch.utils.data.Dataset):
    """Random training crops of indoor frames with per-sample point counts (module docstring).

    With ``cache_gib`` > 0 and frames that fit, every frame is read once at construction (RGB and depth after
    the protocol) and crops are cut from memory; otherwise each sample reads its frame. Both give the same tensors.
    """

    def __init__(self, frames: Sequence[Any], crop_h: int, crop_w: int, top_crop: int = 0, *,
                 protocol: str = "paper", samples_min: int = 100, samples_max: int = 10000,
                 max_depth_m: float = 10.0, rectification: bool = True, rectify_threshold_m: float = 1.0,
                 seed: int = 0, crops_per_frame: int = 1, cache_gib: float = 0.0, progress: bool = False):
        if not frames:
            raise DataError("no indoor training frames")
        if crops_per_frame < 1:
            raise ValueError(f"crops_per_frame must be >= 1, got {crops_per_frame}")
        if protocol not in PROTOCOL_HW:
            raise ValueError(f"protocol must be one of {tuple(PROTOCOL_HW)}, got {protocol!r}")
        if not 1 <= samples_min <= samples_max:
            raise ValueError(f"need 1 <= samples_min <= samples_max, got {samples_min}, {samples_max}")
        self.frames = list(frames)
        self.crop = (crop_h, crop_w, top_crop)
        self.protocol = protocol
        self.samples = (int(samples_min), int(samples_max))
        self.max_depth_m = float(max_depth_m)
        self.rectification = rectification
        self.rectify_threshold_m = rectify_threshold_m
        self.seed = seed
        self.crops_per_frame = int(crops_per_frame)
        self.epoch = 0
        self._cache: Optional[list[tuple[np.ndarray, np.ndarray]]] = None
        h, w = PROTOCOL_HW[protocol]
        if cache_gib > 0 and len(self.frames) * h * w * CACHE_BYTES_PER_PIXEL <= cache_gib * 2 ** 30:
            it = range(len(self.frames))
            if progress:
                from tqdm import tqdm

                it = tqdm(it, desc="reading indoor training frames", unit="frame")
            self._cache = [self._read(f) for f in it]

    @property
    def cached(self) -> bool:
        return self._cache is not None

    def set_epoch(self, epoch: int) -> None:
        self.epoch = epoch

    def __len__(self) -> int:
        return len(self.frames) * self.crops_per_frame

    def _read(self, f: int) -> tuple[np.ndarray, np.ndarray]:
        rgb, depth = self.frames[f].read()
        return protocol_frame(rgb, depth, self.protocol)

    def sample(self, i: int) -> tuple[FrameInputs, tuple[int, int], bool, int]:
        """Sample ``i`` of the current epoch before cropping: full-frame inputs, crop corner, flip, N points."""
        f = i // self.crops_per_frame
        rgb, depth = self._cache[f] if self._cache is not None else self._read(f)
        rng = np.random.default_rng([self.seed, self.epoch, i])
        n = log_uniform_count(rng, *self.samples)
        crop_h, crop_w, top_crop = self.crop
        corner = crop_window(depth.shape, crop_h, crop_w, top_crop, rng, self.frames[f].path)
        flip = bool(rng.integers(2))
        sparse = sample_frame_points(depth, n, int(rng.integers(2 ** 63)), self.max_depth_m, self.frames[f].path)
        inputs = prepare_indoor_inputs(rgb, sparse, depth, rectification=self.rectification,
                                       rectify_threshold_m=self.rectify_threshold_m, max_depth_m=self.max_depth_m)
        return inputs, corner, flip, n

    def __getitem__(self, i: int) -> dict[str, torch.Tensor]:
        inputs, (r, c), flip, _ = self.sample(i)
        crop_h, crop_w, _ = self.crop
        win = (slice(r, r + crop_h), slice(c, c + crop_w))
        cut = FrameInputs(*(None if a is None else np.ascontiguousarray(a[win]) for a in
                            (inputs.rgb, inputs.sparse, inputs.sparse_in, inputs.pseudo, inputs.gt, inputs.pseudo_gt)))
        out = {}
        for k, t in to_tensors(cut).items():
            out[k] = torch.flip(t, dims=[2]).contiguous() if flip else t
        return out
