"""Arguments and data resolution shared by the ``pipeline run|train`` commands.

Every run command takes ``--data PATH`` (default: the embedded synthetic world, rendered on first use) and
``--out DIR`` (default ``results/``), ``--config FILE`` with ``--set key=value`` overrides, and, for per-frame
work, ``--workers N`` and ``--shard i/N``.
"""

from __future__ import annotations

import argparse
from dataclasses import dataclass
from pathlib import Path
from typing import Optional

from pipeline.kitti.layouts import LayoutKind, find_layout
from pipeline.stages import add_frame_args
from pipeline.synth.presets import embedded_root

DEFAULT_OUT = Path("results")
EMBEDDED = "embedded"
__all__ = ["DEFAULT_OUT", "EMBEDDED", "DataSource", "add_run_args", "embedded_root", "resolve_data", "resolve_nyu_data"]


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
class DataSource:
    """Where a run's data comes from: the layout folder and a label for reports."""

    root: Path
    label: str

    @property
    def is_synthetic(self) -> bool:
        return self.label.startswith("synthetic")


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
    return DataSource(find_layout(world, kind), f"synthetic world (preset {preset}, seed {seed})")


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
