"""The on-demand sequences (02 highway, 03 residential loop): rendered only when asked for, into the same tree,
with the character each claims, and without changing a byte of what the world rendered before."""

from __future__ import annotations

import hashlib
import json
import shutil
from pathlib import Path

import numpy as np
import pytest

from pipeline.errors import DataError
from pipeline.kitti import files as kfiles
from pipeline.synth import writers
from pipeline.synth.figure import FIGURE
from pipeline.synth.presets import get_preset, on_demand_sequences
from pipeline.synth.render import on_demand_setup
from pipeline.synth.writers import MANIFEST, render_world

TINY_SEED0_DIGEST = "011789bdd1e8699e7f50de209f9988c20cc36cc39e590b0253dc4f8408357279"
"""sha256 over the lines ``<path> <sha256>`` (sorted paths) of the 185 data files of ``pipeline data synth --preset
tiny --seed 0`` (every file but ``figure.png``): the default render must keep these bytes. Recorded (session 16)
with OpenCV 5.1.0 and checked equal under 5.0.0; the earlier record (``f0000bac...``, session 15's packages) also
hashed ``figure.png``, an overview drawn with OpenCV's anti-aliased text whose pixels change between OpenCV minor
releases (5.0 -> 5.1: that file alone differs), so it is no part of the world. OpenCV 4.14 renders other images
and scans: pyproject.toml pins the range the world was measured with."""


def _hashes(root: Path) -> dict[str, str]:
    return {p.relative_to(root).as_posix(): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(root.rglob("*")) if p.is_file() and p.name != FIGURE}


def _digest(hashes: dict[str, str]) -> str:
    return hashlib.sha256("".join(f"{k} {v}\n" for k, v in sorted(hashes.items())).encode()).hexdigest()


SEED = 0


@pytest.fixture(scope="module")
def tiny0(tmp_path_factory) -> Path:
    """``pipeline data synth --preset tiny --seed 0`` as the default render makes it (one worker, 50-60 s)."""
    return render_world(tmp_path_factory.mktemp("tiny0") / "w", preset="tiny", seed=SEED, workers=1,
                        progress=False).root


@pytest.mark.slow
def test_the_default_render_keeps_its_recorded_bytes(tiny0):
    """Rendered as ever (no on-demand part), the tiny world is byte for byte the one recorded before they existed."""
    hashes = _hashes(tiny0)
    assert len(hashes) == 185 and not (tiny0 / "odometry/sequences/02").exists()
    assert "on_demand" not in json.loads((tiny0 / MANIFEST).read_text())
    assert _digest(hashes) == TINY_SEED0_DIGEST


@pytest.fixture(scope="module")
def extended(tiny0, tmp_path_factory) -> Path:
    """A copy of the tiny world with the on-demand sequences 02 and 03 added (as a SLAM run adds them)."""
    root = tmp_path_factory.mktemp("on_demand") / "tiny"
    shutil.copytree(tiny0, root)
    res = render_world(root, preset="tiny", seed=SEED, workers=1, progress=False, parts="odometry,seq02,seq03")
    assert not res.reused and res.counts["seq02_frames"] == 10 == res.counts["seq03_frames"]
    return root


@pytest.mark.slow
def test_adding_on_demand_sequences_changes_no_earlier_file(extended, tiny0):
    old, new = _hashes(tiny0), _hashes(extended)
    changed = sorted(k for k in old if new.get(k) != old[k])
    assert changed == ["SYNTHETIC.md", MANIFEST]  # what the tree holds is listed anew; no rendered file moves
    added = sorted({k.split("/")[2] if k.startswith("odometry/sequences/") else k for k in set(new) - set(old)})
    assert added == ["02", "03", "odometry/poses/02.txt", "odometry/poses/03.txt"]
    man = json.loads((extended / MANIFEST).read_text())
    assert man["parts"] == ["object", "odometry", "seq02", "seq03"]
    assert man["on_demand"]["seq02"]["character"] == "highway"
    assert "plays the role of KITTI's 01" in (extended / "SYNTHETIC.md").read_text()
    # asked again, nothing is rendered; the default parts alone are still reused as they are
    assert render_world(extended, preset="tiny", seed=SEED, progress=False, parts="seq02,seq03").reused
    assert render_world(extended, preset="tiny", seed=SEED, progress=False).reused


@pytest.mark.slow
def test_on_demand_sequences_have_every_kitti_file(extended):
    for q in ("02", "03"):
        seq = extended / "odometry" / "sequences" / q
        assert (seq / "calib.txt").read_text() == (extended / "odometry/sequences/00/calib.txt").read_text()
        t = kfiles.read_times(seq / "times.txt")
        assert len(t) == 10 and np.allclose(np.diff(t), 0.1, atol=1e-6)
        for sub, ext in (("image_2", "png"), ("image_3", "png"), ("velodyne", "bin")):
            assert sorted(p.name for p in (seq / sub).iterdir()) == [f"{i:06d}.{ext}" for i in range(10)]
        poses = kfiles.read_poses(extended / "odometry" / "poses" / f"{q}.txt").poses
        assert poses.shape == (10, 4, 4) and np.allclose(poses[0], np.eye(4), atol=1e-12)


def _step_speed(poses: np.ndarray) -> np.ndarray:
    return np.linalg.norm(np.diff(poses[:, :3, 3], axis=0), axis=1) / 0.1


def _structure_returns(scan: np.ndarray, above_road_m: float = 1.0, within_m: float = 25.0) -> int:
    """Returns higher than ``above_road_m`` over the road and within ``within_m`` horizontally: what stands
    beside the road (facades, trees, cars, poles), not the ground."""
    road_z = -1.73  # the Velodyne's height above the road in the KITTI rig (camera 1.65 m + 0.08 m)
    near = np.hypot(scan[:, 0], scan[:, 1]) < within_m
    return int((near & (scan[:, 2] > road_z + above_road_m)).sum())


@pytest.mark.slow
def test_the_highway_is_fast_straight_and_open(extended):
    poses = kfiles.read_poses(extended / "odometry/poses/02.txt").poses
    v = _step_speed(poses)
    assert 23.0 < v.mean() < 28.0 and v.std() < 0.5  # KITTI's 01: about 25 m/s, as against 6-11 m/s in town
    assert _step_speed(kfiles.read_poses(extended / "odometry/poses/00.txt").poses).mean() < 12.0
    # the whole default-preset highway (250 frames, 625 m): the heading stays within a few degrees
    spec = on_demand_sequences(get_preset("default"))["02"]
    full = on_demand_setup.__wrapped__(SEED, spec, 1.65).poses
    heading = np.unwrap(np.arctan2(full[:, 1, 2], full[:, 0, 2]))
    path_m = np.linalg.norm(np.diff(full[:, :2, 3], axis=0), axis=1).sum()
    assert len(full) == 250 and path_m > 550 and np.degrees(np.ptp(heading)) < 10.0
    # few returns from structures beside the road, compared with the urban sequence 00
    hw = [_structure_returns(kfiles.read_velodyne(p)) for p in sorted((extended / "odometry/sequences/02/velodyne").glob("*.bin"))]
    town = [_structure_returns(kfiles.read_velodyne(p)) for p in sorted((extended / "odometry/sequences/00/velodyne").glob("*.bin"))]
    assert np.mean(hw) < 0.25 * np.mean(town), (np.mean(hw), np.mean(town))


def test_the_residential_sequence_closes_its_loop():
    """The default preset's 03: a lap of 250 frames round a block, ending within a few metres of its start."""
    spec = on_demand_sequences(get_preset("default"))["03"]
    for seed in (0, 3):
        poses = on_demand_setup.__wrapped__(seed, spec, 1.65).poses
        xy = poses[:, :2, 3]
        path_m = np.linalg.norm(np.diff(xy, axis=0), axis=1).sum()
        gap_m = np.linalg.norm(xy[-1] - xy[0])
        heading = np.unwrap(np.arctan2(poses[:, 1, 2], poses[:, 0, 2]))
        assert len(poses) == 250 and gap_m < 5.0 and path_m > 100.0, (gap_m, path_m)
        assert abs(abs(heading[-1] - heading[0]) - 2 * np.pi) < np.radians(5)  # back in the direction it left
        assert np.linalg.norm(xy - xy[0], axis=1).max() > 30.0  # a lap, not a shuffle on the spot


@pytest.mark.slow
def test_the_tiny_loop_is_the_start_of_the_full_lap(extended):
    spec = on_demand_sequences(get_preset("default"))["03"]
    full = on_demand_setup.__wrapped__(SEED, spec, 1.65).poses
    rel = np.linalg.inv(full[0]) @ full[:10]
    np.testing.assert_allclose(kfiles.read_poses(extended / "odometry/poses/03.txt").poses, rel, atol=1e-6)


def test_on_demand_parts_are_known_by_preset():
    assert writers.check_parts("seq03,object", get_preset("default")) == ("object", "seq03")
    assert writers.check_parts(None, get_preset("default")) == ("object", "odometry")  # never by default
    with pytest.raises(DataError, match="'seq04'"):
        writers.check_parts("seq04", get_preset("default"))
    with pytest.raises(DataError, match="'seq02'"):
        writers.check_parts("seq02", get_preset("valworld"))  # a world without odometry has none
    jobs = writers.plan_jobs(get_preset("default"), ("seq02",))
    assert {j.index for j in jobs} == {2} and sum(j.frames for j in jobs) == 250
    assert all(j.index < 2 for j in writers.plan_jobs(get_preset("default"), ("odometry",)))
    assert writers.part_paths(get_preset("default"), "seq03") == ["odometry/sequences/03", "odometry/poses/03.txt"]
