"""The root experiment config: which data, where outputs go, and one section per stage."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Optional

from pipeline.config.completion import CompletionConfig
from pipeline.config.detection import DetectionConfig
from pipeline.config.indoor import IndoorConfig
from pipeline.config.slam import SlamConfig
from pipeline.errors import ConfigError


@dataclass(frozen=True)
class DataConfig:
    """Where the input data lives.

    ``root`` is a KITTI tree (holding ``object/``, ``depth_completion/`` or ``odometry/``, or one of those
    layouts itself); None means the embedded synthetic world, generated on first use with ``synth_preset``.

    ``extra_train_worlds``: seeds of renders of the synth preset ``trainworld`` whose train frames join the
    embedded world's in ``train completion`` and ``train detection`` (rendered on first use); the held-out frames
    stay the embedded world's. Distinct seeds >= 0, none of them ``synth_seed`` (a trainworld of the embedded
    world's seed would repeat its streets, its val drive included). Dropped, with a warning, for a KITTI tree
    (``root`` or ``--data``): embedded worlds never join a user's training.
    """

    root: Optional[str] = None
    synth_preset: str = "default"
    synth_seed: int = field(default=0, metadata={"min": 0})
    extra_train_worlds: tuple[int, ...] = field(default=(), metadata={"min": 0})

    def validate(self, prefix: str) -> None:
        key = (prefix + "." if prefix else "") + "extra_train_worlds"
        seeds = list(self.extra_train_worlds)
        if len(set(seeds)) != len(seeds):
            raise ConfigError(f"lists a world seed twice: {seeds}", key)
        if self.synth_seed in seeds:
            raise ConfigError(f"lists the embedded world's own seed {self.synth_seed} (data.synth_seed): its "
                              "trainworld would repeat the embedded world's streets", key)


@dataclass(frozen=True)
class RunConfig:
    """Settings of a run as a whole: the random seed of training.

    Worker processes and shards are command-line arguments (``--workers N``, ``--shard i/N``), not config keys:
    they say how a run is split, not what it computes, so they stay out of the config and its hashes.
    """

    seed: int = field(default=0, metadata={"min": 0})


@dataclass(frozen=True)
class ExperimentConfig:
    """One experiment. Sections for the later stages are added by their modules."""

    name: str = "experiment"
    data: DataConfig = field(default_factory=DataConfig)
    run: RunConfig = field(default_factory=RunConfig)
    completion: CompletionConfig = field(default_factory=CompletionConfig)
    slam: SlamConfig = field(default_factory=SlamConfig)
    detection: DetectionConfig = field(default_factory=DetectionConfig)
    indoor: IndoorConfig = field(default_factory=IndoorConfig)
