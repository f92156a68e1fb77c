"""``run detection``'s figures (pipeline.runs.detection_figures): the held-out learning curves."""

from __future__ import annotations

import csv
import io
from pathlib import Path

import numpy as np

from pipeline.runs.detection_figures import write_holdout_curves
from pipeline.runs.detection_report import holdout_curve_rows

WEIGHTS = Path(__file__).resolve().parents[3] / "pipeline" / "weights" / "detection"


def test_holdout_curves_written_as_csv_and_figure(tmp_path):
    hist = [{"epoch": e, "lr": 1e-3, "seconds": 5.0, "total": 3.0 - e, "holdout_loss": 2.0, "holdout_box_error": b}
            for e, b in enumerate((0.6, 0.3, 0.35))]
    rows = holdout_curve_rows({"sparse": [{"history": hist, "extra": {"train_seed": 0, "best_epoch": 1}}],
                               "dcu": [{"history": hist, "extra": {"train_seed": 4, "best_epoch": 2}}]})
    table, png = tmp_path / "c.csv", tmp_path / "f" / "c.png"
    assert write_holdout_curves(table, png, rows) == png and png.stat().st_size > 10_000
    lines = table.read_text().splitlines()
    assert lines[0] == "input,seed,epoch,lr,train_seconds_cum,train_loss,holdout_loss,holdout_box_error,kept"
    assert lines[2] == "sparse,0,1,0.001,10,2.0000,2.0000,0.3000,1"
    assert lines[6] == "dcu,4,2,0.001,15,1.0000,2.0000,0.3500,1"
    # detectors trained without held-out frames: nothing to draw, nothing written
    flat = [dict(r, holdout_box_error=np.nan) for r in rows]
    assert write_holdout_curves(tmp_path / "n.csv", tmp_path / "n.png", flat) is None
    assert not (tmp_path / "n.csv").exists() and not (tmp_path / "n.png").exists()


def test_the_shipped_curves_are_the_shipped_detectors():
    """pipeline/weights/detection/holdout_curves.csv is what run detection writes for the shipped detectors: the
    histories their checkpoints carry (so it cannot drift from the weights beside it)."""
    from pipeline.config.detection import DETECTION_INPUTS
    from pipeline.torchutil import load_checkpoint

    metas = {n: [load_checkpoint(p)["meta"] for p in sorted((WEIGHTS / n).glob("seed*.pt"))]
             for n in DETECTION_INPUTS if (WEIGHTS / n).is_dir()}
    rows = holdout_curve_rows(metas)
    shipped = list(csv.DictReader(io.StringIO((WEIGHTS / "holdout_curves.csv").read_text())))
    assert len(shipped) == len(rows) and {r["input"] for r in shipped} == set(metas)
    for got, want in zip(rows, shipped):
        assert (got["input"], str(got["seed"]), str(got["epoch"]), str(got["kept"])) == (
            want["input"], want["seed"], want["epoch"], want["kept"])
        assert abs(got["holdout_box_error"] - float(want["holdout_box_error"])) < 1e-4
