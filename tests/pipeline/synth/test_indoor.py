"""The indoor world (``pipeline data synth --preset indoor``) against the NYUv2 readers, hand-made rooms with known
distances, a direct open3d cast, and itself (determinism, resuming)."""

from __future__ import annotations

import hashlib
from pathlib import Path

import cv2
import numpy as np
import open3d as o3d
import pytest

from pipeline.cli import main
from pipeline.errors import DataError
from pipeline.nyu.check import check_nyu
from pipeline.nyu.layouts import NyuLayout
from pipeline.nyu.protocol import nyu_intrinsics
from pipeline.synth import indoor_furniture as F
from pipeline.synth import indoor_writers
from pipeline.synth import meshes as M
from pipeline.synth.indoor_render import IndoorRenderer
from pipeline.synth.indoor_rooms import build_room, empty_room
from pipeline.synth.indoor_scene import IndoorMaterial, Room, camera_pose, camera_walk, room_rng
from pipeline.synth.indoor_textures import indoor_textures
from pipeline.synth.indoor_writers import MANIFEST, IndoorRequest, RoomJob, RoomTask, ensure_indoor, render_indoor
from pipeline.synth.presets import INDOOR_PRESETS, IndoorPreset, embedded_root

SEED = 4
SMALL = IndoorPreset("indoor-test", train_rooms=1, val_rooms=1, frames_per_room=3)
PRINCIPAL_RC = (254, 326)  # the pixel nearest NYUv2's principal point (cy 253.74, cx 325.58)


def _hashes(root: Path) -> dict[str, str]:
    return {str(p.relative_to(root)): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(root.rglob("*")) if p.is_file()}


@pytest.fixture(scope="module")
def tree(tmp_path_factory) -> Path:
    """The small preset, seed 4, rendered with two worker processes."""
    root = tmp_path_factory.mktemp("indoor") / "nyu"
    render_indoor(root, SMALL, seed=SEED, workers=2, progress=False)
    return root


# ----------------------------------------------------------------------------------------- hand-made rooms
def test_camera_pose_axes():
    T = camera_pose([1.0, 2.0, 1.5], yaw=np.pi / 2, pitch=0.0)
    np.testing.assert_allclose(T[:3, :3] @ T[:3, :3].T, np.eye(3), atol=1e-12)
    assert np.isclose(np.linalg.det(T[:3, :3]), 1.0)
    np.testing.assert_allclose(T[:3, 2], [0, 1, 0], atol=1e-12)  # forward: +y
    np.testing.assert_allclose(T[:3, 0], [1, 0, 0], atol=1e-12)  # image right: +x
    np.testing.assert_allclose(T[:3, 1], [0, 0, -1], atol=1e-12)  # image down: -z
    assert camera_pose([0, 0, 0], 0.0, -0.3)[2, 2] < 0  # pitched down looks down


def test_wall_at_a_known_distance():
    """Camera at (2, 1, 1.5) m looking along +y at the wall y = 5 m of an empty 4 x 5 x 2.7 m room: every pixel
    that sees that wall has depth 4 m (a plane square to the optical axis), the principal pixel included."""
    room = empty_room((4.0, 5.0, 2.7))
    r = IndoorRenderer(room, indoor_textures(SEED))
    frame = r.render(camera_pose([2.0, 1.0, 1.5], np.pi / 2, 0.0), np.random.default_rng(0))
    d = frame.depth_m
    assert d.shape == (480, 640) and d.dtype == np.float32
    assert abs(d[PRINCIPAL_RC] - 4.0) < 1e-4
    # rays of rows 110-440 and columns 80-570 meet the far wall inside it (x in (0, 4), z in (0, 2.7) m)
    np.testing.assert_allclose(d[110:441, 80:571], 4.0, atol=1e-4)
    # the floor's bottom row: depth = 1.5 m * fy / (479 - cy) (the ray falls 1.5 m at that depth)
    K = nyu_intrinsics()
    np.testing.assert_allclose(d[479, 326], 1.5 * K[1, 1] / (479 - K[1, 2]), rtol=1e-4)
    assert frame.rgb.dtype == np.uint8 and frame.rgb.shape == (480, 640, 3)


def test_light_and_shadow_in_a_hand_made_room():
    """Floor irradiance by hand: ambient + I cos / d^2 from the light 0.12 m below the ceiling's middle; under a
    board hung between the light and the floor, the ambient alone."""
    room = empty_room((4.0, 5.0, 2.7))
    (light,) = room.lights
    p = np.array([[2.0, 2.5, 0.0], [0.2, 0.2, 0.0]], np.float32)  # under the light; in a corner
    n = np.array([[0, 0, 1.0]] * 2, np.float32)
    d = light.position_m - p[1]
    expected = [room.ambient[0] + light.intensity[0] / 2.58 ** 2,
                room.ambient[0] + light.intensity[0] * d[2] / np.linalg.norm(d) ** 3]
    irr = IndoorRenderer(room, indoor_textures(SEED)).irradiance(p, n)
    np.testing.assert_allclose(irr[:, 0], expected, rtol=1e-4)
    board = M.part(*M.box(1.5, 2.0, 1.0, 2.5, 3.0, 1.05, bottom=True), IndoorMaterial.WOOD)
    shaded = Room("board", room.size_m, M.concat([room.mesh, board]), room.lights, room.ambient)
    irr = IndoorRenderer(shaded, indoor_textures(SEED)).irradiance(p, n)
    np.testing.assert_allclose(irr[0], room.ambient, rtol=1e-5)  # in the board's shadow
    np.testing.assert_allclose(irr[1, 0], expected[1], rtol=1e-4)  # the corner still sees the light


# ----------------------------------------------------------------------------------------- rooms, walks
def test_rooms_fit_under_ten_metres_and_walks_stand_free():
    for i in range(12):
        room = build_room(SEED, i)
        W, L, H = room.size_m
        assert np.hypot(np.hypot(W, L), H) < 10.0
        poses = camera_walk(room, room_rng(SEED, i, 1), 5)
        assert poses.shape == (5, 4, 4)
        assert all(1.19 <= T[2, 3] <= 1.71 and room.is_free(T[:2, 3]) for T in poses)
        assert all(T[2, 2] < 0 for T in poses)  # looking down a little


@pytest.mark.parametrize("make", [
    lambda r: F.table(r, 1.2, 0.8, 0.75), lambda r: F.chair(r), lambda r: F.bookshelf(r, 0.9, 1.8),
    lambda r: F.cabinet(r, 1.0, 0.5, 0.9, drawers=True), lambda r: F.cabinet(r, 1.2, 0.6, 2.0), lambda r: F.bed(r),
    lambda r: F.sofa(r, 3), lambda r: F.tv_stand(r, 1.5), lambda r: F.desk(r), lambda r: F.kitchen_run(r, 2.8, 2.7),
    lambda r: F.plant(r), lambda r: F.floor_lamp(r), lambda r: F.rug(r, 2.0, 1.4)])
def test_furniture_stays_within_its_footprint(make):
    """Every piece lies within its footprint (handles and duvets may overhang by 3 cm), on the floor, below its
    stated top (the placement in a room relies on both)."""
    for k in range(8):
        item = make(np.random.default_rng(k))
        lo, hi = item.mesh.bounds()
        assert lo[0] >= -item.w / 2 - 0.03 and hi[0] <= item.w / 2 + 0.03, (k, lo, hi, item.w)
        assert lo[1] >= -item.d / 2 - 0.03 and hi[1] <= item.d / 2 + 0.03, (k, lo, hi, item.d)
        assert lo[2] >= -1e-9 and hi[2] <= item.height_m + 0.45  # clutter on a top may rise above it


def test_nothing_pokes_through_the_shell():
    """Everything but the six shell slabs (the first instances) lies inside [0, W] x [0, L] x [0, H]."""
    for i in range(12):
        room = build_room(SEED, i)
        W, L, H = room.size_m
        inner = room.mesh.triangles[room.mesh.instance > 6].ravel()
        v = room.mesh.vertices[inner]
        assert (v >= -1e-6).all() and (v <= np.array([W, L, H]) + 1e-6).all(), (i, v.min(0), v.max(0), room.size_m)


def test_the_preset_and_its_folder(monkeypatch):
    pre = INDOOR_PRESETS["indoor"]
    n = pre.train_frames + pre.val_frames
    assert n <= 1449 and abs(pre.train_frames / n - 2 / 3) < 0.02
    assert [j.split for j in indoor_writers.plan_rooms(pre)].count("val") == pre.val_rooms
    monkeypatch.delenv("DENSELIDAR_DATA_DIR", raising=False)
    assert embedded_root("indoor", 3) == Path("data/synth/indoor-seed3")


# ----------------------------------------------------------------------------------------- the written tree
@pytest.mark.slow
def test_tree_reads_back_through_pipeline_nyu(tree):
    lay = NyuLayout(tree)
    assert lay.kind == "ma_h5" and lay.splits == ("train", "val")
    for split in ("train", "val"):
        frames = lay.frames(split)
        assert [f.name.split("/")[1] for f in frames] == ["00001", "00002", "00003"]
        for f in frames:
            rgb, depth = f.read()
            assert rgb.shape == (480, 640, 3) and rgb.dtype == np.uint8
            assert depth.shape == (480, 640) and depth.dtype == np.float32
            assert np.isfinite(depth).all() and depth.min() > 0.2 and depth.max() < 10.0  # dense, within 10 m
    assert "not NYUv2" in (tree / "SYNTHETIC.md").read_text()


@pytest.mark.slow
def test_data_check_accepts_the_tree(tree, capsys):
    assert all(r.ok for r in check_nyu(tree))
    assert main(["data", "check", str(tree)]) == 0
    out = capsys.readouterr().out.splitlines()
    assert out[0] == f"{tree}: NYUv2 ma-h5 layout"
    assert out[1:5] == ["  train: frames: 3", "  train: scenes: 1", "  val: frames: 3", "  val: scenes: 1"]
    assert out[-1] == "OK"


@pytest.mark.slow
def test_principal_pixel_matches_a_direct_cast(tree):
    """The written depth at the principal pixel equals an open3d cast of the room's mesh along that pixel's ray."""
    lay = NyuLayout(tree)
    K_inv = np.linalg.inv(nyu_intrinsics())
    for index, split in ((0, "train"), (1, "val")):
        room = build_room(SEED, index)
        poses = camera_walk(room, room_rng(SEED, index, 1), SMALL.frames_per_room)
        scene = o3d.t.geometry.RaycastingScene()
        scene.add_triangles(o3d.core.Tensor(room.mesh.vertices.astype(np.float32)),
                            o3d.core.Tensor(room.mesh.triangles.astype(np.uint32)))
        frames = lay.frames(split)
        for T, f in zip(poses, frames):
            d_cam = K_inv @ np.array([PRINCIPAL_RC[1], PRINCIPAL_RC[0], 1.0])
            d_world = T[:3, :3] @ d_cam
            ray = np.concatenate([T[:3, 3], d_world]).astype(np.float32)[None]
            t = float(scene.cast_rays(o3d.core.Tensor(ray))["t_hit"].numpy()[0])
            depth = t * d_cam[2]  # z in the camera frame
            assert abs(f.read().depth_m[PRINCIPAL_RC] - depth) < 1e-3


@pytest.mark.slow
def test_val_rooms_differ_from_train_rooms(tree):
    lay = NyuLayout(tree)
    train = {f.name.split("/")[0] for f in lay.frames("train")}
    val = {f.name.split("/")[0] for f in lay.frames("val")}
    assert train and val and not train & val
    rooms = [build_room(SEED, i) for i in range(6)]
    assert len({(r.size_m, len(r.mesh)) for r in rooms}) == 6  # each room its own draw
    rgb_train = lay.frames("train")[0].read().rgb
    assert all(np.abs(f.read().rgb.astype(int) - rgb_train).mean() > 10 for f in lay.frames("val"))


@pytest.mark.slow
def test_rgb_has_texture(tree):
    lay = NyuLayout(tree)
    orb = cv2.ORB_create(nfeatures=5000)
    counts = []
    for split in lay.splits:
        for f in lay.frames(split):
            rgb = f.read().rgb
            assert rgb.std() > 20
            counts.append(len(orb.detect(cv2.cvtColor(rgb, cv2.COLOR_RGB2GRAY), None)))
    assert min(counts) >= 100 and np.median(counts) >= 200, counts


@pytest.mark.slow
def test_same_seed_same_bytes_other_seed_other_bytes(tree, tmp_path):
    """Room 0 rendered again in this process (no workers) gives the same files; another seed other files."""
    ref = {k: v for k, v in _hashes(tree).items() if k.startswith("train/")}
    for seed, same in ((SEED, True), (SEED + 1, False)):
        out = tmp_path / f"s{seed}"
        RoomTask(IndoorRequest(SMALL, seed), str(out))(RoomJob(0, "train"))
        new = _hashes(out)
        assert len(new) == 3
        assert (new == ref) is same


@pytest.mark.slow
def test_finished_tree_is_reused_and_cli_reports_it(tree, monkeypatch, capsys):
    res = render_indoor(tree, SMALL, seed=SEED, progress=False)
    assert res.reused and res.counts["train_frames"] == 3 and res.counts["val_rooms"] == 1
    monkeypatch.setitem(INDOOR_PRESETS, SMALL.name, SMALL)
    assert ensure_indoor(tree, SMALL.name, SEED) == tree
    assert main(["data", "synth", "--preset", SMALL.name, "--out", str(tree), "--seed", str(SEED)]) == 0
    out = capsys.readouterr().out
    assert "up to date" in out and "3 train frames (1 rooms) + 3 val frames (1 rooms)" in out


def test_cli_indoor_dispatch_and_refusals(tmp_path, monkeypatch, capsys):
    seen = {}

    def fake(out, preset, seed, workers, force):
        seen.update(out=out, preset=preset, seed=seed, workers=workers)
        raise DataError("stop here", out)

    monkeypatch.setattr(indoor_writers, "render_indoor", fake)
    code = main(["data", "synth", "--preset", "indoor", "--out", str(tmp_path / "w"), "--seed", "7", "--workers", "2"])
    assert code == 2 and seen == {"out": tmp_path / "w", "preset": "indoor", "seed": 7, "workers": 2}
    capsys.readouterr()
    code = main(["data", "synth", "--preset", "indoor", "--out", str(tmp_path / "w"), "--trajectory", "poses.txt"])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1 and "--trajectory applies to the street presets" in err[0]
    (tmp_path / "x").mkdir()
    (tmp_path / "x" / "mine.txt").write_text("mine")
    with pytest.raises(DataError, match="holds something else"):
        render_indoor(tmp_path / "x", SMALL, seed=SEED, progress=False)


@pytest.mark.slow
def test_a_killed_render_resumes_per_room(tree, tmp_path, monkeypatch):
    out = tmp_path / "w"
    calls = []
    real = RoomTask.__call__

    def failing(self, job):
        calls.append(job.name)
        if job.split == "val":
            raise RuntimeError("killed")
        return real(self, job)

    monkeypatch.setattr(RoomTask, "__call__", failing)
    with pytest.raises(RuntimeError, match="killed"):
        render_indoor(out, SMALL, seed=SEED, workers=1, progress=False)
    partial = out.with_name("w.partial")
    assert not out.exists() and not (partial / MANIFEST).exists()
    assert sorted(p.stem for p in (partial / ".frames").glob("*.json")) == ["room0000"]
    calls.clear()

    def recording(self, job):
        calls.append(job.name)
        return real(self, job)

    monkeypatch.setattr(RoomTask, "__call__", recording)
    res = render_indoor(out, SMALL, seed=SEED, workers=1, progress=False)
    assert calls == ["room0001"] and not res.reused  # only the room that had not finished
    assert not partial.exists() and (out / MANIFEST).is_file()
    assert _hashes(out) == _hashes(tree)  # killed, resumed, one process: the bytes of one run with two workers
