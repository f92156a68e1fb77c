"""NYUv2 readers: MATLAB's column-major storage comes out at the right (row, column); bad files name themselves."""

from __future__ import annotations

import tracemalloc

import h5py
import numpy as np
import pytest

from pipeline.errors import DataError
from pipeline.nyu import files

from .nyu_writers import H, W, labelled_storage, write_labelled, write_ma


def test_labelled_pixels_placed_in_storage_order_land_at_row_and_column(tmp_path):
    images, depths = labelled_storage(3)
    images[1, 0, 600, 10] = 200  # frame 1, red, column 600, row 10
    images[1, 2, 5, 470] = 77  # frame 1, blue, column 5, row 470
    depths[1, 600, 10] = 3.5
    depths[2, 0, 479] = 9.0  # frame 2, bottom-left pixel
    path = write_labelled(tmp_path / "nyu_depth_v2_labeled.mat", images, depths)

    with files.LabelledFile(path) as f:
        assert len(f) == 3
        rgb, depth = f.read(1)
        _, depth2 = f.read(2)
    assert rgb.shape == (H, W, 3) and rgb.dtype == np.uint8 and rgb.flags.c_contiguous
    assert depth.shape == (H, W) and depth.dtype == np.float32 and depth.flags.c_contiguous
    assert rgb[10, 600, 0] == 200 and rgb[470, 5, 2] == 77 and np.count_nonzero(rgb) == 2
    assert depth[10, 600] == 3.5 and np.count_nonzero(depth) == 1
    assert depth2[479, 0] == 9.0 and np.count_nonzero(depth2) == 1

    again = files.read_frame(path, 1)
    assert np.array_equal(again.rgb, rgb) and np.array_equal(again.depth_m, depth)
    assert files.labelled_frame_count(path) == 3


def test_labelled_file_of_1449_frames_is_read_one_frame_at_a_time(tmp_path):
    path = tmp_path / "nyu_depth_v2_labeled.mat"
    with h5py.File(path, "w", userblock_size=512) as f:  # per-frame chunks; unwritten frames take no space
        img = f.create_dataset("images", (1449, 3, W, H), np.uint8, chunks=(1, 3, W, H))
        dep = f.create_dataset("depths", (1449, W, H), np.float32, chunks=(1, W, H))
        frame = np.zeros((W, H), np.float32)
        frame[100, 200] = 2.25  # column 100, row 200
        dep[1000] = frame
        img[1000, 1, 100, 200] = 9
    assert path.stat().st_size < 10e6

    with files.LabelledFile(path) as f:
        assert len(f) == 1449
        tracemalloc.start()
        rgb, depth = f.read(1000)
        _, peak = tracemalloc.get_traced_memory()
        tracemalloc.stop()
    assert peak < 30e6  # one frame is 2.1 MB; all 1449 would be 3.1 GB
    assert depth[200, 100] == 2.25 and rgb[200, 100, 1] == 9


def test_ma_pixels_land_at_row_and_column(tmp_path):
    rgb = np.zeros((3, H, W), np.uint8)
    rgb[1, 20, 630] = 99  # green, row 20, column 630
    depth = np.zeros((H, W), np.float32)
    depth[20, 630] = 4.25
    depth[479, 639] = 0.5
    path = write_ma(tmp_path / "00001.h5", rgb, depth)

    out_rgb, out_depth = files.read_ma_frame(path)
    assert out_rgb.shape == (H, W, 3) and out_rgb.dtype == np.uint8 and out_rgb.flags.c_contiguous
    assert out_rgb[20, 630, 1] == 99 and np.count_nonzero(out_rgb) == 1
    assert out_depth.dtype == np.float32 and out_depth[20, 630] == 4.25 and out_depth[479, 639] == 0.5
    assert np.count_nonzero(out_depth) == 2
    files.check_ma_frame(path)
    assert np.array_equal(files.read_frame(path).depth_m, out_depth)


def test_frame_index_out_of_range(tmp_path):
    path = write_labelled(tmp_path / "l.mat", *labelled_storage(2))
    with files.LabelledFile(path) as f, pytest.raises(IndexError, match="frame 2 out of range"):
        f.read(2)


def _bytes_cut(fraction=None, size=None):
    def cut(path):
        data = path.read_bytes()
        path.write_bytes(data[:int(len(data) * fraction) if size is None else size])
    return cut


def _overwrite(content):
    def write(path):
        path.write_bytes(content)
    return write


def _labelled(images_shape=(2, 3, W, H), images_dtype=np.uint8, depths_shape=(2, W, H), depths_dtype=np.float32):
    def make(path):
        images = None if images_shape is None else np.zeros(images_shape, images_dtype)
        depths = None if depths_shape is None else np.zeros(depths_shape, depths_dtype)
        write_labelled(path, images, depths)
    return make


def _ok_labelled(path):
    write_labelled(path, *labelled_storage(2))


def _then(*steps):
    def run(path):
        for s in steps:
            s(path)
    return run


@pytest.mark.parametrize("make, fragment", [
    (_then(_ok_labelled, _bytes_cut(0.5)), "truncated HDF5 file"),
    (_then(_ok_labelled, _bytes_cut(0.9)), "truncated HDF5 file"),
    (_then(_ok_labelled, _bytes_cut(size=300)), "MATLAB v7.3 header without the HDF5 data"),
    (_overwrite(b"MATLAB 5.0 MAT-file, Platform: PCWIN" + b"\0" * 200), "MATLAB v5 .mat file, not v7.3"),
    (_overwrite(b"<html>not found</html>"), "not an HDF5 file"),
    (_overwrite(b""), "empty file"),
    (_labelled(depths_shape=None), "dataset 'depths' missing (the file holds: images, labels)"),
    (_labelled(images_shape=None), "dataset 'images' missing"),
    (_labelled(depths_shape=(2, H, W)), "dataset 'depths' has shape (2, 480, 640), expected (N, 640, 480)"),
    (_labelled(images_shape=(2, H, W, 3)), "dataset 'images' has shape (2, 480, 640, 3), expected (N, 3, 640, 480)"),
    (_labelled(images_dtype=np.float32), "dataset 'images' has dtype float32, expected uint8"),
    (_labelled(depths_dtype=np.float64), "dataset 'depths' has dtype float64, expected float32"),
    (_labelled(depths_shape=(3, W, H)), "'images' holds 2 frames but 'depths' 3"),
    (_labelled(images_shape=(0, 3, W, H), depths_shape=(0, W, H)), "hold no frames"),
], ids=["truncated-half", "truncated-tail", "header-only", "matlab-v5", "html", "empty", "no-depths", "no-images",
        "depths-untransposed", "images-hwc", "images-float", "depths-double", "counts-differ", "no-frames"])
def test_bad_labelled_file_is_one_line_naming_it(tmp_path, make, fragment):
    path = tmp_path / "nyu_depth_v2_labeled.mat"
    make(path)
    with pytest.raises(DataError) as e:
        files.labelled_frame_count(path)
    assert e.value.path == str(path)
    assert fragment in e.value.message and "\n" not in str(e.value)


def test_labelled_group_instead_of_dataset(tmp_path):
    path = tmp_path / "l.mat"
    with h5py.File(path, "w") as f:
        f.create_dataset("images", data=np.zeros((1, 3, W, H), np.uint8))
        f.create_group("depths")
    with pytest.raises(DataError, match="'depths' is a group, expected a dataset") as e:
        files.LabelledFile(path)
    assert e.value.path == str(path)


def _ma(rgb_shape=(3, H, W), rgb_dtype=np.uint8, depth_shape=(H, W), depth_dtype=np.float32):
    def make(path):
        write_ma(path, None if rgb_shape is None else np.zeros(rgb_shape, rgb_dtype),
                 None if depth_shape is None else np.zeros(depth_shape, depth_dtype))
    return make


@pytest.mark.parametrize("make, fragment", [
    (_then(_ma(), _bytes_cut(0.5)), "truncated HDF5 file"),
    (_ma(rgb_dtype=np.float32), "dataset 'rgb' has dtype float32, expected uint8"),
    (_ma(rgb_shape=(H, W, 3)), "dataset 'rgb' has shape (480, 640, 3), expected (3, 480, 640)"),
    (_ma(depth_shape=(W, H)), "dataset 'depth' has shape (640, 480), expected (480, 640)"),
    (_ma(depth_dtype=np.uint16), "dataset 'depth' has dtype uint16, expected float32"),
    (_ma(rgb_shape=None), "dataset 'rgb' missing (the file holds: depth)"),
    (_ma(depth_shape=None), "dataset 'depth' missing (the file holds: rgb)"),
], ids=["truncated", "rgb-float", "rgb-hwc", "depth-transposed", "depth-uint16", "no-rgb", "no-depth"])
def test_bad_ma_file_is_one_line_naming_it(tmp_path, make, fragment):
    path = tmp_path / "scene" / "00003.h5"
    path.parent.mkdir()
    make(path)
    for read in (files.check_ma_frame, files.read_ma_frame):
        with pytest.raises(DataError) as e:
            read(path)
        assert e.value.path == str(path)
        assert fragment in e.value.message and "\n" not in str(e.value)


def test_missing_file(tmp_path):
    with pytest.raises(DataError, match="file not found") as e:
        files.read_ma_frame(tmp_path / "nope.h5")
    assert e.value.path == str(tmp_path / "nope.h5")
