"""KITTI file readers and writers: real samples, round trips and malformed files."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from pipeline.errors import DataError
from pipeline.kitti import files

KITTI_ODOMETRY_FRAMES = {"00": 4541, "01": 1101, "02": 4661, "03": 801, "04": 271, "05": 2761, "06": 1101,
                         "07": 1101, "08": 4071, "09": 1591, "10": 1201}


def test_real_object_frames_load(kitti_samples):
    root = kitti_samples / "object" / "training"
    for i in range(6):
        fid = f"{i:06d}"
        pts = files.read_velodyne(root / "velodyne" / f"{fid}.bin")
        assert pts.dtype == np.float32 and pts.shape[1] == 4
        assert pts.shape[0] == (root / "velodyne" / f"{fid}.bin").stat().st_size // 16
        labels = files.read_labels(root / "label_2" / f"{fid}.txt", allow_score=False)
        assert len(labels) >= 1 and labels.score is None
        img = files.read_image(root / "image_2" / f"{fid}.png")
        assert img.dtype == np.uint8 and img.shape[2] == 3
    lab = files.read_labels(root / "label_2" / "000001.txt")
    # First line of 000001: "Truck 0.00 0 -1.57 599.41 156.40 629.75 189.25 2.85 2.63 12.34 0.47 1.49 69.44 -1.56"
    assert lab.type[0] == "Truck" and lab.occluded[0] == 0
    np.testing.assert_allclose(lab.bbox[0], [599.41, 156.40, 629.75, 189.25])
    np.testing.assert_allclose(lab.dimensions[0], [2.85, 2.63, 12.34])
    np.testing.assert_allclose(lab.location[0], [0.47, 1.49, 69.44])
    assert lab.rotation_y[0] == pytest.approx(-1.56)
    assert (lab.type == "DontCare").sum() == 4


def test_real_pose_files(kitti_samples):
    for seq, n in KITTI_ODOMETRY_FRAMES.items():
        pf = files.read_poses(kitti_samples / "odometry" / "poses" / f"{seq}.txt")
        assert pf.poses.shape == (n, 4, 4)
        np.testing.assert_allclose(pf.poses[0, :3, :3], np.eye(3), atol=1e-5)
        # rotations stay orthonormal
        R = pf.poses[:, :3, :3]
        np.testing.assert_allclose(R @ R.transpose(0, 2, 1), np.broadcast_to(np.eye(3), R.shape), atol=1e-4)
    ex = files.read_poses(kitti_samples / "odometry" / "results" / "kitti-odom-eval_example_0" / "09.txt")
    assert ex.frame_ids[0] == 2 and ex.frame_ids[-1] == 1590 and len(ex.poses) == 1589
    ex1 = files.read_poses(kitti_samples / "odometry" / "results" / "kitti-odom-eval_example_1" / "09.txt")
    assert len(ex1.poses) == 1591 and ex1.frame_ids[-1] == 1590
    # the 13-column file's pose at frame k equals the 12-column variant's up to the estimators' difference
    t = files.read_times(kitti_samples / "odometry" / "gpl3_evo" / "sequences" / "00" / "times.txt")
    assert t.shape == (4541,) and t[0] == 0.0 and t[1] == pytest.approx(0.1037359)


def test_real_rgb_detections(kitti_samples):
    dets = files.read_rgb_detections(kitti_samples / "object" / "rgb_detections" / "rgb_detection_val.txt")
    n_lines = sum(1 for line in open(kitti_samples / "object" / "rgb_detections" / "rgb_detection_val.txt")
                  if line.strip())
    assert len(dets) == n_lines
    # first line: dataset/KITTI/object/training/image_2/000001.png 2 0.998467 389 181 424 202
    assert dets.frame_ids[0] == 1 and dets.classes[0] == "Car"
    assert dets.scores[0] == pytest.approx(0.998467)
    np.testing.assert_array_equal(dets.boxes[0], [389, 181, 424, 202])
    assert dets.classes[2] == "Cyclist"
    assert set(np.unique(dets.classes)) == {"Car", "Pedestrian", "Cyclist"}
    assert np.all(dets.boxes[:, 2] >= dets.boxes[:, 0]) and np.all((dets.scores >= 0) & (dets.scores <= 1))
    val_ids = {int(x) for x in (kitti_samples / "object" / "ImageSets" / "val.txt").read_text().split()}
    assert set(np.unique(dets.frame_ids)) <= val_ids


# ----------------------------------------------------------------------------------------- round trips
@settings(max_examples=25, deadline=None)
@given(hnp.arrays(np.uint16, hnp.array_shapes(min_dims=2, max_dims=2, min_side=1, max_side=40)))
def test_depth_png_round_trip(tmp_path_factory, raw):
    path = tmp_path_factory.mktemp("d") / "x.png"
    files.write_depth_png(path, raw.astype(np.float64) / 256.0)
    back = files.read_depth_png(path)
    assert back.dtype == np.float32
    np.testing.assert_array_equal(files.depth_to_uint16(back), raw)
    assert files.read_png_info(path).bit_depth == 16


finite = st.floats(min_value=-1e4, max_value=1e4, allow_nan=False, allow_infinity=False, width=64)


@st.composite
def label_sets(draw):
    n = draw(st.integers(0, 6))
    with_score = draw(st.booleans())
    arr = lambda shape: draw(hnp.arrays(np.float64, shape, elements=finite))  # noqa: E731
    return files.Labels(
        type=np.array([draw(st.sampled_from(["Car", "Pedestrian", "Cyclist", "Van", "DontCare"])) for _ in range(n)],
                      dtype="<U16"),
        truncated=arr((n,)), occluded=draw(hnp.arrays(np.int64, (n,), elements=st.integers(-1, 3))),
        alpha=arr((n,)), bbox=arr((n, 4)), dimensions=arr((n, 3)), location=arr((n, 3)), rotation_y=arr((n,)),
        score=arr((n,)) if with_score else None,
    )


@settings(max_examples=40, deadline=None)
@given(label_sets())
def test_label_round_trip(tmp_path_factory, labels):
    path = tmp_path_factory.mktemp("l") / "000000.txt"
    files.write_labels(path, labels)
    back = files.read_labels(path)
    if len(labels) == 0:
        assert len(back) == 0
    else:
        assert back == labels
        assert len(path.read_text().splitlines()[0].split()) == (16 if labels.score is not None else 15)


@settings(max_examples=25, deadline=None)
@given(hnp.arrays(np.float64, st.tuples(st.integers(1, 8), st.just(3), st.just(4)), elements=finite),
       st.booleans())
def test_pose_round_trip(tmp_path_factory, poses, indexed):
    path = tmp_path_factory.mktemp("p") / "00.txt"
    ids = np.arange(3, 3 + len(poses)) if indexed else None
    files.write_poses(path, poses, ids)
    back = files.read_poses(path)
    np.testing.assert_array_equal(back.poses[:, :3, :], poses)
    np.testing.assert_array_equal(back.poses[:, 3, :], np.tile([0, 0, 0, 1.0], (len(poses), 1)))
    np.testing.assert_array_equal(back.frame_ids, ids if indexed else np.arange(len(poses)))


def test_velodyne_round_trip(tmp_path, rng):
    pts = rng.normal(size=(100, 4)).astype(np.float32)
    files.write_velodyne(tmp_path / "a.bin", pts)
    np.testing.assert_array_equal(files.read_velodyne(tmp_path / "a.bin"), pts)


def test_image_round_trip_keeps_rgb_order(tmp_path):
    img = np.zeros((4, 5, 3), np.uint8)
    img[..., 0] = 200  # red
    files.write_image(tmp_path / "i.png", img)
    np.testing.assert_array_equal(files.read_image(tmp_path / "i.png"), img)


# ----------------------------------------------------------------------------------------- malformed
def test_truncated_velodyne(tmp_path, kitti_samples):
    data = (kitti_samples / "object" / "training" / "velodyne" / "000001.bin").read_bytes()
    p = tmp_path / "000001.bin"
    p.write_bytes(data[:-6])
    with pytest.raises(DataError, match="multiple of 16") as e:
        files.read_velodyne(p)
    assert e.value.path == str(p)


def test_8bit_depth_png_rejected(tmp_path):
    import cv2

    p = tmp_path / "d.png"
    cv2.imwrite(str(p), np.full((3, 3), 7, np.uint8))
    with pytest.raises(DataError, match="16-bit") as e:
        files.read_depth_png(p)
    assert e.value.path == str(p)


def test_corrupt_png(tmp_path):
    p = tmp_path / "c.png"
    p.write_bytes(files.PNG_SIGNATURE + b"garbage")
    with pytest.raises(DataError):
        files.read_image(p)
    with pytest.raises(DataError):
        files.read_depth_png(p)


def test_label_with_14_columns(tmp_path):
    p = tmp_path / "l.txt"
    p.write_text("Car 0.00 0 1.85 387.63 181.54 423.81 203.12 1.67 1.87 3.69 -16.53 2.39 58.49\n")
    with pytest.raises(DataError, match="14 columns") as e:
        files.read_labels(p)
    assert e.value.path == str(p)


def test_ground_truth_rejects_score_column(tmp_path):
    p = tmp_path / "l.txt"
    p.write_text("Car 0 0 1 1 2 3 4 1 1 1 1 1 1 0.5 0.9\n")
    assert files.read_labels(p).score[0] == 0.9
    with pytest.raises(DataError, match="16 columns"):
        files.read_labels(p, allow_score=False)


def test_pose_non_finite(tmp_path):
    p = tmp_path / "p.txt"
    p.write_text(" ".join(["1"] * 11 + ["nan"]) + "\n")
    with pytest.raises(DataError, match="non-finite"):
        files.read_poses(p)


def test_write_depth_rejects_nan_and_leaves_nothing(tmp_path):
    d = np.ones((4, 4))
    d[1, 1] = np.nan
    with pytest.raises(DataError, match="non-finite"):
        files.write_depth_png(tmp_path / "x.png", d)
    assert list(tmp_path.iterdir()) == []


# ----------------------------------------------------------------------------------------- TUM trajectories
def test_tum_round_trip_and_quaternion_convention_against_scipy(tmp_path):
    from scipy.spatial.transform import Rotation

    from pipeline.kitti.files import read_tum_poses, write_tum_poses

    rot = Rotation.random(50, random_state=3)
    poses = np.tile(np.eye(4), (50, 1, 1))
    poses[:, :3, :3] = rot.as_matrix()
    poses[:, :3, 3] = np.random.default_rng(3).normal(0, 100, (50, 3))
    times = np.cumsum(np.random.default_rng(4).uniform(0.05, 0.15, 50))
    path = tmp_path / "t.tum"
    write_tum_poses(path, times, poses, header=["a comment"])
    lines = path.read_text().splitlines()
    assert lines[0] == "# a comment" and len(lines) == 51
    cols = np.array([line.split() for line in lines[1:]], dtype=np.float64)
    q = rot.as_quat()  # scipy: x, y, z, w, the TUM order
    q *= np.sign(q[:, 3:4])
    np.testing.assert_allclose(cols[:, 4:], q, atol=1e-12)
    np.testing.assert_array_equal(cols[:, 0], times)
    np.testing.assert_array_equal(cols[:, 1:4], poses[:, :3, 3])
    back = read_tum_poses(path)
    np.testing.assert_array_equal(back.times_s, times)
    np.testing.assert_allclose(back.poses, poses, atol=1e-12)
    with pytest.raises(DataError, match="timestamps must increase") as e:
        write_tum_poses(tmp_path / "u.tum", times[::-1], poses)
    assert e.value.path == str(tmp_path / "u.tum") and not (tmp_path / "u.tum").exists()
