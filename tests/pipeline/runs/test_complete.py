"""``pipeline complete``: one real KITTI frame and small trees into depth PNGs, checked against an independent
projection; cached reruns, no network for the lidar maps, one-line errors naming the file."""

from __future__ import annotations

import os

import cv2
import numpy as np
import pytest

from pipeline.cli import build_parser, main
from pipeline.fsutil import HOST_TAG
from pipeline.kitti import calib as kcalib
from pipeline.kitti import files as kfiles

KINDS = ("sparse", "pseudo", "dense", "dense_pp")


def object_frame(kitti_samples, fid="000001"):
    t = kitti_samples / "object" / "training"
    return t / "image_2" / f"{fid}.png", t / "velodyne" / f"{fid}.bin", t / "calib" / f"{fid}.txt"


def png(path) -> np.ndarray:
    raw = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    assert raw is not None and raw.dtype == np.uint16 and raw.ndim == 2, path
    return raw


def independent_sparse_u16(image, scan, calib_file) -> np.ndarray:
    """The scan's in-image points as KITTI uint16 (m x 256), from the text of the calib file with plain numpy:
    x = P2 @ R0_rect @ Tr_velo_to_cam @ X, in front of the camera, inside the image, nearest depth per pixel."""
    kv = {}
    for line in calib_file.read_text().splitlines():
        if ":" in line:
            k, v = line.split(":", 1)
            kv[k.strip()] = np.array(v.split(), dtype=np.float64)
    P2 = kv["P2"].reshape(3, 4)
    R0 = np.eye(4)
    R0[:3, :3] = kv["R0_rect"].reshape(3, 3)
    Tr = np.eye(4)
    Tr[:3] = kv["Tr_velo_to_cam"].reshape(3, 4)
    pts = np.fromfile(scan, dtype=np.float32).reshape(-1, 4)[:, :3].astype(np.float64)
    x = P2 @ R0 @ Tr @ np.c_[pts, np.ones(len(pts))].T
    z = x[2]
    with np.errstate(divide="ignore", invalid="ignore"):
        u, v = np.round(x[0] / z), np.round(x[1] / z)
    H, W = cv2.imread(str(image)).shape[:2]
    ok = (z > 0) & (u >= 0) & (u < W) & (v >= 0) & (v < H)
    d = np.full((H, W), np.inf)
    np.minimum.at(d, (v[ok].astype(int), u[ok].astype(int)), z[ok])
    return np.where(np.isfinite(d), np.rint(d * 256), 0).astype(np.uint16)


def assert_sparse_matches(got: np.ndarray, want: np.ndarray) -> None:
    np.testing.assert_array_equal(got > 0, want > 0)  # exactly the scan's in-image pixels
    diff = np.abs(got.astype(np.int64) - want.astype(np.int64))
    assert diff.max() <= 1  # 1/256 m quantisation (float32 depths round a few ties the other way)
    assert (diff == 0).mean() > 0.999
    assert (want > 0).sum() > 10000  # a real scan: ~18,600 pixels of frame 000001


def assert_dense_consistent(maps: dict, top_third: int) -> None:
    dense, pp, pseudo = maps["dense"], maps["dense_pp"], maps["pseudo"]
    assert (dense[top_third:] > 0).mean() > 0.99 and (pseudo[top_third:] > 0).mean() > 0.99
    kept = pp > 0
    assert kept.mean() > 0.2
    np.testing.assert_array_equal(pp[kept], dense[kept])  # post-processing only removes pixels


# ----------------------------------------------------------------------------------------- one frame
def test_one_real_frame_from_a_scan_writes_four_pngs(kitti_samples, zero_residual, tmp_path, capsys,
                                                     one_torch_thread):
    image, scan, calib = object_frame(kitti_samples)
    out = tmp_path / "out"
    assert main(["complete", "--image", str(image), "--scan", str(scan), "--calib", str(calib), "--out", str(out),
                 "--weights", str(zero_residual), "--device", "cpu"]) == 0
    assert sorted(p.name for p in out.iterdir()) == sorted(f"{k}.png" for k in KINDS)
    maps = {k: png(out / f"{k}.png") for k in KINDS}
    assert_sparse_matches(maps["sparse"], independent_sparse_u16(image, scan, calib))
    assert_dense_consistent(maps, 375 // 3)
    # the zero-residual unit predicts the pseudo depth, clipped to its 2 m floor
    both = maps["pseudo"] >= 2 * 256
    assert np.abs(maps["dense"][both].astype(int) - maps["pseudo"][both]).max() <= 1
    assert "dense_pp.png" in capsys.readouterr().out


def test_one_real_frame_with_the_shipped_weights(kitti_samples, tmp_path, one_torch_thread):
    image, scan, calib = object_frame(kitti_samples)
    out = tmp_path / "out"
    assert main(["complete", "--image", str(image), "--scan", str(scan), "--calib", str(calib), "--out", str(out),
                 "--device", "cpu"]) == 0
    maps = {k: png(out / f"{k}.png") for k in KINDS}
    assert_dense_consistent(maps, 375 // 3)
    hit = maps["sparse"] > 0  # the prediction agrees with the scan where the scan has returns
    rel = np.abs(maps["dense"][hit].astype(float) - maps["sparse"][hit]) / maps["sparse"][hit]
    assert np.median(rel) < 0.05


def test_sparse_png_with_intrinsics_and_calib_give_the_same_maps(kitti_samples, zero_residual, tmp_path,
                                                                 one_torch_thread):
    image, scan, calib = object_frame(kitti_samples)
    a, b, c = tmp_path / "a", tmp_path / "b", tmp_path / "c"
    common = ["--weights", str(zero_residual), "--device", "cpu"]
    assert main(["complete", "--image", str(image), "--scan", str(scan), "--calib", str(calib), "--out", str(a),
                 *common]) == 0
    assert main(["complete", "--image", str(image), "--sparse", str(a / "sparse.png"), "--intrinsics",
                 "721.5377,721.5377,609.5593,172.854", "--out", str(b), *common]) == 0
    assert main(["complete", "--image", str(image), "--sparse", str(a / "sparse.png"), "--calib", str(calib),
                 "--out", str(c), "--what", "pseudo,dense", *common]) == 0
    np.testing.assert_array_equal(png(b / "sparse.png"), png(a / "sparse.png"))
    for k in ("pseudo", "dense"):  # made from the quantised sparse map: within a count or two of the scan's
        assert np.abs(png(b / f"{k}.png").astype(int) - png(a / f"{k}.png")).max() <= 2
    assert sorted(p.name for p in c.iterdir()) == ["dense.png", "pseudo.png"]
    for k in ("pseudo", "dense"):  # K (given or from the calibration) does not change the depth
        np.testing.assert_array_equal(png(c / f"{k}.png"), png(b / f"{k}.png"))


def test_what_sparse_loads_no_network(kitti_samples, tmp_path, monkeypatch):
    import pipeline.completion.backends as backends

    monkeypatch.setattr(backends, "load_completer", lambda *a, **k: pytest.fail("a network was loaded"))
    image, scan, calib = object_frame(kitti_samples)
    missing = tmp_path / "no-such-weights.pt"
    for what in ("sparse", "sparse,pseudo"):
        out = tmp_path / what
        assert main(["complete", "--image", str(image), "--scan", str(scan), "--calib", str(calib), "--out", str(out),
                     "--what", what, "--weights", str(missing)]) == 0
        assert sorted(p.stem for p in out.iterdir()) == sorted(what.split(","))
    assert_sparse_matches(png(tmp_path / "sparse" / "sparse.png"), independent_sparse_u16(image, scan, calib))
    # asking for a network map does read the weights: the same missing file is then the error
    assert main(["complete", "--image", str(image), "--scan", str(scan), "--calib", str(calib), "--out",
                 str(tmp_path / "d"), "--what", "dense", "--weights", str(missing)]) == 2


# ----------------------------------------------------------------------------------------- trees
def test_object_tree_layout_rerun_and_resume(tree, zero_residual, tmp_path, one_torch_thread, kitti_samples):
    from pipeline.runs.complete_frames import complete_tree

    out = tmp_path / "out"
    ids = sorted(p.stem for p in (tree / "training" / "calib").glob("*.txt"))
    assert len(ids) == 6
    res = complete_tree(tree, out, KINDS, weights=zero_residual, device="cpu", progress=False)
    assert (res.layout, res.frames, res.complete, res.computed) == ("object", 6, True, {"lidar": 6, "network": 6})
    for k in KINDS:
        assert sorted(p.stem for p in (out / "training" / k).glob("*.png")) == ids
    image, scan, calib = object_frame(kitti_samples, "000003")
    assert_sparse_matches(png(out / "training" / "sparse" / "000003.png"), independent_sparse_u16(image, scan, calib))
    mtimes = {p: p.stat().st_mtime_ns for p in out.rglob("*.png")}
    # a rerun skips every frame and rewrites nothing
    again = complete_tree(tree, out, KINDS, weights=zero_residual, device="cpu", progress=False)
    assert again.computed == {"lidar": 0, "network": 0} and again.complete
    assert {p: p.stat().st_mtime_ns for p in out.rglob("*.png")} == mtimes
    # a killed run: one map missing and a temporary left by a dead writer -> only that frame is redone
    (out / "training" / "dense_pp" / "000004.png").unlink()
    stale = out / "training" / "dense_pp" / f".000004.{HOST_TAG}-999999999.abcdef.tmp.png"
    stale.write_bytes(b"half")
    third = complete_tree(tree, out, KINDS, weights=zero_residual, device="cpu", progress=False)
    assert third.computed == {"lidar": 0, "network": 1}
    assert not stale.exists() and (out / "training" / "dense_pp" / "000004.png").is_file()


def test_tree_what_sparse_needs_no_weights_and_second_cli_run_skips(tree, tmp_path, capsys):
    out = tmp_path / "out"
    argv = ["complete", "--data", str(tree), "--out", str(out), "--what", "sparse",
            "--weights", str(tmp_path / "missing.pt")]
    assert main(argv) == 0
    assert len(list((out / "training" / "sparse").glob("*.png"))) == 6
    assert not (out / "training" / "dense").exists() and not (out / ".complete" / "network").exists()
    assert "6 frame-stages computed" in capsys.readouterr().out
    assert main(argv) == 0
    assert "0 frame-stages computed" in capsys.readouterr().out


def test_tree_shards_split_the_frames(tree, tmp_path):
    from pipeline.runs.complete_frames import complete_tree
    from pipeline.stages import Shard

    out = tmp_path / "out"
    first = complete_tree(tree / "training", out, ["sparse"], shard=Shard(0, 4), progress=False)
    assert first.computed == {"lidar": 2} and not first.complete  # frames 0 and 4 of 6
    assert sorted(p.stem for p in (out / "training" / "sparse").glob("*.png")) == ["000000", "000004"]
    for i in (1, 2, 3):
        last = complete_tree(tree / "training", out, ["sparse"], shard=Shard(i, 4), progress=False)
    assert last.complete and len(list((out / "training" / "sparse").glob("*.png"))) == 6


def test_odometry_sequence_projects_like_the_object_frame(kitti_samples, tmp_path):
    """An odometry sequence made of two object frames (calib.txt with Tr = R0_rect @ Tr_velo_to_cam) gives the
    same sparse maps as the object calibration does."""
    from pipeline.runs.complete_frames import complete_tree

    seq = tmp_path / "odometry" / "sequences" / "07"
    for i, fid in enumerate(("000001", "000002")):
        image, scan, calib = object_frame(kitti_samples, fid)
        (seq / "image_2").mkdir(parents=True, exist_ok=True)
        (seq / "velodyne").mkdir(exist_ok=True)
        os.symlink(image, seq / "image_2" / f"{i:06d}.png")
        os.symlink(scan, seq / "velodyne" / f"{i:06d}.bin")
    kcalib.write_odometry_calib(seq / "calib.txt", kcalib.read_object_calib(object_frame(kitti_samples)[2]))
    out = tmp_path / "out"
    res = complete_tree(seq, out, ["sparse"], progress=False)
    assert (res.layout, res.frames) == ("odometry", 2)
    got = png(out / "sequences" / "07" / "sparse" / "000000.png")
    assert_sparse_matches(got, independent_sparse_u16(*object_frame(kitti_samples)))
    # the whole tree finds the same sequence
    assert complete_tree(tmp_path / "odometry", out, ["sparse"], progress=False).computed == {"lidar": 0}


def test_depth_completion_drive_writes_kitti_layout(depth_tree, zero_residual, tmp_path, one_torch_thread):
    from pipeline.runs.complete_frames import complete_tree

    out = tmp_path / "out"
    res = complete_tree(depth_tree, out, KINDS, splits=["val"], weights=zero_residual, device="cpu", progress=False)
    assert (res.layout, res.frames, res.complete) == ("depth_completion", 2, True)
    drive = "2011_09_26_drive_0001_sync"
    src = depth_tree / "val" / drive / "proj_depth" / "velodyne_raw" / "image_02"
    for name in ("0000000000.png", "0000000001.png"):
        for folder in ("velodyne_raw", "pseudo", "dense", "dense_pp"):
            assert (out / drive / "proj_depth" / folder / "image_02" / name).is_file()
        np.testing.assert_array_equal(png(out / drive / "proj_depth" / "velodyne_raw" / "image_02" / name),
                                      png(src / name))
    # one drive folder as --data: the same frames, nothing to redo
    again = complete_tree(depth_tree / "val" / drive, out, KINDS, weights=zero_residual, device="cpu", progress=False)
    assert again.frames == 2


# ----------------------------------------------------------------------------------------- bad input
def _one_line_error(capsys, path_part: str) -> str:
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("error: ") and path_part in err[0], err
    return err[0]


def test_truncated_scan_is_one_line_naming_it(kitti_samples, tmp_path, capsys):
    image, scan, calib = object_frame(kitti_samples)
    bad = tmp_path / "cut.bin"
    bad.write_bytes(scan.read_bytes()[:1000 * 16 + 5])
    assert main(["complete", "--image", str(image), "--scan", str(bad), "--calib", str(calib),
                 "--out", str(tmp_path / "o"), "--what", "sparse"]) == 2
    assert "truncated" in _one_line_error(capsys, str(bad))
    assert not (tmp_path / "o" / "sparse.png").exists()


def test_missing_calibration_key_is_one_line_naming_it(kitti_samples, tmp_path, capsys):
    image, scan, calib = object_frame(kitti_samples)
    bad = tmp_path / "calib.txt"
    bad.write_text("".join(line + "\n" for line in calib.read_text().splitlines() if not line.startswith("R0_rect")))
    assert main(["complete", "--image", str(image), "--scan", str(scan), "--calib", str(bad),
                 "--out", str(tmp_path / "o")]) == 2
    assert "R0_rect" in _one_line_error(capsys, str(bad))


@pytest.mark.parametrize("text", ["721,721,609", "a,b,c,d", "0,721,609,172", "721,nan,609,172"])
def test_bad_intrinsics_are_one_line(kitti_samples, tmp_path, capsys, text):
    image, scan, calib = object_frame(kitti_samples)
    sparse = tmp_path / "sparse.png"
    kfiles.write_depth_png(sparse, np.zeros((375, 1242), np.float32))
    assert main(["complete", "--image", str(image), "--sparse", str(sparse), "--intrinsics", text,
                 "--out", str(tmp_path / "o"), "--what", "sparse"]) == 2
    assert repr(text) in _one_line_error(capsys, "--intrinsics")


def test_size_mismatch_names_the_sparse_file(kitti_samples, tmp_path, capsys):
    image, scan, calib = object_frame(kitti_samples)
    small = tmp_path / "small.png"
    kfiles.write_depth_png(small, np.ones((370, 1224), np.float32))
    assert main(["complete", "--image", str(image), "--sparse", str(small), "--out", str(tmp_path / "o"),
                 "--what", "sparse"]) == 2
    assert "1224x370" in _one_line_error(capsys, str(small))


def test_corrupt_image_is_named(kitti_samples, zero_residual, tmp_path, capsys):
    image, scan, calib = object_frame(kitti_samples)
    corrupt = tmp_path / "corrupt.png"
    corrupt.write_bytes(image.read_bytes()[:4000])
    assert main(["complete", "--image", str(corrupt), "--scan", str(scan), "--calib", str(calib),
                 "--out", str(tmp_path / "o"), "--weights", str(zero_residual), "--device", "cpu"]) == 2
    _one_line_error(capsys, str(corrupt))


def test_one_frame_and_tree_options_do_not_mix(tree, tmp_path, capsys):
    assert main(["complete", "--data", str(tree), "--image", "x.png", "--out", str(tmp_path)]) == 2
    assert "--image" in _one_line_error(capsys, "--data")
    assert main(["complete", "--out", str(tmp_path)]) == 2
    _one_line_error(capsys, "--image")


def test_complete_is_a_top_level_command_accepting_debug(tmp_path):
    args = build_parser().parse_args(["complete", "--out", str(tmp_path), "--debug", "--what", "sparse"])
    assert args.debug is True and args.what == ("sparse",) and args.func.__module__ == "pipeline.runs.complete"
    assert build_parser().parse_args(["--debug", "complete", "--out", "o"]).debug is True
    with pytest.raises(SystemExit) as e:
        build_parser().parse_args(["complete", "--out", "o", "--what", "sparse,depth"])
    assert e.value.code == 2


def test_debug_lets_the_data_error_through(kitti_samples, tmp_path):
    from pipeline.errors import DataError

    image, _, calib = object_frame(kitti_samples)
    with pytest.raises(DataError) as e:
        main(["complete", "--image", str(image), "--scan", str(tmp_path / "none.bin"), "--calib", str(calib),
              "--out", str(tmp_path / "o"), "--debug"])
    assert e.value.path == str(tmp_path / "none.bin")



@pytest.mark.slow  # the ONNX export alone takes about 20 s on one core
def test_onnxruntime_backend_gives_the_torch_maps(depth_tree, zero_residual, tmp_path, one_torch_thread):
    """The network is loaded through load_completer: an exported model run by onnxruntime writes the same maps."""
    pytest.importorskip("onnxruntime")
    pytest.importorskip("onnx")
    from pipeline.completion.onnx_export import export_onnx

    onnx_file = tmp_path / "zero.onnx"
    export_onnx(zero_residual, onnx_file, verify_sizes=[(32, 48)])
    drive = depth_tree / "val" / "2011_09_26_drive_0001_sync"
    rgb = drive / "image_02" / "data" / "0000000000.png"
    sparse = drive / "proj_depth" / "velodyne_raw" / "image_02" / "0000000000.png"
    outs = {}
    for backend, w in (("torch", zero_residual), ("onnxruntime", onnx_file)):
        outs[backend] = tmp_path / backend
        assert main(["complete", "--image", str(rgb), "--sparse", str(sparse), "--out", str(outs[backend]),
                     "--what", "dense", "--backend", backend, "--weights", str(w), "--device", "cpu"]) == 0
    a, b = png(outs["torch"] / "dense.png"), png(outs["onnxruntime"] / "dense.png")
    assert np.abs(a.astype(int) - b).max() <= 1


def test_workers_write_the_same_maps(tree, tmp_path):
    from pipeline.runs.complete_frames import complete_tree

    one, two = tmp_path / "one", tmp_path / "two"
    complete_tree(tree, one, ["sparse", "pseudo"], progress=False)
    res = complete_tree(tree, two, ["sparse", "pseudo"], workers=2, progress=False)
    assert res.computed == {"lidar": 6} and res.complete
    for p in sorted((one / "training").rglob("*.png")):
        np.testing.assert_array_equal(png(two / p.relative_to(one)), png(p))


# ----------------------------------------------------------------------------------------- KITTI raw drives
RAW_DATE = "2011_09_26"
RAW_DRIVE = f"{RAW_DATE}_drive_0001_sync"
RAW_FIDS = ("000001", "000002", "000003")  # object frames that share one calibration (a drive has one)


def make_raw_date(kitti_samples, root, fids=RAW_FIDS, drive=RAW_DRIVE):
    """``root/2011_09_26/<drive>/{image_02,velodyne_points}/data/<10 digits>.{png,bin}``: copies of the real object
    frames ``fids``, and 000001's object calibration written as the raw ``calib_{cam_to_cam,velo_to_cam}.txt`` of
    the date folder. Returns the drive folder."""
    import shutil

    d = root / RAW_DATE / drive
    (d / "image_02" / "data").mkdir(parents=True)
    (d / "velodyne_points" / "data").mkdir(parents=True)
    for i, fid in enumerate(fids):
        image, scan, calib = object_frame(kitti_samples, fid)
        assert calib.read_text() == object_frame(kitti_samples)[2].read_text()
        shutil.copyfile(image, d / "image_02" / "data" / f"{i:010d}.png")
        shutil.copyfile(scan, d / "velodyne_points" / "data" / f"{i:010d}.bin")
    c = kcalib.read_object_calib(object_frame(kitti_samples)[2])
    kcalib.write_raw_calib(d.parent / "calib_cam_to_cam.txt", d.parent / "calib_velo_to_cam.txt", c, (1242, 375))
    return d


def written(out) -> list[str]:
    """Every file below ``out`` except the caches' records, as relative paths."""
    return sorted(str(p.relative_to(out)) for p in out.rglob("*") if p.is_file() and ".complete" not in p.parts)


def test_raw_drive_velodyne_raw_is_the_one_frame_sparse_map(kitti_samples, tmp_path, monkeypatch, capsys):
    """A raw date folder -> KITTI's depth-completion tree; each velodyne_raw PNG is byte for byte the one-frame
    mode's sparse.png (object calib of the same numbers), no network is loaded, a rerun and the drive folder skip."""
    import pipeline.completion.backends as backends

    monkeypatch.setattr(backends, "load_completer", lambda *a, **k: pytest.fail("a network was loaded"))
    drive = make_raw_date(kitti_samples, tmp_path / "raw")
    out = tmp_path / "out"
    argv = ["complete", "--data", str(drive.parent), "--out", str(out), "--what", "sparse",
            "--weights", str(tmp_path / "missing.pt")]
    assert main(argv) == 0
    assert "raw tree, 3 frames: 3 frame-stages computed" in capsys.readouterr().out
    names = [f"{i:010d}.png" for i in range(3)]
    assert written(out) == [f"{RAW_DRIVE}/proj_depth/velodyne_raw/image_02/{n}" for n in names]
    calib = object_frame(kitti_samples)[2]
    for name, fid in zip(names, RAW_FIDS):
        image, scan, _ = object_frame(kitti_samples, fid)
        one = tmp_path / f"one-{fid}"
        assert main(["complete", "--image", str(image), "--scan", str(scan), "--calib", str(calib), "--out", str(one),
                     "--what", "sparse"]) == 0
        got = out / RAW_DRIVE / "proj_depth" / "velodyne_raw" / "image_02" / name
        assert got.read_bytes() == (one / "sparse.png").read_bytes()
        assert_sparse_matches(png(got), independent_sparse_u16(image, scan, calib))
    capsys.readouterr()
    mtimes = {p: p.stat().st_mtime_ns for p in out.rglob("*.png")}
    for data in (drive.parent, drive):  # the date folder again, then its drive: one cache, nothing to redo
        assert main([*argv[:2], str(data), *argv[3:]]) == 0
        assert "raw tree, 3 frames: 0 frame-stages computed" in capsys.readouterr().out
    assert {p: p.stat().st_mtime_ns for p in out.rglob("*.png")} == mtimes


def test_raw_drive_four_maps_split_and_skipped_frames(kitti_samples, zero_residual, tmp_path, capsys,
                                                      one_torch_thread):
    from pipeline.runs.complete_frames import complete_tree

    root = tmp_path / "raw"
    make_raw_date(kitti_samples, root, fids=("000001",), drive=f"{RAW_DATE}_drive_0005_sync")
    drive = make_raw_date(kitti_samples, tmp_path / "other", fids=("000002", "000003"))
    drive = drive.rename(root / RAW_DATE / RAW_DRIVE)
    (drive / "velodyne_points" / "data" / "0000000001.bin").unlink()  # an image without its scan
    out = tmp_path / "out"
    res = complete_tree(root / RAW_DATE, out, KINDS, splits=["0001"], weights=zero_residual, device="cpu",
                        progress=False)
    assert (res.layout, res.frames, res.complete) == ("raw", 1, True)
    assert res.skipped == (drive / "velodyne_points" / "data" / "0000000001.bin",)
    assert written(out) == [f"{RAW_DRIVE}/proj_depth/{k}/image_02/0000000000.png"
                            for k in ("dense", "dense_pp", "pseudo", "velodyne_raw")]
    maps = {k: png(out / RAW_DRIVE / "proj_depth" / ("velodyne_raw" if k == "sparse" else k) / "image_02" /
                   "0000000000.png") for k in KINDS}
    assert_sparse_matches(maps["sparse"], independent_sparse_u16(*object_frame(kitti_samples, "000002")))
    assert_dense_consistent(maps, 375 // 3)
    # the CLI names the skipped frame's missing file; the whole folder of dates holds both drives
    assert main(["complete", "--data", str(root), "--out", str(out), "--what", "sparse"]) == 0
    line = capsys.readouterr().out
    assert "raw tree, 2 frames (1 more skipped, image or scan missing: " in line
    assert str(drive / "velodyne_points" / "data" / "0000000001.bin") in line
    assert "1 frame-stages computed" in line  # the other drive's frame; drive 0001's is done
    assert main(["complete", "--data", str(root / RAW_DATE), "--out", str(out), "--what", "sparse",
                 "--split", "0007"]) == 2
    assert "0007" in _one_line_error(capsys, str(root / RAW_DATE))
    assert main(["complete", "--data", str(drive), "--out", str(out), "--what", "sparse",
                 "--split", f"{RAW_DATE}_drive_0005_sync"]) == 2
    _one_line_error(capsys, str(drive))


def _cut_scan(drive):
    bad = drive / "velodyne_points" / "data" / "0000000001.bin"
    bad.write_bytes(bad.read_bytes()[:1000 * 16 + 5])
    return bad, "truncated"


def _no_velo_to_cam(drive):
    (drive.parent / "calib_velo_to_cam.txt").unlink()
    return drive.parent / "calib_velo_to_cam.txt", "raw calibration file not found"


def _no_rect_key(drive):
    c2c = drive.parent / "calib_cam_to_cam.txt"
    c2c.write_text("".join(ln + "\n" for ln in c2c.read_text().splitlines() if not ln.startswith("R_rect_00")))
    return c2c, "R_rect_00"


def _corrupt_png(drive):
    bad = drive / "image_02" / "data" / "0000000001.png"
    bad.write_bytes(bad.read_bytes()[:20])
    return bad, "not a PNG"


@pytest.mark.parametrize("damage", [_cut_scan, _no_velo_to_cam, _no_rect_key, _corrupt_png])
def test_raw_drive_bad_files_are_one_line_naming_them(kitti_samples, tmp_path, capsys, damage):
    drive = make_raw_date(kitti_samples, tmp_path / "raw", fids=RAW_FIDS[:2])
    bad, what = damage(drive)
    assert main(["complete", "--data", str(drive), "--out", str(tmp_path / "o"), "--what", "sparse"]) == 2
    err = capsys.readouterr().err
    errors = [line for line in err.splitlines() if line.startswith("error:")]  # progress bars also write there
    assert len(errors) == 1 and errors[0].startswith(f"error: {bad}: ") and what in errors[0], err
    assert "Traceback" not in err
