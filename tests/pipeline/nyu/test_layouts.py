"""NYUv2 layouts: which one a path is, the labelled file's 2:1 split, Ma's frames by scene then number."""

from __future__ import annotations

import numpy as np
import pytest

from pipeline.errors import DataError
from pipeline.nyu.layouts import LABELLED_NAME, NyuLayout, detect_nyu_layouts, labelled_split

from .nyu_writers import labelled_storage, make_ma_tree, write_labelled


def test_labelled_split_is_two_thirds_then_one_third():
    six = labelled_split(6)
    assert list(six["train"]) == [0, 1, 2, 3] and list(six["test"]) == [4, 5]
    full = labelled_split(1449)
    assert (len(full["train"]), len(full["test"])) == (966, 483)
    for n in range(0, 20):
        s = labelled_split(n)
        assert list(s["train"]) + list(s["test"]) == list(range(n))
        assert len(s["train"]) == (2 * n) // 3
    with pytest.raises(ValueError):
        labelled_split(-1)


def _marked_labelled(path, n):
    """A labelled file whose frame i has depth i + 1 at (row 3, column 4)."""
    images, depths = labelled_storage(n)
    depths[:, 4, 3] = np.arange(1, n + 1)
    return write_labelled(path, images, depths)


def test_labelled_layout_from_the_file_or_its_folder(tmp_path):
    mat = _marked_labelled(tmp_path / LABELLED_NAME, 6)
    for given in (mat, tmp_path):
        lay = NyuLayout(given)
        assert lay.kind == "labelled" and lay.mat == mat and lay.splits == ("train", "test")
        train, test = lay.frames("train"), lay.frames("test")
        assert [f.index for f in train] == [0, 1, 2, 3] and [f.index for f in test] == [4, 5]
        assert [f.name for f in test] == ["0004", "0005"]
        assert all(f.path == mat for f in train + test)
    assert test[1].read().depth_m[3, 4] == 6.0 and train[0].read().depth_m[3, 4] == 1.0


def test_ma_layout_orders_by_scene_then_number(tmp_path):
    marks = make_ma_tree(tmp_path, {
        "train": {"kitchen_0001": ["10", "2", "1"], "bathroom_0002": ["00003"]},
        "val": {"office_0004": ["00001", "00002"]},
    })
    (tmp_path / "train" / "kitchen_0001" / "notes.h5").write_bytes(b"x")
    lay = NyuLayout(tmp_path)
    assert lay.kind == "ma_h5" and lay.splits == ("train", "val")
    train = lay.frames("train")
    assert [f.name for f in train] == ["bathroom_0002/00003", "kitchen_0001/1", "kitchen_0001/2", "kitchen_0001/10"]
    assert all(f.index is None and f.split == "train" for f in train)
    assert [p.name for p in lay.unlisted("train")] == ["notes.h5"]
    assert [f.name for f in lay.frames("val")] == ["office_0004/00001", "office_0004/00002"]
    assert train[3].read().depth_m[7, 9] == marks["train/kitchen_0001/10"]
    with pytest.raises(DataError, match="no split 'test'"):
        lay.frames("test")


def test_ma_layout_with_only_val(tmp_path):
    make_ma_tree(tmp_path, {"val": {"s": ["1"]}})
    assert NyuLayout(tmp_path).splits == ("val",)


def test_detection(tmp_path):
    mat = write_labelled(tmp_path / "lab" / "my_copy.mat", *labelled_storage(1))
    assert detect_nyu_layouts(mat) == ["labelled"]
    assert detect_nyu_layouts(tmp_path / "lab") == []  # a .mat not named as NYU's, inside a folder
    make_ma_tree(tmp_path / "ma", {"train": {"s": ["1"]}})
    assert detect_nyu_layouts(tmp_path / "ma") == ["ma_h5"]
    assert detect_nyu_layouts(tmp_path / "ma" / "train" / "s" / "1.h5") == []
    kitti = tmp_path / "kitti"  # a KITTI depth-completion tree also has train/ and val/, but no .h5
    (kitti / "train" / "2011_09_26_drive_0001_sync" / "proj_depth").mkdir(parents=True)
    (kitti / "val").mkdir()
    assert detect_nyu_layouts(kitti) == []
    assert detect_nyu_layouts(tmp_path / "missing") == []
    with pytest.raises(DataError, match="no NYUv2 layout recognised") as e:
        NyuLayout(kitti)
    assert e.value.path == str(kitti)


def test_a_folder_holding_both_layouts(tmp_path):
    write_labelled(tmp_path / LABELLED_NAME, *labelled_storage(3))
    make_ma_tree(tmp_path, {"train": {"s": ["1"]}})
    assert detect_nyu_layouts(tmp_path) == ["labelled", "ma_h5"]
    with pytest.raises(DataError, match="holds both NYUv2 layouts"):
        NyuLayout(tmp_path)
    assert len(NyuLayout(tmp_path, "labelled").frames("test")) == 1
    assert len(NyuLayout(tmp_path, "ma_h5").frames("train")) == 1


def test_bad_labelled_file_named_when_listing(tmp_path):
    mat = tmp_path / LABELLED_NAME
    mat.write_bytes(b"garbage")
    lay = NyuLayout(tmp_path)  # detection reads names only
    with pytest.raises(DataError, match="not an HDF5 file") as e:
        lay.frames("train")
    assert e.value.path == str(mat)
