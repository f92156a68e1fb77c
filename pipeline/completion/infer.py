"""Run a trained DenseLiDAR unit on full frames: pseudo depth, rectification, prediction, post-processing.

Frames of any size are edge-padded (last row and column repeated) at the bottom and right to multiples of 16 for the network and cropped
back, so predictions have the frame's size (as KITTI's GT). Predictions are clipped to [``min_depth_m``,
255 m]: the floor is the nearest depth the sensor can measure (the checkpoint's ``min_depth_m``; 2 m, the LiDAR's
minimum range, for checkpoints that do not record one), the ceiling the largest a KITTI depth PNG holds.

The Python API for completing one's own frames is :meth:`Completer.from_weights` and :meth:`Completer.complete`
(``pipeline.Completer``); :func:`check_frame_arrays` is its boundary check, shared by every backend.
"""

from __future__ import annotations

import dataclasses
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
from pipeline.timing import synced_clock
from pipeline.torchutil import autocast, device_for, eval_mode, load_checkpoint, load_state_strict

MAX_DEPTH_M = 255.0  # the largest depth a KITTI uint16 PNG holds (65535 / 256)
MIN_DEPTH_M = 2.0  # the floor of checkpoints that record none: the LiDAR's minimum range
#: The network's inputs, in the order :meth:`DCU.forward` takes them (also the input names of an exported model).
NETWORK_INPUTS = ("rgb", "sparse", "pseudo")


def check_inference_meta(meta: dict) -> None:
    """ValueError unless the rectification threshold and depth floor of ``meta`` are usable (absent: defaults)."""
    check_threshold(float(meta.get("rectify_threshold_m", 1.0)), "rectify_threshold_m")
    floor = float(meta.get("min_depth_m", MIN_DEPTH_M))
    if not (math.isfinite(floor) and 0 <= floor < MAX_DEPTH_M):
        raise ValueError(f"min_depth_m must be in [0, {MAX_DEPTH_M:g}), got {floor}")


@dataclass(frozen=True)
class Completion:
    """One frame's completion: inputs and the dense prediction before / after post-processing, (H, W) [m]."""

    inputs: FrameInputs
    dense: np.ndarray
    dense_pp: np.ndarray
    seconds: float  # network time (forward pass, with transfers)
    seconds_prepare: float = 0.0  # pseudo depth, rectification, pseudo GT
    seconds_pp: float = 0.0  # post-processing
    K: Optional[np.ndarray] = None  # (3, 3) intrinsics [px] given to Completer.complete; None otherwise

    def points_cam(self, kind: str = "dense_pp") -> np.ndarray:
        """Back-project the ``dense_pp`` (or ``dense``) map through ``K``: (N, 3) float64 points [m] in the camera
        frame (x right, y down, z forward), one per pixel with depth > 0, in row-major pixel order.

        ValueError when the completion carries no ``K`` (made by ``__call__`` rather than :meth:`Completer.complete`).
        """
        if kind not in ("dense", "dense_pp"):
            raise ValueError(f"kind must be 'dense' or 'dense_pp', got {kind!r}")
        if self.K is None:
            raise ValueError("this completion carries no intrinsics K: make it with Completer.complete(rgb, sparse, K)")
        from pipeline.kitti.geometry import depth_map_to_rect

        pts, _ = depth_map_to_rect(getattr(self, kind), np.hstack([self.K, np.zeros((3, 1))]))
        return pts


def check_frame_arrays(rgb: np.ndarray, sparse: np.ndarray, K: np.ndarray) -> np.ndarray:
    """Check the inputs of :meth:`Completer.complete`; return ``K`` as a (3, 3) float64 copy.

    Args:
        rgb: (H, W, 3) uint8 colour image, RGB order.
        sparse: (H, W) float32 sparse depth [m] (camera z), 0 = no return; finite and >= 0.
        K: (3, 3) pin-hole intrinsics [px] of that camera: fx, fy > 0, last row (0, 0, 1), finite.

    Raises:
        TypeError: an input is not a numpy array, or has the wrong dtype.
        ValueError: shapes that are not the expected ones or disagree, or values out of range.
    """
    for name, a in (("rgb", rgb), ("sparse", sparse), ("K", K)):
        if not isinstance(a, np.ndarray):
            raise TypeError(f"{name} must be a numpy array, got {type(a).__name__}")
    if rgb.ndim != 3 or rgb.shape[2] != 3:
        raise ValueError(f"rgb must have shape (H, W, 3), got {tuple(rgb.shape)}")
    if rgb.dtype != np.uint8:
        raise TypeError(f"rgb must be uint8, got {rgb.dtype}")
    if sparse.ndim != 2:
        raise ValueError(f"sparse must have shape (H, W), got {tuple(sparse.shape)}")
    if sparse.dtype != np.float32:
        hint = (" (a KITTI depth PNG holds metres x 256: read it with pipeline.read_depth_png)"
                if sparse.dtype == np.uint16 else "")
        raise TypeError(f"sparse must be float32 metres, got {sparse.dtype}{hint}")
    if sparse.shape != rgb.shape[:2]:
        raise ValueError(f"sparse must have the image's shape (H, W) = {tuple(rgb.shape[:2])}, "
                         f"got {tuple(sparse.shape)}")
    if not np.isfinite(sparse).all():
        raise ValueError(f"sparse holds {int((~np.isfinite(sparse)).sum())} non-finite values (use 0 for no return)")
    if (sparse < 0).any():
        raise ValueError(f"sparse holds negative depths (min {float(sparse.min())} m; use 0 for no return)")
    if K.shape != (3, 3):
        raise ValueError(f"K must have shape (3, 3), got {tuple(K.shape)}")
    K = np.array(K, dtype=np.float64)
    if not np.isfinite(K).all() or not (K[0, 0] > 0 and K[1, 1] > 0) or not np.allclose(K[2], (0, 0, 1)):
        raise ValueError(f"K must be finite intrinsics with fx, fy > 0 and last row (0, 0, 1), got {K.tolist()}")
    return K


def pad_to_multiple(t: torch.Tensor, k: int = DIVISOR) -> torch.Tensor:
    """Pad (B, C, H, W) at the bottom and right, repeating the last row and column, so that H and W are multiples
    of ``k``.

    Edge replication, not zeros: a band of zero depth and black RGB beside the last column is an input the unit
    never met in training (its crops lie inside the frame), and it answered it with errors of metres along the
    right border (on the held-out train drive, 16 frames, the shipped unit's iRMSE was 4.15 1/km with zeros and
    2.97 with replication; the pseudo depth's 3.57).
    """
    H, W = t.shape[-2:]
    return F.pad(t, (0, (-W) % k, 0, (-H) % k), mode="replicate")


class Completer:
    """A DenseLiDAR unit ready for inference, with the settings its checkpoint was trained with."""

    def __init__(self, model: DCU, meta: dict, device: str = "auto", use_autocast: bool = True):
        self.device = device_for(device)
        self.model = model.for_inference().to(self.device)
        self.set_meta(meta)
        self.use_autocast = use_autocast

    def set_meta(self, meta: dict) -> None:
        """Take the inference settings a checkpoint (or a model exported from one) records."""
        self.meta = dict(meta)
        self.rectification = bool(meta.get("rectification", True))
        self.rectify_threshold_m = float(meta.get("rectify_threshold_m", 1.0))
        self.min_depth_m = float(meta.get("min_depth_m", MIN_DEPTH_M))

    @classmethod
    def from_weights(cls, path: os.PathLike | str, device: str = "auto") -> "Completer":
        """Load a DenseLiDAR checkpoint (``.pt``, e.g. the shipped ``pipeline/weights/completion_default.pt``).

        ``device``: ``auto`` (CUDA when available), ``cpu``, ``cuda`` or ``cuda:N``. Raises DataError naming the
        file when it is missing or not a completion checkpoint. (An exported ``.onnx`` is loaded by
        :func:`pipeline.completion.backends.load_completer` with ``backend="onnxruntime"``.)
        """
        return cls.from_checkpoint(path, device=device)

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
            check_inference_meta(meta)
        except (ValueError, TypeError, DataError) as e:
            raise DataError(f"checkpoint meta is not usable ({e})", path) from None
        load_state_strict(model, state, path)
        return cls(model, meta, device)

    @staticmethod
    def network_inputs(inputs: FrameInputs) -> list[torch.Tensor]:
        """The network's inputs on the CPU, edge-padded to multiples of 16: RGB (1, 3, H', W') in [0, 1], the sparse
        depth the unit sees and the pseudo depth (1, 1, H', W') [m], in :data:`NETWORK_INPUTS` order."""
        t = to_tensors(inputs)
        return [pad_to_multiple(t[k][None]) for k in NETWORK_INPUTS]

    def clip_depth(self, pred: np.ndarray) -> np.ndarray:
        """A raw prediction [m] clipped to [``min_depth_m``, 255 m], float32."""
        return np.clip(pred, self.min_depth_m, MAX_DEPTH_M).astype(np.float32)

    def predict(self, inputs: FrameInputs) -> tuple[np.ndarray, float]:
        """Dense depth (H, W) float32 [m] for prepared inputs, and the network seconds."""
        args = self.network_inputs(inputs)
        H, W = inputs.sparse.shape
        # explicit syncs around the clock reads (pipeline.timing): no earlier queued work counts, none is missed
        t0 = synced_clock(self.device)
        with eval_mode(self.model), autocast(self.device, self.use_autocast):
            out = self.model(*[a.to(self.device) for a in args])
        pred = out[0, 0, :H, :W].float().cpu().numpy()
        seconds = synced_clock(self.device) - t0
        return self.clip_depth(pred), seconds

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

    def complete(self, rgb: np.ndarray, sparse: np.ndarray, K: np.ndarray, pp_threshold=DYNAMIC) -> Completion:
        """Complete one frame of one's own camera.

        Args:
            rgb: (H, W, 3) uint8 colour image, RGB order.
            sparse: (H, W) float32 sparse depth [m] (camera z; 0 = no return), aligned with ``rgb``; from a scan,
                :func:`pipeline.project_scan`.
            K: (3, 3) intrinsics [px] of the camera. The unit itself is intrinsics-free (pseudo depth,
                rectification and the network see pixels and metres only), so ``K`` does not change the depth:
                it is checked and kept on the result, whose :meth:`Completion.points_cam` back-projects with it.
            pp_threshold: post-processing threshold (``"dynamic"``, the paper's range bands; a float [m]; None).

        Returns:
            :class:`Completion` with ``dense`` and ``dense_pp`` (H, W) float32 [m] (0 where post-processing
            removed a pixel), the prepared ``inputs`` (``pseudo``, rectified ``sparse_in``) and ``K``.

        Raises:
            TypeError, ValueError: inputs of the wrong type, dtype or shape (the message says expected vs actual),
                non-finite or negative depths, or unusable ``K``.
        """
        K = check_frame_arrays(rgb, sparse, K)
        return dataclasses.replace(self(rgb, sparse, pp_threshold=pp_threshold), K=K)
