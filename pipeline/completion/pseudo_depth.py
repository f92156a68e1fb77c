"""Pseudo dense depth by IP-Basic morphology (Ku et al., CRV 2018), as DenseLiDAR uses it.

The fill works on inverted depth ``max_depth_m - d`` so that a grey-scale dilation (a max filter) spreads
the *nearest* depth into empty pixels. Steps of the fast fill (``multiscale=False``), on float32 metres:

1. invert valid depths (``0.1 < d < max_depth_m - 0.1``) as ``max_depth_m - d``; others become 0 (empty);
2. dilate with the 5x5 diamond (L1 radius 2);
3. morphological close with a full 5x5;
4. fill still-empty pixels (< 0.1) from a full 7x7 dilation;
5. optionally (``extrapolate``) extend each column's top value up to row 0, then fill still-empty
   pixels from a full 31x31 dilation;
6. median blur 5 (``median``);
7. Gaussian 5x5 (OpenCV with sigma 0: the binomial [1 4 6 4 1] / 16) or bilateral (5, 1.5, 2.0), written
   to valid pixels only;
8. invert back; pixels that stayed empty are 0.

The multi-scale variant replaces step 2 by three dilations of the depth bins (<= 15 m with a 7x7 cross,
15-30 m with a 5x5 cross, > 30 m with a 3x3 cross), combined far to near so that nearer bins win; the
other steps are the fast fill's. (IP-Basic's own ``fill_in_multiscale`` adds further masked hole fills
and a top mask; this is the variant as the project's reference describes it.)

Two details differ from IP-Basic's code, both for inputs it does not handle: depths at or beyond
``max_depth_m - 0.1`` are ignored (IP-Basic would invert them to values <= 0.1 and leave them as tiny or
negative outputs), and the bilateral filter, like the Gaussian, is written to valid pixels only (IP-Basic
writes it everywhere, which leaves values of ~1e-21 in empty pixels).

Hot path: :class:`IPBasicFill` keeps its scratch buffers for one image size and runs every step through
OpenCV with ``dst=`` (and masked copies instead of NumPy fancy indexing); :func:`pseudo_depth` keeps one
filler per thread, image size and configuration.
"""

from __future__ import annotations

import threading
from dataclasses import dataclass
from typing import Optional

import cv2
import numpy as np

from pipeline.errors import ConfigError

#: Kernels of the fill (uint8 structuring elements).
DIAMOND_KERNEL_5 = np.array([[0, 0, 1, 0, 0],
                             [0, 1, 1, 1, 0],
                             [1, 1, 1, 1, 1],
                             [0, 1, 1, 1, 0],
                             [0, 0, 1, 0, 0]], np.uint8)
FULL_KERNEL_5 = np.ones((5, 5), np.uint8)
FULL_KERNEL_7 = np.ones((7, 7), np.uint8)
FULL_KERNEL_31 = np.ones((31, 31), np.uint8)
CROSS_KERNEL_3 = cv2.getStructuringElement(cv2.MORPH_CROSS, (3, 3))
CROSS_KERNEL_5 = cv2.getStructuringElement(cv2.MORPH_CROSS, (5, 5))
CROSS_KERNEL_7 = cv2.getStructuringElement(cv2.MORPH_CROSS, (7, 7))

#: Multi-scale depth bins [m]: (upper edge, kernel), nearest first; the last bin is open-ended.
MULTISCALE_BINS = ((15.0, CROSS_KERNEL_7), (30.0, CROSS_KERNEL_5), (np.inf, CROSS_KERNEL_3))

EMPTY_BELOW = 0.1  # an inverted value (or input depth) at or below this is "no value", as in IP-Basic
BLURS = ("gaussian", "bilateral", "none")


@dataclass(frozen=True)
class FillConfig:
    """Settings of the IP-Basic fill.

    Attributes:
        multiscale: use the multi-scale binned dilation instead of the 5x5 diamond.
        extrapolate: extend each column's top value upward and fill the rest from a 31x31 dilation.
        median: apply the 5x5 median blur (IP-Basic always does; off only for inspecting the kernels).
        blur: ``"gaussian"`` (5x5), ``"bilateral"`` (d 5, sigma colour 1.5 m, sigma space 2.0 px) or ``"none"``.
        max_depth_m: inversion offset [m]; input depths at or beyond ``max_depth_m - 0.1`` are ignored.
    """

    multiscale: bool = False
    extrapolate: bool = True
    median: bool = True
    blur: str = "gaussian"
    max_depth_m: float = 100.0

    def __post_init__(self) -> None:
        if self.blur not in BLURS:
            raise ConfigError(f"blur must be one of {BLURS}, got {self.blur!r}", "blur")
        if not (np.isfinite(self.max_depth_m) and self.max_depth_m > 1.0):
            raise ConfigError(f"max_depth_m must be a finite value > 1 m, got {self.max_depth_m}", "max_depth_m")


#: The configuration DenseLiDAR's pseudo depth and pseudo GT use here: fast fill, extrapolation, Gaussian.
PAPER_FILL = FillConfig()


def _check_depth(depth_m: np.ndarray, name: str) -> np.ndarray:
    """Return ``depth_m`` as a C-contiguous float32 (H, W) array; TypeError for a wrong type or dtype, ValueError
    for a wrong shape (a caller's contract: depth files are checked by their readers)."""
    if not isinstance(depth_m, np.ndarray):
        raise TypeError(f"{name} must be an (H, W) numpy depth map in metres, got {type(depth_m).__name__}")
    if depth_m.ndim != 2:
        raise ValueError(f"{name} must be an (H, W) depth map in metres, got shape {depth_m.shape}")
    if not np.issubdtype(depth_m.dtype, np.floating):
        raise TypeError(f"{name} must be float depth in metres (float32), got dtype {depth_m.dtype}")
    if depth_m.shape[0] < 1 or depth_m.shape[1] < 1:
        raise ValueError(f"{name} must not be empty, got shape {depth_m.shape}")
    return np.ascontiguousarray(depth_m, dtype=np.float32)


class IPBasicFill:
    """IP-Basic fill for one image size, reusing its scratch buffers between calls (not thread-safe).

    Args:
        shape: (H, W) of the depth maps it will fill.
        config: fill settings.
    """

    def __init__(self, shape: tuple[int, int], config: FillConfig = PAPER_FILL):
        H, W = int(shape[0]), int(shape[1])
        self.shape = (H, W)
        self.config = config
        self._a = np.empty((H, W), np.float32)  # inverted working map
        self._b = np.empty((H, W), np.float32)  # second working map
        self._m = np.empty((H, W), np.uint8)  # 0 / 255 mask
        self._m2 = np.empty((H, W), np.uint8)
        self._rows = np.arange(H, dtype=np.int16 if H < 2**15 else np.int32)[:, None]  # int16 compares 10x faster
        self._cols = np.arange(W)
        self._above = np.empty((H, W), bool)
        if config.multiscale:
            self._bin = np.empty((H, W), np.float32)
            self._bin_dil = np.empty((H, W), np.float32)

    def __call__(self, depth_m: np.ndarray, out: Optional[np.ndarray] = None) -> np.ndarray:
        """Fill a sparse (H, W) depth map [m] (0 = no value); returns the dense float32 map [m], 0 where empty.

        ``out`` (float32, (H, W), not aliasing the input) receives the result when given.
        """
        d = _check_depth(depth_m, "depth")
        if d.shape != self.shape:
            raise ValueError(f"depth map shape must be {self.shape} (this filler's size), got {d.shape}")
        if out is None:
            out = np.empty(self.shape, np.float32)
        elif out.dtype != np.float32:
            raise TypeError(f"out must be a float32 array, got dtype {out.dtype}")
        elif out.shape != self.shape or not out.flags.c_contiguous:
            raise ValueError(f"out must be a C-contiguous array of shape {self.shape}, got shape {out.shape}"
                             f"{'' if out.flags.c_contiguous else ' (not C-contiguous)'}")
        cfg = self.config
        a, b, m = self._a, self._b, self._m
        top = cfg.max_depth_m

        # 1. invert valid depths; everything else is 0
        cv2.compare(d, EMPTY_BELOW, cv2.CMP_GT, dst=m)
        cv2.compare(d, top - EMPTY_BELOW, cv2.CMP_LT, dst=self._m2)
        cv2.bitwise_and(m, self._m2, dst=m)
        a.fill(0.0)
        cv2.subtract(top, d, dst=a, mask=m)

        # 2. spread: diamond dilation, or the binned multi-scale dilation (a -> b)
        if cfg.multiscale:
            self._multiscale_dilate(d, a, b)
        else:
            cv2.dilate(a, DIAMOND_KERNEL_5, dst=b)

        # 3. small hole closing (b -> a); 4. fill empty pixels from a 7x7 dilation
        cv2.morphologyEx(b, cv2.MORPH_CLOSE, FULL_KERNEL_5, dst=a)
        cv2.dilate(a, FULL_KERNEL_7, dst=b)
        cv2.compare(a, EMPTY_BELOW, cv2.CMP_LT, dst=m)
        cv2.copyTo(b, m, dst=a)

        # 5. column extrapolation and large fill
        if cfg.extrapolate:
            self._extrapolate(a)
            self._large_fill(a)

        # 6. median (a -> b)
        if cfg.median:
            cv2.medianBlur(a, 5, dst=b)
        else:
            np.copyto(b, a)

        # 7. blur written to valid pixels only (a is scratch); result in b
        if cfg.blur != "none":
            cv2.compare(b, EMPTY_BELOW, cv2.CMP_GT, dst=m)
            if cfg.blur == "gaussian":
                cv2.GaussianBlur(b, (5, 5), 0, dst=a)
            else:
                cv2.bilateralFilter(b, 5, 1.5, 2.0, dst=a)
            cv2.copyTo(a, m, dst=b)

        # 8. invert back
        cv2.compare(b, EMPTY_BELOW, cv2.CMP_GT, dst=m)
        out.fill(0.0)
        cv2.subtract(top, b, dst=out, mask=m)
        return out

    def _multiscale_dilate(self, d: np.ndarray, a: np.ndarray, b: np.ndarray) -> None:
        """Binned dilation of the inverted map ``a`` into ``b``, far bins first so that near bins overwrite them."""
        np.copyto(b, a)
        lower = EMPTY_BELOW
        bins = []
        for upper, kernel in MULTISCALE_BINS:
            bins.append((lower, upper, kernel))
            lower = upper
        for lower, upper, kernel in reversed(bins):
            # bin mask on the input depth: lower < d <= upper, and the pixel was valid (a > 0)
            cv2.compare(d, lower, cv2.CMP_GT, dst=self._m)
            if np.isfinite(upper):
                cv2.compare(d, upper, cv2.CMP_LE, dst=self._m2)
                cv2.bitwise_and(self._m, self._m2, dst=self._m)
            cv2.compare(a, 0.0, cv2.CMP_GT, dst=self._m2)
            cv2.bitwise_and(self._m, self._m2, dst=self._m)
            self._bin.fill(0.0)
            cv2.copyTo(a, self._m, dst=self._bin)
            cv2.dilate(self._bin, kernel, dst=self._bin_dil)
            cv2.compare(self._bin_dil, EMPTY_BELOW, cv2.CMP_GT, dst=self._m)
            cv2.copyTo(self._bin_dil, self._m, dst=b)

    def _extrapolate(self, a: np.ndarray) -> None:
        """Give the pixels above each column's topmost valid pixel that pixel's value (columns without one stay)."""
        valid = self._above
        np.greater(a, EMPTY_BELOW, out=valid)
        top_row = np.argmax(valid, axis=0)  # 0 for a column without a valid pixel: nothing to extend
        R = int(top_row.max())
        if R == 0:
            return
        top_val = a[top_row, self._cols]
        above = valid[:R]  # reuse the buffer: rows above the top, all empty (0) by definition
        np.less(self._rows[:R], top_row.astype(self._rows.dtype), out=above)
        np.copyto(a[:R], top_val, where=above)

    def _large_fill(self, a: np.ndarray) -> None:
        """Fill pixels still empty from a 31x31 dilation, computed only around them (exact: a window of 15)."""
        m = self._m
        cv2.compare(a, EMPTY_BELOW, cv2.CMP_LT, dst=m)
        x, y, w, h = cv2.boundingRect(m)
        if w == 0 or h == 0:
            return
        H, W = self.shape
        r = FULL_KERNEL_31.shape[0] // 2
        y0, y1, x0, x1 = max(0, y - r), min(H, y + h + r), max(0, x - r), min(W, x + w + r)
        src = a[y0:y1, x0:x1]
        dil = self._b[y0:y1, x0:x1]
        cv2.dilate(src, FULL_KERNEL_31, dst=dil)
        cv2.copyTo(dil, m[y0:y1, x0:x1], dst=src)


_local = threading.local()


def _filler(shape: tuple[int, int], config: FillConfig) -> IPBasicFill:
    cache = getattr(_local, "fillers", None)
    if cache is None:
        cache = _local.fillers = {}
    key = (shape, config)
    f = cache.get(key)
    if f is None:
        if len(cache) >= 8:  # a few sizes at most in practice; bound the memory kept per thread
            cache.clear()
        f = cache[key] = IPBasicFill(shape, config)
    return f


def pseudo_depth(sparse_m: np.ndarray, config: FillConfig = PAPER_FILL,
                 out: Optional[np.ndarray] = None) -> np.ndarray:
    """Pseudo dense depth (H, W) float32 [m] of a sparse LiDAR depth map (H, W) [m] (0 = no value).

    Does not modify ``sparse_m``; pixels the fill cannot reach are 0. See the module docstring for the steps.
    """
    d = _check_depth(sparse_m, "sparse depth")
    return _filler(d.shape, config)(d, out=out)


def pseudo_gt(gt_m: np.ndarray, config: FillConfig = PAPER_FILL, out: Optional[np.ndarray] = None) -> np.ndarray:
    """Pseudo ground truth (H, W) float32 [m]: the same fill as :func:`pseudo_depth`, on the sparse GT [m]."""
    d = _check_depth(gt_m, "ground-truth depth")
    return _filler(d.shape, config)(d, out=out)
