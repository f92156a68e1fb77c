"""Frustum shards (.npz) and F-PointNet's pickle layout, read back here the way F-PointNet's loader reads them."""

from __future__ import annotations

import pickle

import numpy as np
import pytest

from detection.export import (
    DETECTION_PICKLE_ORDER,
    GT_PICKLE_ORDER,
    pickle_globals,
    read_shard,
    read_shards,
    shard_path,
    write_fpointnet_pickle,
    write_shard,
)
from detection.frustum import FramePoints, FrustumSet, detection_frustums, training_frustums
from pipeline.errors import DataError
from pipeline.kitti.calib import read_object_calib
from pipeline.kitti.files import read_labels, read_png_info, read_rgb_detections, read_velodyne
from pipeline.kitti.geometry import box_corners


def _synthetic_set(rng, f=6, n=32, labelled=True) -> FrustumSet:
    return FrustumSet(
        frame_ids=rng.integers(0, 100, f), types=rng.choice(["Car", "Pedestrian", "Cyclist"], f).astype("<U16"),
        box2d=rng.uniform(0, 500, (f, 4)), rot_angle=rng.uniform(-0.6, 0.6, f),
        points_rect=rng.normal(size=(f, n, 4)).astype(np.float32), from_sparse=rng.random((f, n)) < 0.5,
        seg_label=(rng.random((f, n)) < 0.3).astype(np.uint8) if labelled else None, scores=rng.random(f),
        box3d=np.concatenate([rng.uniform(0.5, 4, (f, 3)), rng.uniform(-10, 40, (f, 3)), rng.uniform(-3, 3, (f, 1))],
                             axis=1) if labelled else None,
        n_candidates=rng.integers(5, 900, f), source="dense_pp", policy="sparse_fill",
    )


def _assert_equal_sets(a: FrustumSet, b: FrustumSet):
    for name in ("frame_ids", "types", "box2d", "rot_angle", "points_rect", "from_sparse", "scores", "n_candidates"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name), err_msg=name)
    for name in ("seg_label", "box3d"):
        if getattr(a, name) is None:
            assert getattr(b, name) is None
        else:
            np.testing.assert_array_equal(getattr(a, name), getattr(b, name), err_msg=name)
    assert (a.source, a.policy, a.n_points) == (b.source, b.policy, b.n_points)


@pytest.mark.parametrize("labelled", [True, False])
def test_shard_round_trip(tmp_path, rng, labelled):
    fs = _synthetic_set(rng, labelled=labelled)
    p = write_shard(shard_path(tmp_path, "train", fs.source, fs.policy), fs)
    assert p.name == "train_dense_pp+fill.npz"
    back = read_shard(p)
    _assert_equal_sets(fs, back)
    assert len(read_shards([p, p])) == 2 * len(fs)


def test_bad_shards(tmp_path, rng):
    with pytest.raises(DataError, match="not found"):
        read_shard(tmp_path / "none.npz")
    junk = tmp_path / "junk.npz"
    junk.write_bytes(b"not a zip")
    with pytest.raises(DataError) as e:
        read_shard(junk)
    assert e.value.path == str(junk)
    fs = _synthetic_set(rng)
    arrays = {k: getattr(fs, k) for k in ("frame_ids", "types", "box2d", "rot_angle", "scores", "n_candidates")}
    part = tmp_path / "part.npz"
    np.savez(part, **arrays)
    with pytest.raises(DataError, match="lacks"):
        read_shard(part)
    bad = tmp_path / "bad.npz"
    np.savez(bad, **arrays, points_rect=fs.points_rect[:2], from_sparse=fs.from_sparse, version=1, source="sparse",
             policy="pure")
    with pytest.raises(DataError) as e:
        read_shard(bad)
    assert e.value.path == str(bad) and "points_rect" in e.value.message


def _load_fpointnet(path, order):
    """Read a pickle the way F-PointNet's provider.FrustumDataset does: one pickle.load per list, in order."""
    with open(path, "rb") as fp:
        return {name: pickle.load(fp) for name in order}


def _fpointnet_rotate_pc_along_y(pc, rot_angle):
    """F-PointNet's point rotation, written out: x' = c x - s z, z' = s x + c z."""
    c, s = np.cos(rot_angle), np.sin(rot_angle)
    out = np.array(pc, dtype=np.float64)
    out[:, [0, 2]] = pc[:, [0, 2]] @ np.array([[c, -s], [s, c]]).T
    return out


ALLOWED_GLOBALS = {("numpy", "ndarray"), ("numpy", "dtype"), ("__builtin__", "bytearray"), ("_codecs", "encode")}


def test_fpointnet_gt_pickle_layout(tmp_path, rng):
    fs = _synthetic_set(rng)
    p = write_fpointnet_pickle(tmp_path / "frustum_carpedcyc_train.pickle", fs)
    data = p.read_bytes()
    assert data[:2] == b"\x80\x02"  # protocol 2: Python 2 and 3 read it
    # nothing but numpy.ndarray / numpy.dtype and builtins: no numpy._core (NumPy 2) path for old NumPy to miss
    globs = set()
    with open(p, "rb") as fp:
        while fp.tell() < len(data):
            start = fp.tell()
            pickle.load(fp)
            globs |= pickle_globals(data[start:fp.tell()])
    assert globs <= ALLOWED_GLOBALS, globs
    d = _load_fpointnet(p, GT_PICKLE_ORDER)
    f = len(fs)
    assert all(len(v) == f for v in d.values())
    assert d["id_list"] == [int(v) for v in fs.frame_ids] and all(type(v) is int for v in d["id_list"])
    assert d["type_list"] == list(fs.types)
    corners = box_corners(fs.box3d[:, 0:3], fs.box3d[:, 3:6], fs.box3d[:, 6])
    for i in range(f):
        np.testing.assert_array_equal(d["input_list"][i], fs.points_rect[i])
        assert d["input_list"][i].dtype == np.float32 and d["input_list"][i].flags.writeable
        np.testing.assert_array_equal(d["label_list"][i], fs.seg_label[i].astype(float))
        np.testing.assert_allclose(d["box3d_list"][i], corners[i])
        np.testing.assert_allclose(d["size_list"][i], fs.box3d[i, [2, 1, 0]])  # l, w, h
        assert d["heading_list"][i] == fs.box3d[i, 6]
        np.testing.assert_array_equal(d["box2d_list"][i], fs.box2d[i])
        # F-PointNet's loader turns the points by pi/2 + frustum_angle: that must be our frustum frame
        rot = np.pi / 2 + d["frustum_angle_list"][i]
        np.testing.assert_allclose(_fpointnet_rotate_pc_along_y(d["input_list"][i], rot)[:, :3],
                                   fs.points_frustum()[i, :, :3], atol=1e-5)


def test_fpointnet_detection_pickle_from_real_frames(tmp_path, kitti_samples):
    """Val frames 000001/000002/000004/000005 with F-PointNet's own 2D detections -> its rgb-detection layout."""
    obj = kitti_samples / "object"
    dets = read_rgb_detections(obj / "rgb_detections" / "rgb_detection_val.txt")
    sets = []
    for fid in ("000001", "000002", "000004", "000005"):
        root = obj / "training"
        info = read_png_info(root / "image_2" / f"{fid}.png")
        fp = FramePoints.build(read_object_calib(root / "calib" / f"{fid}.txt"), (info.height, info.width),
                               read_velodyne(root / "velodyne" / f"{fid}.bin"))
        sets.append(detection_frustums(int(fid), fp, dets, rng=np.random.default_rng(0)))
    fs = FrustumSet.concat(sets)
    # hand count from the file (box heights): 000001 21, 11, 26 px -> the 26 px Cyclist; 000002 31 -> 1;
    # 000004 30, 22, 18, 19, 22, 124, 151 -> 3; 000005 60 -> 1 (each kept box holds >= 5 points)
    assert list(fs.frame_ids) == [1, 2, 4, 4, 4, 5]
    assert list(fs.types) == ["Cyclist", "Car", "Car", "Cyclist", "Cyclist", "Pedestrian"]
    assert np.all(fs.n_candidates >= 5)
    p = write_fpointnet_pickle(tmp_path / "val_rgb.pickle", fs)
    d = _load_fpointnet(p, DETECTION_PICKLE_ORDER)
    with open(p, "rb") as fp:
        for _ in DETECTION_PICKLE_ORDER:
            pickle.load(fp)
        assert fp.read() == b""  # exactly six lists
    assert d["id_list"] == [1, 2, 4, 4, 4, 5]
    np.testing.assert_allclose(d["prob_list"], [0.741964, 0.953033, 0.998799, 0.875187, 0.0218598, 0.97717])
    assert d["type_list"] == list(fs.types)
    np.testing.assert_allclose(d["box2d_list"][0], [677, 165, 689, 191])
    for i in range(len(fs)):
        assert d["input_list"][i].shape == (1024, 4)


def test_fpointnet_gt_pickle_from_a_real_frame(tmp_path, kitti_samples):
    root = kitti_samples / "object" / "training"
    info = read_png_info(root / "image_2" / "000002.png")
    fp = FramePoints.build(read_object_calib(root / "calib" / "000002.txt"), (info.height, info.width),
                           read_velodyne(root / "velodyne" / "000002.bin"))
    fs = training_frustums(2, fp, read_labels(root / "label_2" / "000002.txt"), rng=np.random.default_rng(1))
    assert len(fs) == 5  # the one Car, 33 px high (the Misc box is not a detector class)
    d = _load_fpointnet(write_fpointnet_pickle(tmp_path / "t.pickle", fs), GT_PICKLE_ORDER)
    assert d["type_list"] == ["Car"] * 5 and d["heading_list"] == [-1.58] * 5
    np.testing.assert_allclose(d["size_list"][0], [4.36, 1.58, 1.41])
    assert all(lab.sum() > 0 for lab in d["label_list"])
