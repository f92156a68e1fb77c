"""The root experiment config: which data, where outputs go, and one section per stage."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Optional

from pipeline.config.completion import CompletionConfig
from pipeline.config.detection import DetectionConfig
from pipeline.config.slam import SlamConfig


@dataclass(frozen=True)
class DataConfig:
    """Where the input data lives.

    ``root`` is a KITTI tree (holding ``object/``, ``depth_completion/`` or ``odometry/``, or one of those
    layouts itself); None means the embedded synthetic world, generated on first use with ``synth_preset``.
    """

    root: Optional[str] = None
    synth_preset: str = "default"
    synth_seed: int = field(default=0, metadata={"min": 0})


@dataclass(frozen=True)
class RunConfig:
    """How per-frame stages execute: worker processes and the shard ``index/count`` of the frames to do."""

    workers: int = field(default=1, metadata={"min": 1, "max": 256})
    shard_index: int = field(default=0, metadata={"min": 0})
    shard_count: int = field(default=1, metadata={"min": 1})
    seed: int = field(default=0, metadata={"min": 0})

    def validate(self, prefix: str) -> None:
        from pipeline.errors import ConfigError

        if self.shard_index >= self.shard_count:
            raise ConfigError(f"must be < shard_count ({self.shard_count}), got {self.shard_index}",
                              f"{prefix}.shard_index" if prefix else "shard_index")


@dataclass(frozen=True)
class ExperimentConfig:
    """One experiment. Sections for the later stages are added by their modules."""

    name: str = "experiment"
    data: DataConfig = field(default_factory=DataConfig)
    run: RunConfig = field(default_factory=RunConfig)
    completion: CompletionConfig = field(default_factory=CompletionConfig)
    slam: SlamConfig = field(default_factory=SlamConfig)
    detection: DetectionConfig = field(default_factory=DetectionConfig)
