"""``pipeline export onnx`` and ``pipeline run completion --backend onnxruntime`` end to end."""

from __future__ import annotations

import json

import numpy as np
import pytest

from pipeline.cli import main
from pipeline.kitti import files

onnx = pytest.importorskip("onnx")
pytest.importorskip("onnxruntime")
pytest.importorskip("onnxscript")


def error_lines(capsys) -> list[str]:
    err = capsys.readouterr().err
    assert "Traceback" not in err
    return [line for line in err.splitlines() if line.startswith("error:")]


@pytest.mark.slow  # traces the unit (about 10 s); the parity tests share one export (the onnx_unit fixture)
def test_export_onnx_writes_a_verified_model(zero_residual, tmp_path, capsys):
    from pipeline.completion.onnx_infer import OnnxCompleter
    from pipeline.stages import file_sha256

    out = tmp_path / "models" / "unit.onnx"
    assert main(["export", "onnx", "--weights", str(zero_residual), "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    assert str(out) in printed and "max |diff|" in printed
    comp = OnnxCompleter.from_onnx(out, device="cpu", threads=1)
    assert comp.meta["source_sha256"] == file_sha256(zero_residual) and comp.meta["source_name"] == "zero.pt"
    assert sorted(p.name for p in out.parent.iterdir()) == ["unit.onnx"]  # no temporary left


def test_export_onnx_of_a_bad_checkpoint_is_one_line_and_exit_2(tmp_path, capsys):
    bad = tmp_path / "bad.pt"
    bad.write_bytes(b"not a checkpoint")
    assert main(["export", "onnx", "--weights", str(bad), "--out", str(tmp_path / "m.onnx")]) == 2
    err = error_lines(capsys)
    assert len(err) == 1 and str(bad) in err[0]
    assert not (tmp_path / "m.onnx").exists()


def _pred(out, name="0000000000.png"):
    return files.read_depth_png(out / "completion" / "val" / "pred" / "dense" / "2011_09_26_drive_0001_sync" /
                                "proj_depth" / "groundtruth" / "image_02" / name)


def test_run_completion_on_onnxruntime_matches_torch_and_says_so(depth_tree, onnx_unit, tmp_path, one_torch_thread):
    ckpt, model, _ = onnx_unit
    t_out, o_out = tmp_path / "torch", tmp_path / "onnx"
    common = ["run", "completion", "--split", "val", "--data", str(depth_tree), "--set", "completion.device=cpu"]
    assert main(common + ["--out", str(t_out), "--weights", str(ckpt)]) == 0
    assert main(common + ["--out", str(o_out), "--weights", str(model), "--backend", "onnxruntime"]) == 0
    t_sum = json.loads((t_out / "completion" / "val" / "summary.json").read_text())
    o_sum = json.loads((o_out / "completion" / "val" / "summary.json").read_text())
    assert (t_sum["backend"], o_sum["backend"]) == ("torch", "onnxruntime")
    assert "Network run by: onnxruntime" in (o_out / "completion" / "val" / "summary.md").read_text()
    stage = json.loads((o_out / "completion" / "val" / "pred" / "stage.json").read_text())
    assert stage["settings"]["backend"] == "onnxruntime"
    # the same depth PNGs but for one quantisation step (1/256 m) where the two runtimes round apart
    for name in ("0000000000.png", "0000000001.png"):
        diff = np.abs(_pred(o_out, name) - _pred(t_out, name))
        assert diff.max() <= 1 / 256 + 1e-6 and (diff > 0).mean() < 0.01
    # and a network that changes the pseudo depth: the scores differ from the pseudo depth's
    m = o_sum["methods"]
    assert m["dense"]["rmse_mm"] != pytest.approx(m["pseudo"]["rmse_mm"], rel=1e-3)
    assert m["dense"]["rmse_mm"] == pytest.approx(t_sum["methods"]["dense"]["rmse_mm"], abs=2.0)


def test_run_completion_on_onnxruntime_needs_an_onnx_file(depth_tree, zero_residual, tmp_path, capsys):
    base = ["run", "completion", "--data", str(depth_tree), "--out", str(tmp_path / "o"), "--backend", "onnxruntime"]
    assert main(base) == 2
    err = error_lines(capsys)
    assert len(err) == 1 and "--weights MODEL.onnx" in err[0]
    assert main(base + ["--weights", str(zero_residual)]) == 2  # a torch checkpoint is not an ONNX model
    err = error_lines(capsys)
    assert len(err) == 1 and str(zero_residual) in err[0] and "not a valid ONNX model" in err[0]
