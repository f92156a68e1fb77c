"""Config section ``detection``: F-PointNet v1 on frustums of sparse LiDAR or completed depth (paper section VI-B).

Model size: ``width`` scales every hidden width (1.0 = the paper's F-PointNet v1), ``n_points`` points per frustum
(the paper's 1024), ``m_points`` object points after masking (the paper's 512). The defaults are the light CPU
model the project ships (width 0.25, 256 / 128 points, three training seeds, at most 40 epochs;
``configs/detection_default.yaml``); the paper-size model is ``width: 1.0``, ``n_points: 1024``, ``m_points: 512``.

Training: Adam ``lr`` multiplied by ``lr_decay`` every ``decay_every`` epochs (floored at ``min_lr``), flip /
shift augmentation, frustums from ground-truth 2D boxes jittered by up to ``jitter`` of the box size,
``augment_per_box`` per box, class-balanced epochs (``class_balance``: a class of n frustums is drawn with
weight n^-class_balance; 0 = every frustum once, 1 = equal class shares). The last ``holdout_frames`` frames of
the train split (by id) are kept out of training: their frustums' class-balanced loss decides when to stop
(no improvement by ``min_delta`` for ``patience`` epochs; ``epochs`` is the cap) and which epoch's weights to
keep. One detector is trained per input and training seed (``seeds``); ``seed`` seeds the data (frustum
jitter and point sampling), the same for every training seed. Frustums: boxes at least ``min_box_height_px`` high; validation frustums need
``min_points`` candidate points. Depth-map inputs use ``dense_policy``: ``sparse_fill`` (the paper's rule: the
scan's points first, filled up to ``n_points`` with depth-map points) or ``pure`` (depth-map points only).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal, Optional

from pipeline.errors import ConfigError

DETECTION_INPUTS = ("sparse", "dense", "dense_pp", "pseudo", "dcu")


@dataclass(frozen=True)
class DetectionConfig:
    """F-PointNet training, frustum extraction and inference settings (see the module docstring)."""

    inputs: tuple[str, ...] = ("sparse", "dense", "dense_pp")
    dense_policy: Literal["sparse_fill", "pure"] = "sparse_fill"
    width: float = field(default=0.25, metadata={"gt": 0, "max": 4})
    n_points: int = field(default=256, metadata={"min": 16})
    m_points: int = field(default=128, metadata={"min": 8})
    epochs: int = field(default=30, metadata={"min": 1})  # the cap; the stopping rule usually ends sooner
    # the GLOBAL batch: under torchrun each rank loads batch_size // world_size, which must stay >= 2 for
    # BatchNorm (pipeline.torchutil.per_rank_batch; the remainder is dropped)
    batch_size: int = field(default=32, metadata={"min": 2})
    lr: float = field(default=1e-3, metadata={"gt": 0})
    lr_decay: float = field(default=0.5, metadata={"gt": 0, "max": 1})
    decay_every: int = field(default=4, metadata={"min": 1})
    min_lr: float = field(default=1e-5, metadata={"min": 0})
    weight_decay: float = field(default=0.0, metadata={"min": 0})
    flip: bool = True
    shift: bool = True
    dropout: float = field(default=0.5, metadata={"min": 0, "max": 0.95})
    jitter: float = field(default=0.1, metadata={"min": 0, "max": 0.5})
    augment_per_box: int = field(default=5, metadata={"min": 1})
    min_box_height_px: float = field(default=25.0, metadata={"min": 0})
    min_points: int = field(default=5, metadata={"min": 1})
    max_train_frames: Optional[int] = field(default=None, metadata={"min": 1})
    class_balance: float = field(default=0.5, metadata={"min": 0, "max": 1})
    # depth inputs: the probability that a training frustum is shown scan-only (detection.train, "fill dropout";
    # at least min_points scan points); no effect on the scan's own frustums
    fill_dropout: float = field(default=0.0, metadata={"min": 0, "max": 1})
    holdout_frames: int = field(default=50, metadata={"min": 0})
    patience: int = field(default=4, metadata={"min": 0})
    min_delta: float = field(default=0.01, metadata={"min": 0, "max": 0.5})
    min_epochs: int = field(default=16, metadata={"min": 1})
    # the stopping rule reads the held-out curve as a trailing mean over this many epochs
    smooth_epochs: int = field(default=3, metadata={"min": 1})
    # the held-out measure the rule reads: box_error (1 - share of boxes at the KITTI IoU) or loss
    stop_on: Literal["box_error", "loss"] = "box_error"
    seeds: tuple[int, ...] = (0, 1, 2)
    seed: int = field(default=0, metadata={"min": 0})
    # auto, cpu, cuda or cuda:N; an explicit cuda:N is kept in a plain run and refused under a multi-rank
    # torchrun job, where cuda / auto give each rank cuda:<LOCAL_RANK> (pipeline.torchutil.rank_device)
    device: str = "auto"
    infer_batch_size: int = field(default=64, metadata={"min": 1})
    # resamples of the paired bootstrap over val frames behind run detection's deltas and claims
    bootstrap_resamples: int = field(default=1000, metadata={"min": 100})
    weights_dir: Optional[str] = None
    # the N study: detectors of sparse / dense_pp at another N (default folder: the shipped
    # pipeline/weights/detection_n1024), evaluated beside the main ones when present
    n_study: bool = True
    n_study_weights: Optional[str] = None
    figure_frames: int = field(default=3, metadata={"min": 0, "max": 50})
    figure_min_score: float = field(default=0.1, metadata={"min": 0, "max": 1})

    def validate(self, prefix: str) -> None:
        key = prefix + "." if prefix else ""
        bad = [i for i in self.inputs if i not in DETECTION_INPUTS]
        if bad or not self.inputs:
            raise ConfigError(f"must be a non-empty list of {list(DETECTION_INPUTS)}, got {list(self.inputs)}",
                              key + "inputs")
        if len(set(self.inputs)) != len(self.inputs):
            raise ConfigError(f"lists an input twice: {list(self.inputs)}", key + "inputs")
        if not self.seeds or len(set(self.seeds)) != len(self.seeds) or any(int(k) < 0 for k in self.seeds):
            raise ConfigError(f"must be a non-empty list of distinct seeds >= 0, got {list(self.seeds)}", key + "seeds")
        if self.m_points > self.n_points:
            raise ConfigError(f"must be <= n_points ({self.n_points}), got {self.m_points}", key + "m_points")
        if self.device not in ("auto", "cpu", "cuda") and not self.device.startswith("cuda:"):
            raise ConfigError(f"must be auto, cpu, cuda or cuda:N, got {self.device!r}", key + "device")
