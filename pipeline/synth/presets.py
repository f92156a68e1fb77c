"""Presets of the synthetic world and the sensor rig it is rendered with.

A preset says how much is rendered (object / depth-completion drives, odometry sequences); the sensor rig
(:class:`SensorConfig`) comes from ``configs/sensors/kitti_000001_calib.yaml``, a real KITTI calibration copied
as numbers, and the Velodyne HDL-64E pattern. Also the names the world is written under: its folder
(:func:`embedded_root`) and its depth-completion drives (:func:`drive_name`). The indoor world's presets
(:class:`IndoorPreset`, rooms and frames in Ma's NYUv2 layout) sit beside the street presets, under their own
names; ``embedded_root("indoor", seed)`` is its folder.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Optional

import numpy as np

from pipeline.config.core import load_config
from pipeline.errors import ConfigError
from pipeline.kitti.calib import Calib

REPO_ROOT = Path(__file__).resolve().parents[2]
DEFAULT_SENSORS = REPO_ROOT / "configs" / "sensors" / "kitti_000001_calib.yaml"


# ----------------------------------------------------------------------------------------- sensors
@dataclass(frozen=True)
class CalibNumbers:
    """A KITTI object calibration as flat row-major numbers (P0..P3 3x4, R0_rect 3x3, Tr_* 3x4)."""

    P0: tuple[float, ...]
    P1: tuple[float, ...]
    P2: tuple[float, ...]
    P3: tuple[float, ...]
    R0_rect: tuple[float, ...]
    Tr_velo_to_cam: tuple[float, ...]
    Tr_imu_to_velo: tuple[float, ...] = (1.0, 0, 0, 0, 0, 1.0, 0, 0, 0, 0, 1.0, 0)

    def validate(self, prefix: str) -> None:
        sizes = {"P0": 12, "P1": 12, "P2": 12, "P3": 12, "R0_rect": 9, "Tr_velo_to_cam": 12, "Tr_imu_to_velo": 12}
        for name, n in sizes.items():
            if len(getattr(self, name)) != n:
                raise ConfigError(f"expected {n} numbers, got {len(getattr(self, name))}", f"{prefix}.{name}")

    def to_calib(self) -> Calib:
        P = tuple(np.asarray(getattr(self, f"P{i}"), dtype=np.float64).reshape(3, 4) for i in range(4))
        return Calib(P=P, R0_rect=np.asarray(self.R0_rect, dtype=np.float64).reshape(3, 3),  # type: ignore[arg-type]
                     Tr_velo_to_cam=np.asarray(self.Tr_velo_to_cam, dtype=np.float64).reshape(3, 4),
                     Tr_imu_to_velo=np.asarray(self.Tr_imu_to_velo, dtype=np.float64).reshape(3, 4))


@dataclass(frozen=True)
class LidarConfig:
    """A spinning multi-beam LiDAR: two blocks of evenly spaced beams, ``azimuth_steps`` firings a turn."""

    upper_beams: int = field(default=32, metadata={"min": 1})
    upper_top_deg: float = 2.0
    upper_bottom_deg: float = -8.33
    lower_beams: int = field(default=32, metadata={"min": 0})
    lower_top_deg: float = -8.83
    lower_bottom_deg: float = -24.8
    azimuth_steps: int = field(default=2050, metadata={"min": 16, "max": 20000})
    max_range_m: float = field(default=120.0, metadata={"gt": 0})
    min_range_m: float = field(default=2.0, metadata={"min": 0})
    range_noise_m: float = field(default=0.02, metadata={"min": 0, "max": 1})
    dropout: float = field(default=0.02, metadata={"min": 0, "max": 1})
    reflectance_noise: float = field(default=0.03, metadata={"min": 0, "max": 1})

    def elevations_deg(self) -> np.ndarray:
        """(B,) beam elevations [deg], highest first."""
        up = np.linspace(self.upper_top_deg, self.upper_bottom_deg, self.upper_beams)
        lo = np.linspace(self.lower_top_deg, self.lower_bottom_deg, self.lower_beams) if self.lower_beams else []
        return np.concatenate([up, lo])


@dataclass(frozen=True)
class SensorConfig:
    """The rig: a KITTI calibration, image size, camera height above the road and the LiDAR pattern."""

    calib: CalibNumbers
    image_width: int = field(default=1242, metadata={"min": 16})
    image_height: int = field(default=375, metadata={"min": 16})
    camera_height_m: float = field(default=1.65, metadata={"gt": 0})
    lidar: LidarConfig = field(default_factory=LidarConfig)

    @property
    def image_shape(self) -> tuple[int, int]:
        """(H, W) of the images."""
        return self.image_height, self.image_width


def load_sensors(path: Optional[Path] = None) -> SensorConfig:
    """Read the sensor rig YAML (default ``configs/sensors/kitti_000001_calib.yaml``)."""
    return load_config(SensorConfig, path or DEFAULT_SENSORS)


# ----------------------------------------------------------------------------------------- presets
@dataclass(frozen=True)
class SynthPreset:
    """How much one ``pipeline data synth`` call renders.

    Object frames come from drives (each its own street, 10 Hz, about 1 m a frame); a drive renders
    ``frames_per_drive`` object / depth-completion frames plus ``gt_window`` scans either side, which are
    accumulated into the semi-dense ground truth. KITTI accumulates 11 scans (5 either side) and then drops
    returns that disagree with stereo; the synthetic returns are cleaner, so 11 scans give about 28 % of the
    pixels here, 7 scans (``gt_window`` 3) about 19 %, as KITTI's real maps (18-21 % in the samples).
    Train drives give the object train split and depth-completion ``train``, val drives the object val
    split and depth-completion ``val``. Odometry sequence 00 has ``odometry_frames`` frames, the later ones
    ``later_sequence_frames`` (0: as many).
    """

    name: str
    train_drives: int = field(metadata={"min": 1})
    val_drives: int = field(metadata={"min": 1})
    frames_per_drive: int = field(metadata={"min": 1})
    odometry_sequences: int = field(default=2, metadata={"min": 0, "max": 99})
    odometry_frames: int = field(default=500, metadata={"min": 2})
    later_sequence_frames: int = field(default=0, metadata={"min": 0})
    gt_window: int = field(default=3, metadata={"min": 0, "max": 20})
    chunk_frames: int = field(default=25, metadata={"min": 1})
    """Frames per work unit (each unit rebuilds its part of the world; smaller units balance workers)."""

    @property
    def object_frames(self) -> int:
        return (self.train_drives + self.val_drives) * self.frames_per_drive

    def sequence_frames(self, seq: int) -> int:
        """Frames of odometry sequence ``seq``."""
        return self.odometry_frames if seq == 0 or not self.later_sequence_frames else self.later_sequence_frames


PRESETS: dict[str, SynthPreset] = {
    "tiny": SynthPreset("tiny", train_drives=2, val_drives=1, frames_per_drive=4, odometry_sequences=2,
                        odometry_frames=10, chunk_frames=10),
    # sequence 00 is the SLAM demo's (500 frames, as the first 500 poses of KITTI's 00 for --trajectory);
    # 01 gives the vocabulary's images and a second, shorter drive: 250 frames keep the render under 10 min
    "default": SynthPreset("default", train_drives=6, val_drives=2, frames_per_drive=50, odometry_sequences=2,
                           odometry_frames=500, later_sequence_frames=250, chunk_frames=25),
    # a world to validate on, rendered apart from the default's (another seed: other streets, buildings, car
    # models, placements and simulated 2D detections): two val drives as the default's val split, one short
    # train drive (the layout needs a train split) and no odometry
    "valworld": SynthPreset("valworld", train_drives=1, val_drives=2, frames_per_drive=50, odometry_sequences=0,
                            chunk_frames=25),
    # a world to train on beside the default's (data.extra_train_worlds: another seed's streets and everything on
    # them): six train drives of 50 frames as the default's, the one val drive the layouts need, no odometry. A
    # drive's streets depend on the seed and the drive's index only, so trainworld-seed<k> and valworld-seed<k>
    # share their first drives: run detection --worlds refuses a seed its checkpoints trained on
    "trainworld": SynthPreset("trainworld", train_drives=6, val_drives=1, frames_per_drive=50, odometry_sequences=0,
                              chunk_frames=25),
    "large": SynthPreset("large", train_drives=40, val_drives=10, frames_per_drive=80, odometry_sequences=2,
                         odometry_frames=1100, chunk_frames=25),
}


@dataclass(frozen=True)
class OnDemandSequence:
    """An odometry sequence of a character of its own, rendered only when a command asks for it (its part
    ``seqNN`` of the tree), never by the default render, so the rest of the tree does not change.

    ``character``: ``highway`` (open sky, long straight stretches at highway speed, guard rails, sparse poles and
    distant terrain instead of facades) or ``residential_loop`` (low houses, trees, parked cars, a route round a
    block that ends a few metres from its start). ``frames``: how many frames are rendered; ``route_frames``: the
    frames the loop's lap takes (the block is sized for them; None: ``frames``), so that a short sequence can be
    the start of a full lap (the tiny preset's). ``kitti_counterpart``: the real KITTI sequence whose role it
    plays (reports put the paper's figures for that sequence beside its numbers, labelled as KITTI's).
    """

    number: int = field(metadata={"min": 0, "max": 99})
    character: str
    frames: int = field(metadata={"min": 2})
    kitti_counterpart: Optional[str] = None
    route_frames: Optional[int] = None

    @property
    def seq(self) -> str:
        return f"{self.number:02d}"

    @property
    def part(self) -> str:
        """The tree part that renders it (``pipeline data synth --parts seqNN``)."""
        return f"seq{self.number:02d}"


SEQUENCE_CHARACTERS = ("highway", "residential_loop")
#: On-demand sequences per preset, numbered after the preset's own. 02 plays the role of KITTI's 01 (the highway
#: where every depth input fails in the paper's Table 6); 03 of a residential loop such as KITTI's 07. The tiny
#: preset's are 10-frame starts of the same kinds of route (the tests).
ON_DEMAND_SEQUENCES: dict[str, tuple[OnDemandSequence, ...]] = {
    "tiny": (OnDemandSequence(2, "highway", 10, "01"), OnDemandSequence(3, "residential_loop", 10, "07", 250)),
    "default": (OnDemandSequence(2, "highway", 250, "01"), OnDemandSequence(3, "residential_loop", 250, "07")),
    "large": (OnDemandSequence(2, "highway", 1100, "01"), OnDemandSequence(3, "residential_loop", 500, "07")),
}


def on_demand_sequences(preset: SynthPreset) -> dict[str, OnDemandSequence]:
    """``{"02": spec, ...}``: the on-demand sequences of ``preset`` (none for a preset not named here)."""
    specs = ON_DEMAND_SEQUENCES.get(preset.name, ()) if PRESETS.get(preset.name) == preset else ()
    return {s.seq: s for s in specs if s.number >= preset.odometry_sequences}


def get_preset(name: str) -> SynthPreset:
    if name not in PRESETS:
        raise ConfigError(f"unknown synth preset {name!r} (known: {', '.join(PRESETS)})", "preset")
    return PRESETS[name]


@dataclass(frozen=True)
class IndoorPreset:
    """How much the indoor world (``pipeline data synth --preset indoor``) renders: ``train_rooms`` and
    ``val_rooms`` rooms (a room is in one split only), each seen in ``frames_per_room`` frames of a short walk,
    written in Ma's NYUv2 layout (:mod:`pipeline.synth.indoor_writers`)."""

    name: str
    train_rooms: int = field(metadata={"min": 1})
    val_rooms: int = field(metadata={"min": 1})
    frames_per_room: int = field(metadata={"min": 1})

    @property
    def train_frames(self) -> int:
        return self.train_rooms * self.frames_per_room

    @property
    def val_frames(self) -> int:
        return self.val_rooms * self.frames_per_room


INDOOR_PRESETS: dict[str, IndoorPreset] = {
    # as many frames as NYUv2's labelled set (1449), split about 2:1 as the paper splits it: 107 rooms (963
    # frames) to train on, 54 others (486) to validate on. Measured on the 2-core development machine: a room's
    # unit (render, h5 write, statistics) costs 0.26 CPU-s a frame; 12 rooms (108 frames) with --workers 2 took
    # 41.5 s (0.38 s a frame) while a completion training held 1.6 of the 2 cores, so the 1449 frames take about
    # 9 minutes on a busy machine (and, from the CPU time, 3-4 on an idle one): within 10 minutes, so not fewer.
    # 1.07 MB a frame (gzip), 1.55 GB in all.
    "indoor": IndoorPreset("indoor", train_rooms=107, val_rooms=54, frames_per_room=9),
}


def get_indoor_preset(name: str) -> IndoorPreset:
    if name not in INDOOR_PRESETS:
        raise ConfigError(f"unknown indoor preset {name!r} (known: {', '.join(INDOOR_PRESETS)})", "preset")
    return INDOOR_PRESETS[name]


# ----------------------------------------------------------------------------------------- names
#: The date in the synthetic drives' folder names (KITTI's are ``2011_09_26`` and so on).
DRIVE_DATE = "2000_01_01"


def drive_name(drive: int) -> str:
    """Folder name of depth-completion drive ``drive`` (0-based): ``2000_01_01_drive_0001_sync`` for 0."""
    return f"{DRIVE_DATE}_drive_{drive + 1:04d}_sync"


def embedded_root(preset: str = "default", seed: int = 0) -> Path:
    """Folder of the embedded synthetic world (``$DENSELIDAR_DATA_DIR`` or ``data/synth``, then
    ``<preset>-seed<seed>``); relative to the working directory when the base is relative."""
    base = Path(os.environ.get("DENSELIDAR_DATA_DIR", "data/synth"))
    return base / f"{preset}-seed{seed}"
