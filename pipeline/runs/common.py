"""Arguments and data resolution shared by the ``pipeline run|train`` commands.

Every run command takes ``--data PATH`` (default: the embedded synthetic world, rendered on first use) and
``--out DIR`` (default ``results/``), ``--config FILE`` with ``--set key=value`` overrides, and, for per-frame
work, ``--workers N`` and ``--shard i/N``.
"""

from __future__ import annotations

import argparse
import logging
import re
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Mapping, Optional, Sequence

from pipeline.errors import DataError
from pipeline.kitti.layouts import LayoutKind, find_layout
from pipeline.stages import add_frame_args
from pipeline.synth.presets import embedded_root

DEFAULT_OUT = Path("results")
EMBEDDED = "embedded"
TRAIN_WORLD_PRESET = "trainworld"
"""The synth preset of ``data.extra_train_worlds``: train drives only (and the one val drive the layouts need)."""
__all__ = ["DEFAULT_OUT", "EMBEDDED", "TRAIN_WORLD_PRESET", "DataSource", "World", "add_run_args", "embedded_root",
           "refuse_seen_worlds", "resolve_data", "resolve_nyu_data", "resolve_training_data", "trained_worlds"]
log = logging.getLogger("pipeline")


def add_run_args(parser: argparse.ArgumentParser, per_frame: bool = True) -> None:
    """Add the common run arguments to ``parser``."""
    parser.add_argument("--data", default=None, metavar="PATH",
                        help="KITTI tree (a layout or a root holding object/, depth_completion/, odometry/); "
                        "default: the embedded synthetic world, rendered on first use")
    parser.add_argument("--out", type=Path, default=DEFAULT_OUT, metavar="DIR", help="output folder (default results/)")
    parser.add_argument("--config", type=Path, default=None, metavar="FILE", help="experiment YAML (configs/)")
    parser.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                        help="override a config value, e.g. --set completion.rectify_threshold_m=0.5 (repeatable)")
    if per_frame:
        add_frame_args(parser)


@dataclass(frozen=True)
class World:
    """A synthetic world rendered by the project: its preset and seed (``root``: its layout folder, when resolved)."""

    preset: str
    seed: int
    root: Optional[Path] = None

    @property
    def name(self) -> str:
        """``<preset>-seed<seed>``, as its folder (:func:`embedded_root`)."""
        return f"{self.preset}-seed{self.seed}"

    def to_json(self) -> dict:
        return {"preset": self.preset, "seed": int(self.seed)}


@dataclass(frozen=True)
class DataSource:
    """Where a run's data comes from: the layout folder and a label for reports.

    ``world``: the embedded world it is (None for a tree given with ``--data``); ``train_worlds``: the extra train
    worlds (``data.extra_train_worlds``) whose train frames a training adds to the tree's own.
    """

    root: Path
    label: str
    world: Optional[World] = None
    train_worlds: tuple[World, ...] = ()

    @property
    def is_synthetic(self) -> bool:
        return self.label.startswith("synthetic")

    @property
    def train_label(self) -> str:
        """What a training on this source trains on: the label, then the extra train worlds' seeds."""
        if not self.train_worlds:
            return self.label
        return f"{self.label} + trainworlds {', '.join(str(w.seed) for w in self.train_worlds)}"

    def extra_worlds_record(self) -> dict:
        """``{"extra_train_worlds": [seeds]}`` for a stage's identity and results when extra train worlds join the
        training, else ``{}`` (a training without them keeps the identity it had before the key existed)."""
        return {"extra_train_worlds": [w.seed for w in self.train_worlds]} if self.train_worlds else {}

    def trained_worlds_json(self) -> list[dict]:
        """The worlds a training on this source sees, for checkpoint metas (``train_worlds``; empty for a user's
        tree): the embedded world, then the extra train worlds."""
        return [w.to_json() for w in ((self.world,) if self.world else ()) + self.train_worlds]


def resolve_data(data: Optional[str], kind: LayoutKind, preset: str = "default", seed: int = 0,
                 workers: int = 1, extra_parts: tuple[str, ...] = ()) -> DataSource:
    """The ``kind`` layout folder for ``--data`` (None: the embedded world; the part holding ``kind`` is rendered
    if absent, and so are ``extra_parts`` of it, such as the on-demand sequences ``seq02``)."""
    if data is not None and data != EMBEDDED:
        root = find_layout(Path(data), kind)
        label = f"KITTI-layout data at {Path(data).resolve()}"
        marker = Path(data) / "SYNTHETIC.md"
        if marker.is_file() or (root.parent / "SYNTHETIC.md").is_file():
            label = f"synthetic world at {Path(data).resolve()}"
        return DataSource(root, label)
    from pipeline.synth import ensure_world

    # the part of the world this layout lives in: a detection run does not render the odometry sequences
    part = "odometry" if kind == "odometry" else "object"
    world = ensure_world(embedded_root(preset, seed), preset=preset, seed=seed, workers=workers,
                         parts=(part, *extra_parts))
    return DataSource(find_layout(world, kind), f"synthetic world (preset {preset}, seed {seed})",
                      World(preset, int(seed), world))


def resolve_training_data(data: Optional[str], kind: LayoutKind, preset: str = "default", seed: int = 0,
                          extra_train_worlds: Sequence[int] = (), workers: int = 1) -> DataSource:
    """:func:`resolve_data` for a training: on the embedded world, also the ``extra_train_worlds`` (renders of
    preset :data:`TRAIN_WORLD_PRESET`, their object part rendered on first use), as ``train_worlds``.

    On a user's tree (``data`` a path) the extra worlds are dropped with one warning: embedded worlds never join a
    user's training.
    """
    src = resolve_data(data, kind, preset, seed, workers)
    seeds = [int(k) for k in extra_train_worlds]
    if not seeds:
        return src
    if src.world is None:
        log.warning("data.extra_train_worlds %s dropped: they join trainings on the embedded world only, and this "
                    "one trains on %s", seeds, src.label)
        return src
    from pipeline.synth import ensure_world

    worlds = []
    for k in seeds:
        root = ensure_world(embedded_root(TRAIN_WORLD_PRESET, k), preset=TRAIN_WORLD_PRESET, seed=k, workers=workers,
                            parts=("object",))
        worlds.append(World(TRAIN_WORLD_PRESET, k, find_layout(root, kind)))
    return replace(src, train_worlds=tuple(worlds))


_LABEL_WORLD = re.compile(r"^synthetic world \(preset ([\w-]+), seed (\d+)\)")


def trained_worlds(meta: Mapping) -> list[World]:
    """The synthetic worlds a checkpoint trained on, from its meta: ``train_worlds`` (a completion checkpoint's
    meta, or ``extra`` of a detector's), else, for checkpoints made before it was recorded, the embedded world its
    data label names (``synthetic world (preset P, seed S)``); empty for a user's tree."""
    extra = meta.get("extra") if isinstance(meta.get("extra"), Mapping) else {}
    rec = meta.get("train_worlds", extra.get("train_worlds"))
    if rec is not None:
        return [World(str(w["preset"]), int(w["seed"])) for w in rec]
    m = _LABEL_WORLD.match(str(meta.get("data", extra.get("data", ""))))
    return [World(m.group(1), int(m.group(2)))] if m else []


def refuse_seen_worlds(seeds: Sequence[int], checkpoints: Sequence[tuple[Path, Mapping]]) -> None:
    """DataError naming the checkpoint when one of ``checkpoints`` ((path, meta)) trained on a world of one of
    ``seeds``: a drive's streets depend only on the seed and the drive's index, so worlds of one seed share
    streets across presets (valworld-seed<k>'s val drives are drives 1-2 of trainworld-seed<k> and of
    default-seed<k>, both train drives there)."""
    for path, meta in checkpoints:
        for w in trained_worlds(meta):
            if w.seed in seeds:
                raise DataError(f"world seed {w.seed} is not unseen: this checkpoint trained on {w.name} (worlds of "
                                "one seed share their streets); choose other --worlds seeds", path)


def resolve_nyu_data(data: Optional[str], preset: str = "indoor", seed: int = 0, workers: int = 1) -> DataSource:
    """The NYUv2-layout tree for ``--data`` (a labelled ``.mat``, a folder holding it, or Ma's ``nyudepthv2/``);
    None: the embedded indoor world (Ma's layout, synthetic), rendered on first use.

    The label says ``NYUv2`` only for data that is not the project's synthetic world (no ``SYNTHETIC.md`` beside
    it); DataError when ``--data`` holds no NYUv2 layout or ``preset`` is not an indoor preset.
    """
    from pipeline.nyu.layouts import NyuLayout
    from pipeline.synth.presets import INDOOR_PRESETS

    if data is not None and data != EMBEDDED:
        p = Path(data)
        lay = NyuLayout(p)  # DataError when no layout is recognised
        folder = p if p.is_dir() else p.parent
        if (folder / "SYNTHETIC.md").is_file():
            return DataSource(p, f"synthetic indoor world at {p.resolve()} (NYUv2 layout, not NYUv2)")
        what = "labelled file" if lay.kind == "labelled" else "Ma's h5 layout"
        return DataSource(p, f"NYUv2 ({what}) at {p.resolve()}")
    if preset not in INDOOR_PRESETS:
        from pipeline.errors import ConfigError

        raise ConfigError(f"the indoor study's embedded world needs an indoor preset ({', '.join(INDOOR_PRESETS)}), "
                          f"got {preset!r}", "data.synth_preset")
    from pipeline.synth import ensure_indoor

    root = ensure_indoor(embedded_root(preset, seed), preset=preset, seed=seed, workers=workers)
    return DataSource(root, f"synthetic indoor world (preset {preset}, seed {seed}; NYUv2 layout, not NYUv2)")
