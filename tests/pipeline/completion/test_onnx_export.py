"""ONNX export of a completion unit: dynamic H and W, metadata, verification, atomic writes, bad checkpoints."""

from __future__ import annotations

import hashlib
import json

import numpy as np
import pytest
import torch

from pipeline.completion.infer import Completer
from pipeline.completion.model import DCU
from pipeline.errors import DataError

onnx = pytest.importorskip("onnx")
pytest.importorskip("onnxruntime")

from pipeline.completion import onnx_export  # noqa: E402  (needs the onnx extra)
from pipeline.completion.onnx_infer import make_session  # noqa: E402


def test_graph_inputs_outputs_and_dynamic_sizes(onnx_unit):
    _, path, _ = onnx_unit
    graph = onnx.load(str(path)).graph
    assert [i.name for i in graph.input] == ["rgb", "sparse", "pseudo"]
    assert [o.name for o in graph.output] == ["depth"]
    for inp, channels in zip(graph.input, (3, 1, 1)):
        dims = inp.type.tensor_type.shape.dim
        assert [d.dim_value for d in dims[:2]] == [1, channels]
        assert all(d.dim_param and not d.dim_value for d in dims[2:])  # symbolic H and W, not fixed numbers


@pytest.mark.parametrize("hw", [(352, 1216), (256, 512)])
def test_exported_graph_matches_torch_at_two_sizes(onnx_unit, hw, one_torch_thread):
    ckpt, path, _ = onnx_unit
    model = Completer.from_checkpoint(ckpt, device="cpu").model
    session, _ = make_session(path, "cpu", threads=1)
    args = onnx_export.random_inputs(*hw, seed=5)
    with torch.inference_mode():
        want = model(*args).numpy()
    got = session.run(["depth"], {n: a.numpy() for n, a in zip(("rgb", "sparse", "pseudo"), args)})[0]
    assert got.shape == (1, 1, *hw)
    assert np.abs(got - want).max() < 1e-3
    assert np.abs(want - args[2].numpy()).max() > 0.5  # the residual is not zero: the body is under test


def test_metadata_holds_the_checkpoint_settings_and_hash(onnx_unit):
    ckpt, path, res = onnx_unit
    props = {p.key: p.value for p in onnx.load(str(path)).metadata_props}
    sha = hashlib.sha256(ckpt.read_bytes()).hexdigest()
    assert json.loads(props["denselidar.source_sha256"]) == sha == res.source_sha256
    want = {"width": 0.05, "residual": True, "depth_input": "sparse_pseudo", "rectification": True,
            "rectify_threshold_m": 0.8, "min_depth_m": 1.5}
    assert {k: json.loads(props["denselidar." + k]) for k in want} == want
    assert props["denselidar.exporter"] == onnx_export.EXPORTER
    assert res.metadata["min_depth_m"] == 1.5 and res.max_abs_diff_m < 1e-3
    assert res.verified_sizes == onnx_export.VERIFY_SIZES and onnx_export.TRACE_SIZE not in res.verified_sizes


def test_a_checkpoint_without_a_floor_records_the_default_floor(tmp_path):
    m = DCU(width=0.05)
    comp = Completer(m, {**m.hparams, "rectification": False}, device="cpu")
    props = onnx_export.export_metadata(comp, tmp_path / "m.pt", "ab" * 32)
    meta = onnx_export.read_metadata(props, tmp_path / "m.onnx")
    assert meta["min_depth_m"] == 2.0 and meta["rectification"] is False and meta["rectify_threshold_m"] == 1.0


def test_verification_fails_for_a_graph_of_other_weights(onnx_unit):
    _, path, _ = onnx_unit
    torch.manual_seed(1)
    other = DCU(width=0.05)
    torch.nn.init.normal_(other.head.weight, std=0.1)
    session, _ = make_session(path, "cpu", threads=1)
    with pytest.raises(onnx_export.ExportError, match="differs from torch"):
        onnx_export.verify_export(other.for_inference(), session, [(32, 48)])


def test_a_bad_checkpoint_is_the_files_fault_and_writes_nothing(tmp_path):
    bad = tmp_path / "bad.pt"
    bad.write_bytes(b"not a checkpoint")
    out = tmp_path / "out" / "m.onnx"
    with pytest.raises(DataError) as e:
        onnx_export.export_onnx(bad, out)
    assert e.value.path == str(bad)
    assert not out.exists()
    with pytest.raises(DataError, match="not found"):
        onnx_export.export_onnx(tmp_path / "missing.pt", out)


def test_a_failed_export_leaves_the_old_file_and_no_temporary(onnx_unit, tmp_path, monkeypatch):
    ckpt, path, _ = onnx_unit
    out = tmp_path / "m.onnx"
    out.write_bytes(b"old")
    monkeypatch.setattr(onnx_export, "to_onnx_model", lambda *a, **k: onnx.load(str(path)))  # skip the tracing

    def fail(*a, **k):
        raise onnx_export.ExportError("differs")

    monkeypatch.setattr(onnx_export, "verify_export", fail)
    with pytest.raises(onnx_export.ExportError):
        onnx_export.export_onnx(ckpt, out)
    assert out.read_bytes() == b"old"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["m.onnx"]
