"""``run slam --seq`` across sequences: parsing the list, and the Table-6-style summary from hand-made records."""

from __future__ import annotations

import json

import pytest

from pipeline.cli import main
from pipeline.errors import DataError
from pipeline.runs.slam import parse_seqs, sequence_roles
from pipeline.runs.slam_report import RunRecord, SequenceRecord, sequences_markdown, summarise_sequences


def rec(k: int, t: float | None = None, r: float | None = None, failed: bool = False, tracked: float = 1.0,
        mp: float = 400.0) -> RunRecord:
    return RunRecord(run=k, failed=failed, reason="lost" if failed else None, returncode=0, frames=100,
                     tracked_frac=tracked, trajectory_frames=100, matched_points=mp, fps=20.0, wall_s=5.0, log="x",
                     t_rel_pct=None if failed else t, r_rel_deg_per_100m=None if failed else r)


# ----------------------------------------------------------------------------------------- --seq
def test_seq_lists_and_all():
    avail = ["00", "01", "02", "03"]
    assert parse_seqs("00,02", avail) == ["00", "02"]
    assert parse_seqs(" 03 , 00 ", avail) == ["03", "00"]  # in the order given
    assert parse_seqs("all", avail) == avail
    with pytest.raises(DataError, match="unknown sequence '07'"):
        parse_seqs("00,07", avail)
    with pytest.raises(DataError, match="twice"):
        parse_seqs("00,00", avail)
    with pytest.raises(DataError, match="no sequence"):
        parse_seqs("all", [])


def test_unknown_sequence_of_the_embedded_world_is_exit_2_before_rendering(tmp_path, monkeypatch, capsys):
    monkeypatch.setenv("DENSELIDAR_DATA_DIR", str(tmp_path / "synth"))
    assert main(["run", "slam", "--seq", "00,09", "--out", str(tmp_path / "res")]) == 2
    err = [line for line in capsys.readouterr().err.splitlines() if not line.startswith("[pipeline]")]
    assert len(err) == 1 and "unknown sequence '09'" in err[0] and "00, 01, 02, 03" in err[0]
    assert not (tmp_path / "synth").exists()  # nothing was rendered


def test_roles_of_synthetic_and_real_trees(tmp_path):
    (tmp_path / "odometry").mkdir()
    assert sequence_roles(tmp_path / "odometry", ["00", "01", "13"]) == {
        "00": (None, "00"), "01": ("highway", "01"), "13": (None, None)}
    man = {"on_demand": {"seq02": {"number": 2, "character": "highway", "kitti_counterpart": "01"}}}
    (tmp_path / "synth_manifest.json").write_text(json.dumps(man))
    assert sequence_roles(tmp_path / "odometry", ["00", "01", "02"]) == {
        "00": ("urban", "00"), "01": ("urban", None), "02": ("highway", "01")}


# ----------------------------------------------------------------------------------------- the report
def _records(highway_t: tuple[float, float]) -> list[SequenceRecord]:
    return [
        SequenceRecord("00", "urban", "00", 500, {
            "rgbd_dense": [rec(0, 1.0, 0.2), rec(1, 3.0, 0.4)],
            "stereo": [rec(0, 0.5, 0.1), rec(1, failed=True, tracked=0.2), rec(2, 0.7, 0.3)]}),
        SequenceRecord("02", "highway", "01", 250, {
            "rgbd_dense": [rec(0, highway_t[0], 2.0, mp=300), rec(1, highway_t[1], 4.0, mp=200)],
            "stereo": [rec(0, failed=True, tracked=0.1), rec(1, failed=True, tracked=0.3)]}),
        SequenceRecord("03", "residential_loop", "07", 250, {
            "rgbd_dense": [rec(0, 2.0, 0.5)], "stereo": [rec(0, 0.9, 0.2)]}),
    ]


def test_cross_summary_means_and_stds_by_hand():
    cross = summarise_sequences(_records((10.0, 14.0)), "synthetic world (preset tiny, seed 0)", True)
    js = cross.to_json()
    d00 = js["sequences"]["00"]["modes"]["rgbd_dense"]
    assert d00["t_rel_pct"] == {"mean": 2.0, "std": 1.0}  # (1 + 3) / 2; population std sqrt((1 + 1) / 2)
    assert d00["r_rel_deg_per_100m"]["mean"] == pytest.approx(0.3) and d00["r_rel_deg_per_100m"]["std"] == pytest.approx(0.1)
    s00 = js["sequences"]["00"]["modes"]["stereo"]
    assert (s00["runs"], s00["failures"]) == (3, 1)
    assert s00["t_rel_pct"]["mean"] == pytest.approx(0.6) and s00["t_rel_pct"]["std"] == pytest.approx(0.1)
    assert s00["tracked_frac"] == pytest.approx((1.0 + 0.2 + 1.0) / 3)  # over every run, the failed one too
    hw = js["sequences"]["02"]
    assert hw["modes"]["rgbd_dense"]["matched_points"] == 250.0 and hw["character"] == "highway"
    assert hw["modes"]["stereo"]["failures"] == 2 and hw["modes"]["stereo"]["t_rel_pct"]["mean"] is None
    # the paper's KITTI figures stand apart, for the KITTI sequence each plays the role of
    assert hw["paper_kitti"] == {"seq": "01", "modes": {"rgbd_dense": {"t_rel_pct": 45.70, "r_rel_deg_per_100m": 9.24},
                                                        "stereo": {"t_rel_pct": 1.48, "r_rel_deg_per_100m": 0.21}}}
    assert js["paper_kitti_mp"] == {"stereo": 318, "rgbd_dense": 417}
    # the highway: 12 % against the mean of 2 % (00) and 2 % (03): 6x
    (check,) = js["highway"]["checks"]
    assert check["t_rel_pct"] == 12.0 and check["others_t_rel_pct"] == 2.0 and check["ratio"] == pytest.approx(6.0)
    assert "holds here" in js["highway"]["observation"] and "does not hold" not in js["highway"]["observation"]

    md = sequences_markdown(cross)
    assert "not KITTI results" in md and "02 (a highway) plays the role of KITTI's 01" in md
    row = next(line for line in md.splitlines() if line.startswith("| 02 | highway | +OursD(w/o PP) |"))
    assert "| 12.00 ± 2.00 | 3.00 ± 1.00 | 0/2 | 100.0% | 250 | 01 | 45.70/9.24 | 417 |" in row
    assert "| 02 | highway | Stereo | - | - | 2/2 |" in md
    assert "| 03 | residential loop | +OursD(w/o PP) | 2.00 | 0.50 | 0/1 |" in md  # one run: no ± std
    assert cross.observation in md


def test_the_highway_sentence_follows_the_numbers():
    close = summarise_sequences(_records((2.0, 3.0)), "synthetic", True)
    assert "2.50 % against 2.00 %" in close.observation and "does not hold here" in close.observation
    failed = _records((1.0, 1.0))
    failed[1] = SequenceRecord("02", "highway", "01", 250, {"rgbd_dense": [rec(0, failed=True), rec(1, failed=True)]})
    text = summarise_sequences(failed, "synthetic", True).observation
    assert "failed on every run (2)" in text and "45.70 %" in text
    none = summarise_sequences([_records((1.0, 1.0))[0]], "KITTI", False)
    assert "No highway sequence" in none.observation and none.highway == ()


def test_on_demand_sequences_never_join_the_vocabulary(tmp_path, monkeypatch):
    """Rendering 02 / 03 into the embedded tree must not change the vocabulary (and so the runs) of 00."""
    import cv2
    import numpy as np

    import slam.vocabulary as V
    from pipeline.config.slam import SlamConfig
    from pipeline.runs.common import DataSource
    from pipeline.runs.slam import vocabulary_for

    keys = []
    monkeypatch.setattr(V, "default_vocabulary", lambda cache_dir, images, key, **kw: keys.append(key) or key)
    monkeypatch.delenv("PYORBSLAM3_VOCAB", raising=False)
    odo = tmp_path / "odometry"
    for s in ("00", "01", "02"):
        (odo / "sequences" / s / "image_2").mkdir(parents=True)
        cv2.imwrite(str(odo / "sequences" / s / "image_2" / "000000.png"), np.zeros((8, 8, 3), np.uint8))
    (tmp_path / "synth_manifest.json").write_text(json.dumps(
        {"on_demand": {"seq02": {"number": 2, "character": "highway", "kitti_counterpart": "01"}}}))
    src = DataSource(odo, "synthetic world")
    vocabulary_for(SlamConfig(), src, odo, "00", tmp_path / "cache")
    vocabulary_for(SlamConfig(), src, odo, "02", tmp_path / "cache")
    assert "sequences=01|" in keys[0] and "sequences=00,01|" in keys[1]
