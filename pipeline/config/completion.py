"""Config section ``completion``: the DenseLiDAR model, its training and post-processing."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal, Optional

from pipeline.errors import ConfigError


@dataclass(frozen=True)
class CompletionConfig:
    """DenseLiDAR depth completion.

    Model: ``width`` scales every channel count of the DCU (1.0 = the paper's ~48 M parameters). Ablation
    switches: ``rectification`` (feed rectified instead of raw sparse depth), ``structural_loss`` (add
    L_grad + L_SSIM against the pseudo GT, weight ``loss_lambda``), ``residual`` (predict a residual on the
    pseudo depth instead of depth). Training follows the paper: crops ``crop_w`` x ``crop_h`` below the top
    ``top_crop`` rows, horizontal flips, Adam ``lr`` halved every ``lr_step_epochs`` after ``lr_hold_epochs``.
    Post-processing drops predictions farther than a threshold from the pseudo depth (``pp_mode``).
    """

    width: float = field(default=0.125, metadata={"gt": 0, "max": 4})
    rectification: bool = True
    structural_loss: bool = True
    residual: bool = True
    rectify_threshold_m: float = field(default=1.0, metadata={"gt": 0})
    loss_lambda: float = field(default=1.0, metadata={"min": 0})
    # weight [m] of an L1 term added to the L2 depth loss (0: the paper's loss); see configs/completion_default.yaml
    depth_l1_weight_m: float = field(default=0.0, metadata={"min": 0})
    crop_h: int = field(default=256, metadata={"min": 16})
    crop_w: int = field(default=512, metadata={"min": 16})
    top_crop: int = field(default=100, metadata={"min": 0})
    # the GLOBAL batch (the paper's 12): under torchrun each rank loads batch_size // world_size
    # (pipeline.torchutil.per_rank_batch; the remainder is dropped, fewer samples than ranks is an error)
    batch_size: int = field(default=12, metadata={"min": 1})
    epochs: int = field(default=25, metadata={"min": 1})
    lr: float = field(default=1e-3, metadata={"gt": 0})
    lr_hold_epochs: int = field(default=10, metadata={"min": 0})
    lr_step_epochs: int = field(default=5, metadata={"min": 1})
    max_train_frames: Optional[int] = field(default=None, metadata={"min": 1})
    # crops drawn from every training frame per epoch (each its own window and flip)
    crops_per_frame: int = field(default=1, metadata={"min": 1})
    # the last K drives of the train split are held out of training: the learning curve (RMSE / MAE on
    # `holdout_eval_frames` evenly spaced frames of them, every epoch) is measured there, never on val
    holdout_drives: int = field(default=0, metadata={"min": 0})
    # after every epoch the BN running statistics are recomputed over this many batches of training crops
    # (a fixed subset; 0 = keep the running averages), so that the checkpoint's eval-mode unit fits its weights
    bn_recompute_batches: int = field(default=24, metadata={"min": 0})
    holdout_eval_frames: int = field(default=8, metadata={"min": 1})
    # prepared inputs (pseudo depth, rectified sparse, pseudo GT) are computed once and kept in memory when
    # the training set needs at most this much (else per crop, as before): same arrays, no pseudo depth per step
    input_cache_gib: float = field(default=8.0, metadata={"min": 0})
    loader_workers: int = field(default=0, metadata={"min": 0})
    # auto, cpu, cuda or cuda:N; an explicit cuda:N is kept in a plain run and refused under a multi-rank
    # torchrun job, where cuda / auto give each rank cuda:<LOCAL_RANK> (pipeline.torchutil.rank_device)
    device: str = "auto"
    weights: Optional[str] = None
    # the single-DCU baseline (all three designs off; `run ablation --variants baseline`) whose prediction is the
    # `dcu` input of `run detection` and mode `rgbd_dcu` of `run slam` (default: the shipped completion_dcu.pt)
    dcu_weights: Optional[str] = None
    pp_mode: Literal["dynamic", "global", "none"] = "dynamic"
    pp_threshold_m: float = field(default=1.0, metadata={"gt": 0})
    # the physical floor of a prediction [m]: nothing nearer than the LiDAR's minimum range can be measured
    # (the synthetic rig's min_range_m, 2 m; KITTI's nearest GT is farther), so predictions are clipped to it
    min_depth_m: float = field(default=2.0, metadata={"min": 0})

    def validate(self, prefix: str) -> None:
        key = (prefix + "." if prefix else "")
        for name in ("crop_h", "crop_w"):
            if getattr(self, name) % 16:
                raise ConfigError(f"must be divisible by 16, got {getattr(self, name)}", key + name)
        if self.device not in ("auto", "cpu", "cuda") and not self.device.startswith("cuda:"):
            raise ConfigError(f"must be auto, cpu, cuda or cuda:N, got {self.device!r}", key + "device")


# The settings that shape the trained weights. A training state (last.pt) is resumed, and a finished training
# stage reused, only when these match (pipeline.torchutil.resume_state; the trainer adds the seed and the
# training frame list). Left out on purpose:
#   epochs            -- more epochs on the same settings continue the run (the lr schedule does not depend on
#                        the total); the training stage adds it back (COMPLETION_STAGE_KEYS) so that it reruns
#   loader_workers    -- how many processes read the crops; crops and flips are seeded per frame and epoch
#   device            -- where the same arithmetic runs (cpu / which GPU)
#   weights, dcu_weights -- the checkpoints used at inference, not made by training
#   pp_mode, pp_threshold_m -- post-processing of predictions, applied after the network
#   min_depth_m       -- the floor predictions are clipped to at inference (recorded in the checkpoint)
#   holdout_eval_frames -- how many held-out frames the learning curve is measured on (logging only)
#   input_cache_gib   -- whether prepared inputs are kept in memory (the same arrays either way)
COMPLETION_TRAIN_KEYS = ("width", "rectification", "structural_loss", "residual", "rectify_threshold_m",
                         "loss_lambda", "crop_h", "crop_w", "top_crop", "batch_size", "lr", "lr_hold_epochs",
                         "lr_step_epochs", "max_train_frames", "crops_per_frame", "holdout_drives",
                         "bn_recompute_batches", "depth_l1_weight_m")
# What a finished training stage depends on: the training keys and the number of epochs asked for.
COMPLETION_STAGE_KEYS = COMPLETION_TRAIN_KEYS + ("epochs",)
