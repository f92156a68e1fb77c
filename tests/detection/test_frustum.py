"""Frustum extraction: points in 2D boxes, frustum rotation, the fill policy, and real KITTI frames."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial import cKDTree

from detection.boxes import class_to_angle, encode_boxes, rect_to_frustum
from detection.frustum import (
    DENSE_INTENSITY,
    FramePoints,
    FrustumSet,
    detection_frustums,
    fill_points,
    jitter_box2d,
    sample_indices,
    training_frustums,
)
from pipeline.errors import DataError
from pipeline.kitti.calib import Calib, read_object_calib
from pipeline.kitti.files import Labels, RgbDetections, read_labels, read_png_info, read_velodyne
from pipeline.kitti.geometry import image_to_rect, points_in_boxes, project_velo, rect_to_image, rect_to_velo

H, W = 375, 1242


def _calib() -> Calib:
    """A KITTI-like calibration: velodyne (x fwd, y left, z up) -> camera axes, P2 with a small offset."""
    K = np.array([[720.0, 0, 610.0], [0, 720.0, 175.0], [0, 0, 1]])
    P2 = np.concatenate([K, (K @ np.array([0.06, 0.0, 0.003]))[:, None]], axis=1)
    P0 = np.concatenate([K, np.zeros((3, 1))], axis=1)
    tr = np.array([[0, -1, 0, 0.0], [0, 0, -1, -0.08], [1, 0, 0, -0.27]])
    return Calib(P=(P0, P0.copy(), P2, P2.copy()), R0_rect=np.eye(3), Tr_velo_to_cam=tr)


def _scan_from_rect(pts_rect: np.ndarray, calib: Calib, intensity: float) -> np.ndarray:
    out = np.empty((pts_rect.shape[0], 4), np.float32)
    out[:, :3] = rect_to_velo(pts_rect, calib)
    out[:, 3] = intensity
    return out


def _planted_scene(rng, n_cluster=60):
    """A cluster around (3, 1, 15) m, a wall far behind it in the same box, and clutter elsewhere."""
    calib = _calib()
    cluster = np.array([3.0, 1.0, 15.0]) + rng.uniform(-0.5, 0.5, (n_cluster, 3))
    behind = np.array([3.0, 1.0, 40.0]) + rng.uniform(-0.5, 0.5, (25, 3)) * [1, 1, 0.1]
    clutter = np.stack([rng.uniform(-30, -5, 300), rng.uniform(-1, 2, 300), rng.uniform(5, 50, 300)], axis=1)
    scan = np.concatenate([_scan_from_rect(cluster, calib, 0.5), _scan_from_rect(behind, calib, 0.2),
                           _scan_from_rect(clutter, calib, 0.9)])
    # a 2D box a few pixels around the cluster's (and the far wall's) projections
    vu, _, idx = project_velo(scan, calib, (H, W))
    sel = vu[idx < n_cluster]
    box = np.array([sel[:, 1].min() - 3, sel[:, 0].min() - 3, sel[:, 1].max() + 3, sel[:, 0].max() + 3], float)
    return calib, scan, cluster, behind, box


def _assert_same_points(a, b, tol=1e-4):
    """``a`` and ``b`` hold the same points (as sets, up to float32 rounding), one to one."""
    a, b = np.asarray(a, np.float64), np.asarray(b, np.float64)
    assert a.shape == b.shape
    d, j = cKDTree(b).query(a)
    assert np.all(d < tol) and np.unique(j).size == b.shape[0]


def test_box_around_planted_cluster_gets_exactly_those_points(rng):
    calib, scan, cluster, behind, box = _planted_scene(rng)
    fp = FramePoints.build(calib, (H, W), scan)
    got = fp.sparse_in_box(box)
    # which planted points project into the box: every cluster point; of the far wall those inside it
    vu_b = np.rint(rect_to_image(behind, calib.P[2])[0]).astype(int)
    wall_in = (vu_b[:, 0] >= box[0]) & (vu_b[:, 0] < box[2]) & (vu_b[:, 1] >= box[1]) & (vu_b[:, 1] < box[3])
    expect = np.concatenate([cluster, behind[wall_in]])
    assert got.shape[0] == expect.shape[0]
    _assert_same_points(got[:, :3], expect)
    # a 3D box around the cluster labels exactly the cluster points
    hwl, loc = np.array([1.2, 1.2, 1.2]), np.array([3.0, 1.6, 15.0])
    labels = Labels(type=np.array(["Car"]), truncated=np.zeros(1), occluded=np.zeros(1, np.int64),
                    alpha=np.zeros(1), bbox=box[None], dimensions=hwl[None], location=loc[None],
                    rotation_y=np.zeros(1))
    fs = training_frustums(7, fp, labels, jitter=0.0, augment=1, n_points=1024, rng=rng)
    assert len(fs) == 1
    f = fs[0]
    k = f.n_candidates
    assert k == expect.shape[0] and f.points_rect.shape == (1024, 4)
    first = f.points_rect[:k]  # all candidates once, then repeats
    _assert_same_points(first[:, :3], expect)
    pos = first[f.seg_label[:k] == 1, :3]
    _assert_same_points(pos, cluster)
    assert np.all(f.from_sparse)
    np.testing.assert_allclose(np.unique(first[f.seg_label[:k] == 1, 3]), [0.5])  # scan reflectance kept


def test_frustum_rotation_puts_box_centre_ray_on_plus_z(rng):
    calib, scan, cluster, _, box = _planted_scene(rng)
    fs = training_frustums(0, FramePoints.build(calib, (H, W), scan), Labels(
        type=np.array(["Car"]), truncated=np.zeros(1), occluded=np.zeros(1, np.int64), alpha=np.zeros(1),
        bbox=box[None], dimensions=np.array([[1.2, 1.2, 1.2]]), location=np.array([[3.0, 1.6, 15.0]]),
        rotation_y=np.zeros(1)), jitter=0.0, augment=1)
    f = fs[0]
    cu, cv = (box[0] + box[2]) / 2, (box[1] + box[3]) / 2
    for depth in (5.0, 20.0, 60.0):
        on_ray = image_to_rect([cu], [cv], [depth], calib.P[2])
        x, y, z = rect_to_frustum(on_ray, f.rot_angle)[0]
        # camera 2's centre sits 6 cm off the rect origin, the frame's pivot: x = x_C (1 - depth / 20)
        assert z > 0 and abs(x) <= 0.0601 * abs(1 - depth / 20) + 1e-9
        assert y == pytest.approx(on_ray[0, 1])  # a rotation about y keeps y
    x, _, z = rect_to_frustum(image_to_rect([cu], [cv], [20.0], calib.P[2]), f.rot_angle)[0]
    assert abs(x) < 1e-9  # exactly on +z at F-PointNet's 20 m reference depth
    # the box is right of the principal point: positive rot_angle, F-PointNet frustum angle -atan2(z, x) in (-pi/2, 0)
    assert f.rot_angle > 0 and -np.pi / 2 < f.frustum_angle < 0
    # the cluster, seen in the frustum frame, straddles x = 0
    pf = f.points_frustum[f.seg_label == 1]
    assert abs(pf[:, 0].mean()) < 0.3 and pf[:, 2].mean() > 14


def test_sample_indices(rng):
    idx = sample_indices(50, 20, rng)
    assert idx.shape == (20,) and np.unique(idx).size == 20
    idx = sample_indices(7, 20, rng)
    assert idx.shape == (20,) and set(idx[:7]) == set(range(7)) and idx.max() < 7
    assert sample_indices(0, 20, rng).shape == (0,)


def test_fill_policy_never_drops_sparse_and_tops_up_to_1024(rng):
    sparse = np.concatenate([rng.normal(size=(300, 3)), np.full((300, 1), 0.7)], axis=1).astype(np.float32)
    dense = np.concatenate([rng.normal(size=(5000, 3)) + 10, np.zeros((5000, 1))], axis=1).astype(np.float32)
    pts, from_sparse = fill_points(sparse, dense, 1024, rng)
    assert pts.shape == (1024, 4) and from_sparse.sum() == 300
    _assert_same_points(pts[from_sparse], sparse)  # every scan point, once
    assert np.unique(pts[~from_sparse], axis=0).shape[0] == 724  # distinct depth-map points fill the rest
    assert np.all(pts[~from_sparse, 0] > 5)
    # enough scan points: only scan points, all distinct
    many = np.concatenate([rng.normal(size=(2000, 3)), np.ones((2000, 1))], axis=1)
    pts, from_sparse = fill_points(many, dense, 1024, rng)
    assert from_sparse.all() and np.unique(pts, axis=0).shape[0] == 1024
    # too few of both: all of both, then repeats
    pts, from_sparse = fill_points(sparse[:10], dense[:20], 1024, rng)
    assert pts.shape == (1024, 4) and np.unique(pts, axis=0).shape[0] == 30 and from_sparse[:10].all()
    assert fill_points(sparse[:0], dense[:0], 1024, rng)[0].shape == (0, 4)


def test_fill_policy_on_a_frame(rng):
    calib, scan, cluster, _, box = _planted_scene(rng)
    depth = np.zeros((H, W), np.float32)
    depth[100:300, 300:1000] = 15.0  # a flat dense surface behind the box
    fp = FramePoints.build(calib, (H, W), scan, depth)
    dets = RgbDetections(np.array([3, 3, 4]), np.array(["Car", "Car", "Car"]), np.array([0.9, 0.8, 0.7]),
                         np.stack([box, box, box]), np.array(["a", "b", "c"], dtype=object))
    fs = detection_frustums(3, fp, dets, source="dense", policy="sparse_fill", rng=rng)
    assert len(fs) == 2 and not fs.has_labels  # frame 4's detection belongs to another frame
    n_sparse = fp.sparse_in_box(box).shape[0]
    for f in fs:
        assert f.points_rect.shape == (1024, 4) and f.from_sparse.sum() == n_sparse
        _assert_same_points(f.points_rect[f.from_sparse], fp.sparse_in_box(box))
        assert np.all(f.points_rect[~f.from_sparse, 3] == DENSE_INTENSITY)
    np.testing.assert_allclose(fs.scores, [0.9, 0.8])
    # pure dense: depth-map points only, at the map's depth (camera-2 z = rect z + 0.003)
    fd = detection_frustums(3, fp, dets, source="dense", rng=rng)
    assert not fd.from_sparse.any()
    np.testing.assert_allclose(rect_to_image(fd.points_rect[0, :, :3], calib.P[2])[1], 15.0, atol=1e-4)


def test_dense_points_follow_the_half_open_pixel_rule():
    calib = _calib()
    depth = np.zeros((H, W), np.float32)
    depth[50:60, 70:80] = 8.0
    fp = FramePoints.build(calib, (H, W), None, depth)
    box = np.array([72.0, 52.5, 75.0, 57.0])  # u in {72, 73, 74}, v in {53, 54, 55, 56}
    pts = fp.dense_in_box(box)
    assert pts.shape == (12, 4)
    uv, d = rect_to_image(pts[:, :3].astype(np.float64), calib.P[2])
    np.testing.assert_allclose(d, 8.0, atol=1e-5)
    assert set(np.rint(uv[:, 0]).astype(int)) == {72, 73, 74} and set(np.rint(uv[:, 1]).astype(int)) == {53, 54, 55, 56}
    with pytest.raises(ValueError, match="like the image"):
        FramePoints.build(calib, (H, W), None, depth[:10])
    with pytest.raises(ValueError, match="needs a depth map"):
        FramePoints.build(calib, (H, W), None, None).dense_in_box(box)


def test_detection_filters_height_and_point_count(rng):
    calib, scan, _, _, box = _planted_scene(rng)
    fp = FramePoints.build(calib, (H, W), scan)
    low = np.array([box[0], 100.0, box[2], 120.0])  # 20 px high
    empty = np.array([1100.0, 10.0, 1200.0, 60.0])  # nothing there
    ped = box.copy()
    dets = RgbDetections(np.zeros(4, np.int64), np.array(["Car", "Car", "Car", "Pedestrian"]), np.ones(4),
                         np.stack([box, low, empty, ped]), np.array(["x"] * 4, dtype=object))
    fs = detection_frustums(0, fp, dets, classes=("Car",), rng=rng)
    assert len(fs) == 1 and fs.types[0] == "Car"
    assert detection_frustums(0, fp, dets, classes=("Car",), min_points=10_000, rng=rng).points_rect.shape == (0, 1024, 4)


def test_jitter_stays_within_ten_percent(rng):
    box = np.array([100.0, 50.0, 200.0, 130.0])
    for _ in range(200):
        j = jitter_box2d(box, 0.1, rng)
        w, h = j[2] - j[0], j[3] - j[1]
        assert 90 - 1e-9 <= w <= 110 + 1e-9 and 72 - 1e-9 <= h <= 88 + 1e-9
        assert abs((j[0] + j[2]) / 2 - 150) <= 10 + 1e-9 and abs((j[1] + j[3]) / 2 - 90) <= 8 + 1e-9


def test_bad_sources():
    fp = FramePoints.build(_calib(), (H, W), None, None)
    # source / policy names can come from a shard file (read_shard names it): DataError
    with pytest.raises(DataError, match="point source"):
        detection_frustums(0, fp, RgbDetections(np.zeros(0, np.int64), np.zeros(0, "<U16"), np.zeros(0),
                                                np.zeros((0, 4)), np.zeros(0, object)), source="lidar")
    with pytest.raises(DataError, match="sparse_fill"):
        training_frustums(0, fp, Labels.empty(), source="sparse", policy="sparse_fill")
    # a scan array of the wrong shape is a caller's error (read_velodyne always gives (N, 4))
    with pytest.raises(ValueError, match=r"\(N, 4\)"):
        FramePoints.build(_calib(), (H, W), np.zeros((10, 3)))


def test_real_frames_training_frustums_hold_their_box_points(kitti_samples):
    """Frames 000000-000005: every non-DontCare box gives 5 jittered frustums whose positive points are exactly the
    frustum's points inside the 3D box (checked in the frustum frame), and the unjittered box holds >= 99% of the
    box's LiDAR points in view."""
    root = kitti_samples / "object" / "training"
    n_boxes = 0
    for i in range(6):
        fid = f"{i:06d}"
        calib = read_object_calib(root / "calib" / f"{fid}.txt")
        info = read_png_info(root / "image_2" / f"{fid}.png")
        scan = read_velodyne(root / "velodyne" / f"{fid}.bin")
        labels = read_labels(root / "label_2" / f"{fid}.txt")
        real = labels.select(labels.type != "DontCare")
        fp = FramePoints.build(calib, (info.height, info.width), scan)
        types = sorted(set(real.type))
        rng = np.random.default_rng(i)
        fs = training_frustums(i, fp, real, classes=types, min_height=0, rng=rng)
        assert len(fs) == 5 * len(real)
        n_boxes += len(real)
        tg = encode_boxes(list(fs.types), fs.box3d[:, 0:3], fs.box3d[:, 3:6], fs.box3d[:, 6], fs.rot_angle)
        pf = fs.points_frustum()
        heading = class_to_angle(tg.heading_class, tg.heading_residual)
        for k in range(len(fs)):
            assert fs.seg_label[k].sum() > 0
            # the box in the frustum frame, as a KITTI box (bottom centre) to reuse points_in_boxes there
            h, w, ln = fs.box3d[k, 0:3]
            bottom = tg.center[k] + [0, h / 2, 0]
            inside = points_in_boxes(pf[k, :, :3], [[h, w, ln]], [bottom], [heading[k]])[0]
            np.testing.assert_array_equal(inside, fs.seg_label[k] == 1)
        # unjittered: the frustum holds (almost) all of the box's points in view
        f0 = training_frustums(i, fp, real, classes=types, min_height=0, jitter=0.0, augment=1, n_points=8192)
        in_box = points_in_boxes(fp.sparse_rect[:, :3], real.dimensions, real.location, real.rotation_y).sum(axis=1)
        for k in range(len(f0)):
            assert f0.n_candidates[k] < 8192
            pos = int(f0.seg_label[k, : f0.n_candidates[k]].sum())
            assert in_box[k] >= 9 and pos >= 0.99 * in_box[k] and pos <= in_box[k]
    assert n_boxes == 10


def test_frustum_set_concat_and_select(rng):
    calib, scan, _, _, box = _planted_scene(rng)
    fp = FramePoints.build(calib, (H, W), scan)
    dets = RgbDetections(np.zeros(2, np.int64), np.array(["Car", "Cyclist"]), np.array([0.5, 0.6]),
                         np.stack([box, box]), np.array(["x", "y"], dtype=object))
    a = detection_frustums(0, fp, dets, rng=rng)
    both = FrustumSet.concat([a, a])
    assert len(both) == 4 and list(both.types) == ["Car", "Cyclist", "Car", "Cyclist"]
    assert len(both.select(both.types == "Car")) == 2
    with pytest.raises(DataError, match="cannot concatenate"):  # sets read from different shard files
        FrustumSet.concat([a, FrustumSet.empty(512, labelled=False)])
    with pytest.raises(ValueError, match="nothing to concatenate"):
        FrustumSet.concat([])
