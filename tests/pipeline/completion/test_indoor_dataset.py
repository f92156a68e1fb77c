"""The indoor training crops: a log-uniform number of points per crop, drawn over the whole frame; the held-out
scenes."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest
import torch

from pipeline.completion.indoor_dataset import IndoorCrops, split_holdout_frames
from pipeline.errors import DataError
from pipeline.nyu.files import RgbDepth


@dataclass(frozen=True)
class ArrayFrame:
    """A frame held in memory, with the NyuFrame interface (name, path, read)."""

    name: str
    depth: np.ndarray
    path: Path = Path("/nowhere/frame.h5")
    index: None = None

    def read(self) -> RgbDepth:
        rgb = np.clip(self.depth[..., None] * 40, 0, 255).astype(np.uint8).repeat(3, axis=2)
        return RgbDepth(rgb, self.depth)


def frame(name: str, offset: float = 0.0) -> ArrayFrame:
    rows = np.arange(480, dtype=np.float32)[:, None].repeat(640, 1)
    d = (2.0 + offset + 3.0 * rows / 479.0).astype(np.float32)
    d[0, :10] = 12.0  # beyond the 10 m cap: no sample, no GT
    return ArrayFrame(name, d)


def test_holdout_takes_whole_scenes_from_the_end():
    frames = [frame(n) for n in ("a/1", "a/2", "b/1", "b/2", "b/3", "c/1")]
    train, held = split_holdout_frames(frames, 2)  # c has 1 frame: b follows whole
    assert [f.name for f in train] == ["a/1", "a/2"] and [f.name for f in held] == ["b/1", "b/2", "b/3", "c/1"]
    assert split_holdout_frames(frames, 0) == (frames, [])
    labelled = [frame(f"{i:04d}") for i in range(5)]  # no scene names: frame by frame
    train, held = split_holdout_frames(labelled, 2)
    assert [f.name for f in held] == ["0003", "0004"] and len(train) == 3
    with pytest.raises(DataError, match="leaves nothing to train on"):
        split_holdout_frames(frames, 5)


def crops(frames, **kw):
    base = dict(crop_h=64, crop_w=96, protocol="paper", samples_min=100, samples_max=10000, seed=3)
    base.update(kw)
    return IndoorCrops(frames, **base)


def test_each_sample_draws_its_count_over_the_whole_frame():
    data = crops([frame("a/1"), frame("a/2", 1.0)], crops_per_frame=4)
    assert len(data) == 8
    counts = []
    for i in range(len(data)):
        inputs, (r, c), flip, n = data.sample(i)
        counts.append(n)
        assert 100 <= n <= 10000 and np.count_nonzero(inputs.sparse) == n  # N points in the whole frame
        assert not inputs.sparse[0, :10].any()  # never where the depth is beyond 10 m
        t = data[i]
        assert t["rgb"].shape == (3, 64, 96) and all(t[k].shape == (1, 64, 96) for k in ("sparse", "pseudo", "gt"))
        win = inputs.sparse_in[r : r + 64, c : c + 96]
        expect = torch.from_numpy(np.ascontiguousarray(win[:, ::-1] if flip else win))
        assert torch.equal(t["sparse"][0], expect)
        assert torch.equal(t["pseudo_gt"], t["gt"])  # the dense GT is the pseudo GT
        assert (t["pseudo"] > 0).all()
    assert len(set(counts)) == len(counts)  # a count per sample
    # a crop holds about its share of the frame's points (the density of the frame, not N points per crop)
    _, _, _, n = data.sample(0)
    assert np.count_nonzero(data[0]["sparse"].numpy()) < 0.1 * n + 30


def test_samples_are_seeded_by_seed_epoch_and_index():
    data = crops([frame("a/1")], crops_per_frame=2)
    a = data[1]
    assert all(torch.equal(a[k], data[1][k]) for k in a)
    data.set_epoch(1)
    assert not torch.equal(a["sparse"], data[1]["sparse"])
    other = crops([frame("a/1")], crops_per_frame=2, seed=4)
    assert not torch.equal(a["sparse"], other[1]["sparse"])


def test_cached_and_read_crops_agree():
    frames = [frame("a/1"), frame("b/1", 0.5)]
    cached, read = crops(frames, cache_gib=1.0), crops(frames, cache_gib=0.0)
    assert cached.cached and not read.cached
    for i in range(2):
        a, b = cached[i], read[i]
        assert all(torch.equal(a[k], b[k]) for k in a)


def test_ma_protocol_crops_and_too_small_frames():
    data = crops([frame("a/1")], crop_h=224, crop_w=304, protocol="ma")
    assert data[0]["rgb"].shape == (3, 224, 304)
    with pytest.raises(DataError, match="too small for 320x240 crops") as e:
        crops([frame("a/1")], crop_h=240, crop_w=320, protocol="ma")[0]
    assert e.value.path == "/nowhere/frame.h5"
