"""OnnxCompleter: parity with the torch Completer on real KITTI frames of two sizes, settings from the metadata,
threads, devices and files that are not exported units."""

from __future__ import annotations

import numpy as np
import pytest

from pipeline.completion.backends import load_completer
from pipeline.completion.infer import Completer
from pipeline.errors import DataError

onnx = pytest.importorskip("onnx")
ort = pytest.importorskip("onnxruntime")

from pipeline.completion.onnx_infer import OnnxCompleter, thread_count  # noqa: E402  (needs the onnx extra)


def real_frame(kitti_samples, name: str, crop=None):
    """RGB (H, W, 3) uint8 and the scan's sparse depth (H, W) [m] of a real KITTI object frame (optionally the
    bottom ``crop[0]`` rows and centre ``crop[1]`` columns)."""
    from pipeline.kitti.calib import read_object_calib
    from pipeline.kitti.files import read_image, read_velodyne
    from pipeline.kitti.geometry import sparse_depth_from_scan

    train = kitti_samples / "object" / "training"
    rgb = read_image(train / "image_2" / f"{name}.png")
    sparse = sparse_depth_from_scan(read_velodyne(train / "velodyne" / f"{name}.bin"),
                                    read_object_calib(train / "calib" / f"{name}.txt"), rgb.shape[:2])
    if crop is not None:
        h, w = crop
        x0 = (rgb.shape[1] - w) // 2
        rgb, sparse = rgb[-h:, x0:x0 + w], sparse[-h:, x0:x0 + w]
    return np.ascontiguousarray(rgb), np.ascontiguousarray(sparse)


@pytest.mark.parametrize("name, crop", [("000001", None), ("000000", (256, 500))])
def test_onnx_matches_torch_within_a_millimetre_on_real_frames(onnx_unit, kitti_samples, one_torch_thread, name, crop):
    ckpt, path, _ = onnx_unit
    rgb, sparse = real_frame(kitti_samples, name, crop)
    assert sparse.shape == ((375, 1242) if crop is None else crop)  # neither a multiple of 16: padded, cropped
    torch_res = Completer.from_checkpoint(ckpt, device="cpu")(rgb, sparse)
    onnx_res = OnnxCompleter.from_onnx(path, device="cpu", threads=1)(rgb, sparse)
    assert onnx_res.dense.shape == sparse.shape and onnx_res.dense.dtype == np.float32
    assert np.abs(onnx_res.dense - torch_res.dense).max() < 1e-3
    # the same inputs reached both networks, and the network really changes the pseudo depth
    np.testing.assert_array_equal(onnx_res.inputs.sparse_in, torch_res.inputs.sparse_in)
    assert np.abs(onnx_res.dense - onnx_res.inputs.pseudo).max() > 0.5
    # post-processing (shared code) keeps the same pixels, but for ties at a threshold
    assert (onnx_res.dense_pp > 0).sum() == pytest.approx((torch_res.dense_pp > 0).sum(), abs=10)
    assert onnx_res.seconds > 0


def test_settings_and_floor_come_from_the_metadata(onnx_unit):
    _, path, _ = onnx_unit
    comp = OnnxCompleter.from_onnx(path, device="cpu", threads=1)
    assert (comp.rectification, comp.rectify_threshold_m, comp.min_depth_m) == (True, 0.8, 1.5)
    assert comp.meta["width"] == 0.05 and comp.providers == ["CPUExecutionProvider"]
    rng = np.random.default_rng(0)
    rgb = rng.integers(0, 256, (40, 70, 3), dtype=np.uint8)
    sparse = np.where(rng.random((40, 70)) < 0.1, 1.0, 0).astype(np.float32)  # 1 m: below the 1.5 m floor
    res = comp(rgb, sparse)
    assert res.dense.shape == (40, 70) and res.dense.min() == 1.5 and res.dense.max() <= 255.0  # the floor bites


def test_thread_count_from_argument_or_environment(onnx_unit, monkeypatch):
    _, path, _ = onnx_unit
    monkeypatch.setenv("OMP_NUM_THREADS", "2")
    assert thread_count() == 2 and thread_count(3) == 3
    comp = OnnxCompleter.from_onnx(path, device="cpu")
    assert comp.threads == 2 and comp.session.get_session_options().intra_op_num_threads == 2
    assert OnnxCompleter.from_onnx(path, device="cpu", threads=1).session.get_session_options().intra_op_num_threads == 1
    monkeypatch.delenv("OMP_NUM_THREADS")
    assert thread_count() == 0  # onnxruntime's default
    with pytest.raises(ValueError):
        thread_count(0)


def test_load_completer_routes_onnxruntime(onnx_unit):
    _, path, _ = onnx_unit
    comp = load_completer(path, "onnxruntime", "cpu")
    assert isinstance(comp, OnnxCompleter) and comp.path == path


@pytest.mark.skipif("CUDAExecutionProvider" in ort.get_available_providers(), reason="onnxruntime-gpu installed")
def test_cuda_without_the_cuda_provider_is_refused(onnx_unit):
    _, path, _ = onnx_unit
    with pytest.raises(DataError, match="CUDAExecutionProvider"):
        OnnxCompleter.from_onnx(path, device="cuda")


def _with_metadata(src, dst, **changes):
    model = onnx.load(str(src))
    props = {p.key: p.value for p in model.metadata_props}
    props.update(changes)
    props = {k: v for k, v in props.items() if v is not None}
    del model.metadata_props[:]
    onnx.helper.set_model_props(model, props)
    onnx.save(model, str(dst))
    return dst


def test_files_that_are_not_exported_units_are_refused(onnx_unit, tmp_path):
    _, path, _ = onnx_unit
    with pytest.raises(DataError, match="not found"):
        OnnxCompleter.from_onnx(tmp_path / "missing.onnx")
    garbage = tmp_path / "garbage.onnx"
    garbage.write_bytes(b"\x00\x01 not a protobuf" * 10)
    with pytest.raises(DataError, match="not a valid ONNX model") as e:
        OnnxCompleter.from_onnx(garbage)
    assert e.value.path == str(garbage)
    # a valid ONNX model of another exporter: an identity graph
    x = onnx.helper.make_tensor_value_info("x", onnx.TensorProto.FLOAT, [1])
    y = onnx.helper.make_tensor_value_info("y", onnx.TensorProto.FLOAT, [1])
    other = onnx.helper.make_model(onnx.helper.make_graph([onnx.helper.make_node("Identity", ["x"], ["y"])],
                                                          "g", [x], [y]), opset_imports=[onnx.helper.make_opsetid("", 18)])
    other.ir_version = 8
    ort.InferenceSession(other.SerializeToString())  # a model onnxruntime runs
    onnx.save(other, str(tmp_path / "other.onnx"))
    with pytest.raises(DataError, match="pipeline export onnx") as e:
        OnnxCompleter.from_onnx(tmp_path / "other.onnx")
    assert e.value.path == str(tmp_path / "other.onnx")


@pytest.mark.parametrize("changes, match", [({"denselidar.min_depth_m": "300.0"}, "min_depth_m"),
                                            ({"denselidar.rectify_threshold_m": None}, "lacks"),
                                            ({"denselidar.width": "{oops"}, "not JSON"),
                                            ({"denselidar.format_version": "99"}, "format")])
def test_tampered_metadata_is_the_files_fault(onnx_unit, tmp_path, changes, match):
    _, path, _ = onnx_unit
    bad = _with_metadata(path, tmp_path / "bad.onnx", **changes)
    with pytest.raises(DataError, match=match) as e:
        OnnxCompleter.from_onnx(bad, device="cpu")
    assert e.value.path == str(bad)
