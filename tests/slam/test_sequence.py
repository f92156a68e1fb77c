"""RGB-D export: depth PNGs at value / 256 m, TUM lists pairing every frame, bad input named."""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pytest

from pipeline.errors import DataError
from pipeline.kitti.files import read_depth_png, read_times
from slam.sequence import export_rgbd_sequence, read_associations
from slam.settings import read_settings


def _ramp(i: int) -> np.ndarray:
    """A depth map whose value encodes the frame: 10 m + i m, 0 (no value) in the top rows."""
    d = np.full((375, 1242), 10.0 + i, dtype=np.float32)
    d[:50] = 0.0
    d[60, 70] = 3.0 + 1.0 / 256.0  # one exactly representable fine value
    return d


def test_export_from_callable_pairs_every_frame(tmp_path, planar_seq):
    seq = export_rgbd_sequence(planar_seq, tmp_path / "rgbd", _ramp)
    n = read_times(planar_seq / "times.txt").shape[0]
    assert list(seq.frame_ids) == list(range(n))
    assoc = read_associations(seq.root / "associations.txt")
    assert len(assoc) == n
    times = read_times(seq.root / "times.txt")
    for i, (t_rgb, rgb, t_depth, depth) in enumerate(assoc):
        assert t_rgb == t_depth == pytest.approx(times[i], abs=1e-6)
        assert rgb == f"image_2/{i:06d}.png" and depth == f"depth_2/{i:06d}.png"
        assert (seq.root / rgb).is_file() and (seq.root / depth).is_file()
        # the image is the sequence's own (a link to it), the depth the source's, value / 256 m
        assert (seq.root / rgb).resolve() == (planar_seq / "image_2" / f"{i:06d}.png").resolve()
        d = read_depth_png(seq.root / depth)
        assert d[100, 100] == 10.0 + i and d[0, 0] == 0.0 and d[60, 70] == 3.0 + 1.0 / 256.0
    rgb_lines = [line.split() for line in (seq.root / "rgb.txt").read_text().splitlines() if line[0] != "#"]
    depth_lines = [line.split() for line in (seq.root / "depth.txt").read_text().splitlines() if line[0] != "#"]
    assert [(float(t), p) for t, p in rgb_lines] == [(a[0], a[1]) for a in assoc]
    assert [(float(t), p) for t, p in depth_lines] == [(a[2], a[3]) for a in assoc]
    s = read_settings(seq.settings_path)
    assert s["RGBD.DepthMapFactor"] == 256.0 and s["Camera.width"] == 1242
    assert (seq.root / "calib.txt").read_text() == (planar_seq / "calib.txt").read_text()


def test_export_from_folder_and_subset(tmp_path, planar_seq):
    seq = export_rgbd_sequence(planar_seq, tmp_path / "rgbd", planar_seq / "depth_2", link_rgb=False,
                               frames=[2, 3, 4])
    assoc = read_associations(seq.root / "associations.txt")
    assert [a[1] for a in assoc] == ["image_2/000002.png", "image_2/000003.png", "image_2/000004.png"]
    assert not (seq.root / "image_2/000002.png").is_symlink()
    assert (seq.root / "depth_2/000003.png").read_bytes() == (planar_seq / "depth_2/000003.png").read_bytes()
    assert not (seq.root / "depth_2/000000.png").exists()


def test_missing_calib_is_named(tmp_path, planar_seq):
    bad = tmp_path / "seq"
    shutil.copytree(planar_seq, bad, ignore=shutil.ignore_patterns("calib.txt"))
    with pytest.raises(DataError, match="calib.txt") as e:
        export_rgbd_sequence(bad, tmp_path / "out", _ramp)
    assert Path(e.value.path) == bad / "calib.txt"
    assert not (tmp_path / "out").exists()


def test_missing_depth_pngs_are_named(tmp_path, planar_seq):
    depth = tmp_path / "depth"
    shutil.copytree(planar_seq / "depth_2", depth)
    (depth / "000003.png").unlink()
    (depth / "000007.png").unlink()
    with pytest.raises(DataError, match=r"missing for 2 of 12 frames: 000003.png, 000007.png") as e:
        export_rgbd_sequence(planar_seq, tmp_path / "out", depth)
    assert Path(e.value.path) == depth
    assert not (tmp_path / "out").exists()


def test_bad_depth_is_rejected(tmp_path, planar_seq):
    with pytest.raises(DataError, match=r"\(375, 1242\)"):
        export_rgbd_sequence(planar_seq, tmp_path / "out", lambda i: np.zeros((10, 10), np.float32))
    grey8 = tmp_path / "d8"
    grey8.mkdir()
    for i in range(12):
        shutil.copyfile(planar_seq / "image_2" / f"{i:06d}.png", grey8 / f"{i:06d}.png")
    with pytest.raises(DataError, match="16-bit"):
        export_rgbd_sequence(planar_seq, tmp_path / "out2", grey8)
