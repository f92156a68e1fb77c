"""Training the DenseLiDAR unit (or the single-DCU baseline) on indoor frames: the frame source of
:func:`pipeline.completion.train.train_completion` for the indoor study.

The loop, schedule, precise BN, checkpoints and resume rule are KITTI's; this source supplies the frames'
crops (:class:`~pipeline.completion.indoor_dataset.IndoorCrops`: a log-uniform number of points per crop, so
that ONE model per method serves every sample count of Table 7; the paper does not say how it trained per
count), the held-out frames (the last whole scenes of the train split, at least ``indoor.holdout_frames``;
never val or test) and their learning curve: RMSE [m], REL and delta1 at ``indoor.holdout_samples`` points,
each held-out frame with its fixed draw. The training settings (and so the resume hash) add the indoor keys
(:data:`~pipeline.config.indoor.INDOOR_TRAIN_KEYS`) to KITTI's; the checkpoints record them under ``indoor``
and the method under ``method``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Sequence

import numpy as np
import torch

from pipeline.completion.indoor import METHODS, protocol_frame, score_indoor_frame
from pipeline.completion.indoor_dataset import IndoorCrops, split_holdout_frames
from pipeline.completion.train import HoldoutCurve, evenly_spaced, training_settings
from pipeline.config.completion import CompletionConfig
from pipeline.config.indoor import INDOOR_TRAIN_KEYS, IndoorConfig
from pipeline.torchutil import unwrap

HOLDOUT_KEYS = ("rmse_m", "rel", "delta1")


@dataclass(frozen=True)
class IndoorFrames:
    """Indoor frames (``NyuFrame``) as a :class:`~pipeline.completion.train.FrameSource` (module docstring).

    ``method`` names the unit in the checkpoint and the learning curve; ``protocol`` overrides the config's.
    """

    indoor: IndoorConfig
    method: str = "denselidar"
    protocol: str | None = None

    def __post_init__(self) -> None:
        if self.method not in METHODS:
            raise ValueError(f"method must be one of {METHODS}, got {self.method!r}")

    @property
    def holdout_columns(self) -> tuple[str, ...]:
        return tuple(f"holdout_{k}" for k in HOLDOUT_KEYS)

    @property
    def curve(self) -> HoldoutCurve:
        return HoldoutCurve(column="holdout_rmse_m", baseline_key="rmse_m",
                            ylabel=f"held-out RMSE at {self.indoor.holdout_samples} points [m]",
                            label=self.method, baseline_format="pseudo depth ({:.3f} m)")

    @property
    def settings_indoor(self) -> dict[str, Any]:
        """The indoor training keys with the protocol in force."""
        values = {k: getattr(self.indoor, k) for k in INDOOR_TRAIN_KEYS}
        values["protocol"] = self.protocol or self.indoor.protocol
        return values

    def split(self, frames: Sequence[Any], cfg: CompletionConfig) -> tuple[list, list]:
        frames, held = split_holdout_frames(frames, self.indoor.holdout_frames)
        frames = frames[: cfg.max_train_frames] if cfg.max_train_frames else frames
        return frames, evenly_spaced(held, cfg.holdout_eval_frames)

    def settings(self, cfg: CompletionConfig, seed: int, frames: Sequence[Any]) -> dict[str, Any]:
        return {**training_settings(cfg, seed, [f.name for f in frames]), "indoor": self.settings_indoor}

    def meta(self) -> dict[str, Any]:
        return {"method": self.method, "indoor": dict(self.settings_indoor)}

    def crops(self, frames: Sequence[Any], cfg: CompletionConfig, seed: int, progress: bool) -> IndoorCrops:
        s = self.settings_indoor
        return IndoorCrops(frames, cfg.crop_h, cfg.crop_w, cfg.top_crop, protocol=s["protocol"],
                           samples_min=s["train_samples_min"], samples_max=s["train_samples_max"],
                           max_depth_m=s["max_depth_m"], rectification=cfg.rectification,
                           rectify_threshold_m=cfg.rectify_threshold_m, seed=seed,
                           crops_per_frame=cfg.crops_per_frame, cache_gib=cfg.input_cache_gib, progress=progress)

    def _errors(self, frames: Sequence[Any], predictors: dict, name: str) -> dict[str, float]:
        if not frames:
            return {k: float("nan") for k in HOLDOUT_KEYS}
        n = self.indoor.holdout_samples
        reps = []
        for i, f in enumerate(frames):
            rgb, depth = protocol_frame(*f.read(), self.settings_indoor["protocol"])
            scores = score_indoor_frame(rgb, depth, i, (n,), predictors, self.indoor.max_depth_m, f.path)
            reps.append(scores[name][str(n)])
        return {k: float(np.mean([r[k] for r in reps])) for k in HOLDOUT_KEYS}

    def pseudo_errors(self, frames: Sequence[Any], cfg: CompletionConfig) -> dict[str, float]:
        """The pseudo depth's RMSE [m], REL, delta1 on the held-out frames at ``holdout_samples`` points."""
        return self._errors(frames, {}, "pseudo")

    def model_errors(self, model: torch.nn.Module, meta: dict, frames: Sequence[Any],
                     device: torch.device) -> dict[str, float]:
        """The unit's errors there, as at inference (BN folded, clipped to [min_depth_m, max_depth_m])."""
        from pipeline.completion.infer import Completer

        if not frames:
            return self._errors(frames, {}, "pseudo")
        return self._errors(frames, {self.method: Completer(unwrap(model), meta, device=str(device))}, self.method)

    def describe_pseudo(self, n: int, ref: dict[str, float]) -> str:
        return (f"pseudo depth on the {n} held-out frames at {self.indoor.holdout_samples} points: "
                f"RMSE {ref['rmse_m']:.3f} m, REL {ref['rel']:.3f}, delta1 {ref['delta1']:.3f}")

    def describe_model(self, held: dict[str, float]) -> str:
        return f", held-out RMSE {held['rmse_m']:.3f} m REL {held['rel']:.3f}"
