"""Frustum sets on disk: the project's compact ``.npz`` shards, and F-PointNet's own pickle layout.

Shards: one ``<split>_<name>.npz`` per split and source (``name`` from :func:`detection.frustum.source_name`),
holding every array of a :class:`~detection.frustum.FrustumSet` plus a format version, read back with
``allow_pickle=False``.

F-PointNet pickles (written only; never load a pickle from a user's file, since unpickling runs code): a sequence of
``pickle.dump`` calls into one file, in the order F-PointNet's ``prepare_data.py`` writes them and its
``provider.FrustumDataset`` reads them back:

- ground-truth frustums (train/val): ``id_list, box2d_list, box3d_list, input_list, label_list, type_list,
  heading_list, size_list, frustum_angle_list`` (box3d: (8, 3) corners in rect; input: (K, 4) rect points with
  intensity; label: (K,) float 0/1; heading: ``rotation_y``; size: (3,) l, w, h; frustum angle
  ``-atan2(z, x)``);
- 2D-detection frustums: ``id_list, box2d_list, input_list, type_list, frustum_angle_list, prob_list``.

``prob_list`` is the 2D score. The pickle uses protocol 2, which Python 2 and 3 both read, and its arrays are
encoded as ``numpy.ndarray(shape, dtype, buffer)`` over a ``bytearray``, so that neither NumPy 2's
``numpy._core`` module path nor any other private name appears in it: NumPy 1.x (F-PointNet's Python 2 / TF1
environment) reads it back as writable arrays. Each ``input_list`` entry holds the frustum's N sampled points
(F-PointNet resamples N from them with replacement when it loads them).
"""

from __future__ import annotations

import io
import os
import pickle
import zipfile
from pathlib import Path
from typing import Sequence

import numpy as np

from detection.frustum import FrustumSet, check_source, source_name
from pipeline.errors import DataError
from pipeline.fsutil import atomic_path, write_bytes_atomic
from pipeline.kitti.geometry import box_corners

SHARD_VERSION = 1
PICKLE_PROTOCOL = 2

_REQUIRED = ("frame_ids", "types", "box2d", "rot_angle", "points_rect", "from_sparse", "scores", "n_candidates")
_OPTIONAL = ("seg_label", "box3d")


def shard_path(root: os.PathLike | str, split: str, source: str, policy: str = "pure") -> Path:
    """``<root>/<split>_<source>[+fill].npz``."""
    return Path(root) / f"{split}_{source_name(source, policy)}.npz"


def write_shard(path: os.PathLike | str, frustums: FrustumSet) -> Path:
    """Write a frustum set as one compressed ``.npz`` (atomically); returns the path."""
    arrays = {name: getattr(frustums, name) for name in _REQUIRED}
    for name in _OPTIONAL:
        if getattr(frustums, name) is not None:
            arrays[name] = getattr(frustums, name)
    arrays["version"] = np.array(SHARD_VERSION)
    arrays["source"] = np.array(frustums.source)
    arrays["policy"] = np.array(frustums.policy)
    arrays["n_points"] = np.array(frustums.n_points)
    with atomic_path(path) as tmp:
        _write_npz(tmp, arrays)
    return Path(path)


def _write_npz(path: Path, arrays: dict[str, np.ndarray]) -> None:
    """A compressed ``.npz`` that ``np.load`` reads, with fixed entry times: the same arrays give the same bytes
    (``np.savez_compressed`` stamps every entry with the time of writing)."""
    with zipfile.ZipFile(path, "w", compression=zipfile.ZIP_DEFLATED) as zf:
        for name in sorted(arrays):
            info = zipfile.ZipInfo(f"{name}.npy", date_time=(1980, 1, 1, 0, 0, 0))
            info.compress_type = zipfile.ZIP_DEFLATED
            buf = io.BytesIO()
            np.lib.format.write_array(buf, np.asanyarray(arrays[name]), allow_pickle=False)
            zf.writestr(info, buf.getvalue())


def read_shard(path: os.PathLike | str) -> FrustumSet:
    """Read a shard written by :func:`write_shard`; ``DataError`` naming the file for anything malformed."""
    path = Path(path)
    if not path.is_file():
        raise DataError("frustum shard not found", path)
    try:
        with np.load(path, allow_pickle=False) as z:
            data = {k: z[k] for k in z.files}
    except (OSError, ValueError, EOFError) as e:
        raise DataError(f"not a readable .npz frustum shard ({e})", path) from None
    missing = [k for k in (*_REQUIRED, "version", "source", "policy") if k not in data]
    if missing:
        raise DataError(f"frustum shard lacks {missing}", path)
    if int(data["version"]) != SHARD_VERSION:
        raise DataError(f"frustum shard version {int(data['version'])}, expected {SHARD_VERSION}", path)
    if ("seg_label" in data) != ("box3d" in data):
        raise DataError("frustum shard has only one of seg_label / box3d", path)
    try:
        source, policy = str(data["source"]), str(data["policy"])
        check_source(source, policy)
        return FrustumSet(
            frame_ids=data["frame_ids"].astype(np.int64), types=data["types"].astype("<U16"),
            box2d=data["box2d"].astype(np.float64), rot_angle=data["rot_angle"].astype(np.float64),
            points_rect=data["points_rect"].astype(np.float32), from_sparse=data["from_sparse"].astype(bool),
            seg_label=data["seg_label"].astype(np.uint8) if "seg_label" in data else None,
            scores=data["scores"].astype(np.float64),
            box3d=data["box3d"].astype(np.float64) if "box3d" in data else None,
            n_candidates=data["n_candidates"].astype(np.int64), source=source, policy=policy,
        )
    except DataError as e:
        raise DataError(e.message, path) from None


def read_shards(paths: Sequence[os.PathLike | str]) -> FrustumSet:
    """Read and concatenate several shards (same N, source, policy and labelling)."""
    return FrustumSet.concat([read_shard(p) for p in paths])


# ----------------------------------------------------------------------------------------- F-PointNet pickles
class _Py2CompatiblePickler(pickle.Pickler):
    """Protocol-2 pickler writing arrays as ``numpy.ndarray(shape, dtype, bytearray)`` and NumPy scalars as
    Python numbers, so the file names only ``numpy.ndarray``, ``numpy.dtype`` and builtins."""

    def reducer_override(self, obj):  # noqa: D401 - pickle hook
        if isinstance(obj, np.ndarray):
            if obj.dtype.hasobject:
                raise DataError("object arrays cannot go into an F-PointNet pickle")
            a = np.ascontiguousarray(obj, dtype=obj.dtype.newbyteorder("<"))
            return np.ndarray, (a.shape, a.dtype, bytearray(a.tobytes()))
        if isinstance(obj, np.generic):
            return type(obj.item()), (obj.item(),)
        return NotImplemented


def _dump_lists(path: os.PathLike | str, lists: Sequence[list]) -> Path:
    buf = io.BytesIO()
    pickler = _Py2CompatiblePickler(buf, protocol=PICKLE_PROTOCOL)
    for lst in lists:
        pickler.dump(lst)
        pickler.clear_memo()
    return write_bytes_atomic(path, buf.getvalue())


def fpointnet_lists(frustums: FrustumSet) -> dict[str, list]:
    """The F-PointNet lists of a frustum set, in F-PointNet's names (labelled sets give all ten; detection sets
    give ``id_list, box2d_list, input_list, type_list, frustum_angle_list, prob_list``)."""
    f = len(frustums)
    out: dict[str, list] = {
        "id_list": [int(v) for v in frustums.frame_ids],
        "box2d_list": [frustums.box2d[i].astype(np.float64) for i in range(f)],
        "input_list": [frustums.points_rect[i].astype(np.float32) for i in range(f)],
        "type_list": [str(t) for t in frustums.types],
        "frustum_angle_list": [float(a) for a in frustums.frustum_angle],
        "prob_list": [float(s) for s in frustums.scores],
    }
    if frustums.has_labels:
        b = frustums.box3d
        corners = box_corners(b[:, 0:3], b[:, 3:6], b[:, 6]) if f else np.zeros((0, 8, 3))
        out["box3d_list"] = [corners[i] for i in range(f)]
        out["label_list"] = [frustums.seg_label[i].astype(np.float64) for i in range(f)]
        out["heading_list"] = [float(v) for v in b[:, 6]]
        out["size_list"] = [b[i, [2, 1, 0]].astype(np.float64) for i in range(f)]
    return out


GT_PICKLE_ORDER = ("id_list", "box2d_list", "box3d_list", "input_list", "label_list", "type_list", "heading_list",
                   "size_list", "frustum_angle_list")
"""What F-PointNet's loader reads from a ground-truth frustum pickle, in order."""

DETECTION_PICKLE_ORDER = ("id_list", "box2d_list", "input_list", "type_list", "frustum_angle_list", "prob_list")
"""What F-PointNet's loader reads from a 2D-detection frustum pickle (``from_rgb_detection``), in order."""


def write_fpointnet_pickle(path: os.PathLike | str, frustums: FrustumSet) -> Path:
    """Write a frustum set in F-PointNet's pickle layout (ground-truth or 2D-detection variant by labelling)."""
    lists = fpointnet_lists(frustums)
    order = GT_PICKLE_ORDER if frustums.has_labels else DETECTION_PICKLE_ORDER
    return _dump_lists(path, [lists[k] for k in order])


def pickle_globals(data: bytes) -> set[tuple[str, str]]:
    """The ``(module, name)`` globals a protocol-2 pickle refers to (to check what a reader must import)."""
    import pickletools

    return {tuple(arg.split(" ", 1)) for op, arg, _ in pickletools.genops(data) if op.name == "GLOBAL"}


__all__ = ["shard_path", "write_shard", "read_shard", "read_shards", "write_fpointnet_pickle", "fpointnet_lists",
           "pickle_globals", "GT_PICKLE_ORDER", "DETECTION_PICKLE_ORDER"]
