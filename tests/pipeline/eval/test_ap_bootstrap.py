"""Per-frame AP statistics against evaluate_detection (all frames, and frames repeated or dropped), the devkit's
threshold walk against a plain loop, and the paired bootstrap on scenes whose answer follows by hand."""

from __future__ import annotations

import numpy as np
import pytest

from pipeline.eval.ap_bootstrap import BootstrapDelta, paired_bootstrap, verdict_greater, verdict_within
from pipeline.eval.detection import CLASSES, _recall_positions, evaluate_detection, frame_ap_statistics
from pipeline.kitti.files import Labels


# ----------------------------------------------------------------------------------------- helpers
def labels(rows, scores=None) -> Labels:
    """rows: (type, truncated, occluded, alpha, (x1, y1, x2, y2), (h, w, l), (x, y, z), ry)."""
    if not rows:
        return Labels.empty(with_score=scores is not None)
    col = lambda i, dtype=float: np.array([r[i] for r in rows], dtype)  # noqa: E731
    return Labels(type=col(0, "<U16"), truncated=col(1), occluded=col(2, np.int64), alpha=col(3),
                  bbox=col(4).reshape(-1, 4), dimensions=col(5).reshape(-1, 3), location=col(6).reshape(-1, 3),
                  rotation_y=col(7), score=None if scores is None else np.asarray(scores, float))


def scene(rng: np.random.Generator, n_frames: int):
    """Crowded frames with every kind of box the rules treat apart: the three classes, their neighbours (Van,
    Person_sitting), other classes, DontCare regions, truncated / occluded / low boxes near the cuts; detections
    with duplicates, wrong classes, low boxes, strays on DontCare regions and tied scores."""
    kinds = ["Car", "Car", "Car", "Van", "Pedestrian", "Pedestrian", "Person_sitting", "Cyclist", "Cyclist",
             "DontCare", "Misc"]
    gts, dets = [], []
    for _ in range(n_frames):
        rows = []
        for _ in range(rng.integers(6, 15)):
            x1, y1 = rng.uniform(0, 80), rng.uniform(0, 50)
            h_px = rng.choice([24.0, 25.5, 30.0, 39.5, 41.0, 70.0])
            rows.append((kinds[rng.integers(len(kinds))], rng.choice([0.0, 0.1, 0.2, 0.4, 0.7]),
                         int(rng.integers(0, 4)), rng.uniform(-3, 3), (x1, y1, x1 + rng.uniform(20, 60), y1 + h_px),
                         (rng.uniform(1.4, 1.8), rng.uniform(0.6, 2.0), rng.uniform(0.8, 4.5)),
                         (rng.uniform(-4, 4), rng.uniform(1.3, 1.7), rng.uniform(8, 14)), rng.uniform(-np.pi, np.pi)))
        g = labels(rows)
        drows, scores = [], []
        for i in range(len(g)):
            for _ in range(rng.integers(0, 3)):
                typ = g.type[i] if rng.random() < 0.8 else str(rng.choice(CLASSES))
                if typ == "DontCare":
                    typ = "Car"
                noise = rng.choice([0.0, 0.3, 1.0])
                bbox = g.bbox[i] + rng.normal(0, 6 * noise, 4)
                loc = g.location[i] + rng.normal(0, 1, 3) * np.array([0.3, 0.2, 0.3]) * noise
                drows.append((typ, 0.0, 0, g.alpha[i] + rng.normal(0, 0.3), tuple(bbox), tuple(g.dimensions[i]),
                              tuple(loc), g.rotation_y[i] + rng.normal(0, 0.2 * noise)))
                scores.append(round(rng.uniform(0, 1), 1))  # one decimal: ties within and across frames
        for _ in range(rng.integers(0, 3)):
            x1, y1 = rng.uniform(0, 80), rng.uniform(0, 50)
            drows.append((str(rng.choice(CLASSES)), 0.0, 0, 0.0, (x1, y1, x1 + 40, y1 + rng.choice([20.0, 45.0])),
                          (1.5, 1.8, 4.0), (rng.uniform(-4, 4), 1.5, rng.uniform(8, 14)), 0.0))
            scores.append(round(rng.uniform(0, 1), 1))
        gts.append(g)
        dets.append(labels(drows, scores))
    return gts, dets


def one_car_frames(n: int, detected) -> tuple[list[Labels], list[Labels]]:
    """n frames with one valid (easy) car each; detections copy the car (score 0.9) in the frames ``detected``."""
    car = ("Car", 0.0, 0, 0.2, (100.0, 100.0, 200.0, 200.0), (1.5, 1.8, 4.0), (0.0, 1.5, 15.0), 0.0)
    gts = [labels([car]) for _ in range(n)]
    dets = [labels([car], [0.9]) if f in detected else Labels.empty(with_score=True) for f in range(n)]
    return gts, dets


# ----------------------------------------------------------------------------------------- exactness
def devkit_thresholds(scores_desc: np.ndarray, n_gt: int) -> list:
    """The devkit's get_thresholds, scalar: keep score i for the current recall target unless i is not the last
    and recall (i + 2) / n_gt lies nearer the target than (i + 1) / n_gt; each kept score moves the target on."""
    kept, target, last = [], 0.0, len(scores_desc) - 1
    for i in range(len(scores_desc)):
        if i == last or not ((i + 2) / n_gt - target < target - (i + 1) / n_gt):
            kept.append(scores_desc[i])
            target += 1 / (41 - 1.0)
    return kept[:41]


def test_recall_positions_follow_the_devkit_walk():
    n_gt = np.concatenate([np.arange(1, 130), [397, 1000, 4321]])
    for g in n_gt:
        n_tp = np.arange(g + 1) if g < 130 else np.unique(np.linspace(0, g, 40).astype(int))
        pos, live = _recall_positions(n_tp, np.full(n_tp.size, g))
        for n, p, ok in zip(n_tp, pos, live):
            scores = np.arange(n, 0, -1, dtype=float)  # distinct, descending: score = n - position
            assert list(scores[p[ok]]) == devkit_thresholds(scores, int(g)), (g, n)
            assert ok.sum() == 0 or ok[:ok.sum()].all()  # a prefix


@pytest.mark.parametrize("metric, loose", [("2d", False), ("bev", False), ("3d", False), ("3d", True)])
def test_ap_of_all_frames_equals_evaluate_detection(metric, loose):
    gts, dets = scene(np.random.default_rng(11), 60)
    want = evaluate_detection(gts, dets, loose=loose)
    st = frame_ap_statistics(gts, dets, metric=metric, loose=loose)
    got = st.ap()
    assert st.n_frames == 60 and st.classes == CLASSES
    assert st.frame_num_gt.shape == (60, 3, 3)
    nonzero = 0
    for c in CLASSES:
        np.testing.assert_allclose(got[c], want.ap_r40[c][metric], rtol=0, atol=1e-9, err_msg=c)
        np.testing.assert_array_equal(st.num_gt[c], want.num_gt[c])
        nonzero += int((got[c] > 0).sum())
    assert nonzero >= 6  # the scene is not trivially empty


def test_dontcare_changes_the_2d_statistics_only():
    # detections on a DontCare region are no false positives in 2D; BEV / 3D count them
    gts, dets = scene(np.random.default_rng(5), 30)
    dc = ("DontCare", -1.0, -1, -10.0, (300.0, 100.0, 400.0, 200.0), (-1.0, -1.0, -1.0), (-1000.0, -1000.0, -1000.0),
          -10.0)
    stray = ("Car", 0.0, 0, 0.0, (310.0, 110.0, 390.0, 190.0), (1.5, 1.8, 4.0), (0.0, 1.5, 30.0), 0.0)
    gts = [labels([dc]) if f % 3 == 0 else g for f, g in enumerate(gts)]
    dets = [labels([stray], [0.95]) if f % 3 == 0 else d for f, d in enumerate(dets)]
    want = evaluate_detection(gts, dets)
    for metric in ("2d", "3d"):
        got = frame_ap_statistics(gts, dets, metric=metric).ap()
        for c in CLASSES:
            np.testing.assert_allclose(got[c], want.ap_r40[c][metric], rtol=0, atol=1e-9)
    assert want.ap_r40["Car"]["2d"][1] > want.ap_r40["Car"]["3d"][1]


@pytest.mark.parametrize("metric", ["2d", "3d"])
def test_ap_of_repeated_and_dropped_frames_equals_evaluate_detection_on_the_duplicated_list(metric):
    rng = np.random.default_rng(3)
    gts, dets = scene(rng, 40)
    st = frame_ap_statistics(gts, dets, metric=metric)
    draws = [rng.integers(0, 4, 40), rng.multinomial(40, np.full(40, 1 / 40)), (np.arange(40) < 7).astype(int),
             np.r_[np.zeros(39, int), 5]]
    for w in draws:
        gl = [g for g, k in zip(gts, w) for _ in range(k)]
        dl = [d for d, k in zip(dets, w) for _ in range(k)]
        want = evaluate_detection(gl, dl)
        got = st.ap(w)
        for c in CLASSES:
            np.testing.assert_allclose(got[c], want.ap_r40[c][metric], rtol=0, atol=1e-9, err_msg=f"{c} {w}")
    many = st.ap_many(np.stack(draws))
    assert many.shape == (len(draws), 3, 3)
    for r, w in enumerate(draws):
        np.testing.assert_allclose(many[r], np.stack([st.ap(w)[c] for c in CLASSES]), rtol=0, atol=1e-12)
    # no frame at all: no valid ground truth, AP 0 as the devkit gives
    np.testing.assert_array_equal(st.ap_many(np.zeros((1, 40), int)), 0.0)


def test_statistics_input_checks():
    gts, dets = one_car_frames(4, range(4))
    with pytest.raises(ValueError, match="metric"):
        frame_ap_statistics(gts, dets, metric="aos")
    with pytest.raises(ValueError, match="frames"):
        frame_ap_statistics(gts, dets[:3])
    st = frame_ap_statistics(gts, dets)
    with pytest.raises(ValueError, match=r"\(4,\)"):
        st.ap(np.ones(3, int))
    with pytest.raises(ValueError, match="non-negative integers"):
        st.ap(np.array([1, -1, 1, 1]))
    with pytest.raises(ValueError, match="non-negative integers"):
        st.ap_many(np.full((2, 4), 0.5))


# ----------------------------------------------------------------------------------------- bootstrap
def test_detector_missing_half_the_frames_has_the_hand_derived_delta_and_interval():
    """40 frames, one valid car each. A finds every car: 40 of 40 ground truths in every resample, so (the devkit
    fills n of the 41 precision entries for n true positives) AP_A = 39 / 40 = 97.5. B finds the cars of frames
    0..19 only, without false positives: a resample with m of those frames has m true positives of 40, AP_B =
    (m - 1) / 40 * 100, so delta = 100 - 2.5 m; at m = 20 (all frames once) delta = 50. In a resample m is
    Binomial(40, 1/2): P(m <= 13) = 0.019, P(m <= 14) = 0.040, P(m <= 25) = 0.960, P(m <= 26) = 0.981, so its
    2.5 % and 97.5 % quantiles are 14 and 26, and the interval is [100 - 2.5 * 26, 100 - 2.5 * 14] = [35, 65]."""
    gts, dets_a = one_car_frames(40, range(40))
    _, dets_b = one_car_frames(40, range(20))
    a, b = frame_ap_statistics(gts, dets_a), frame_ap_statistics(gts, dets_b)
    np.testing.assert_allclose(a.ap()["Car"], 97.5)
    np.testing.assert_allclose(b.ap()["Car"], 47.5)
    res = paired_bootstrap([a], [b], n_resamples=4000, seed=0)
    assert set(res) == set(CLASSES)
    np.testing.assert_allclose(res["Car"].delta, 50.0, atol=1e-9)
    np.testing.assert_allclose(res["Car"].ci, [[35.0, 65.0]] * 3, atol=1e-9)
    np.testing.assert_array_equal(res["Cyclist"].delta, 0.0)  # no cyclist anywhere: AP 0 on both sides
    np.testing.assert_array_equal(res["Cyclist"].ci, 0.0)
    assert res["Car"].n_resamples == 4000 and res["Car"].level == 0.95
    js = res["Car"].to_json()
    assert set(js) == {"delta", "ci95"} and len(js["delta"]) == 3
    assert js["ci95"][1] == pytest.approx([35.0, 65.0])


def test_a_detector_against_itself_gives_zero_and_a_zero_interval():
    gts, dets = scene(np.random.default_rng(2), 30)
    st = frame_ap_statistics(gts, dets)
    for res in (paired_bootstrap([st], [st], n_resamples=300, seed=1),
                paired_bootstrap([st] * 3, [st] * 3, n_resamples=300, seed=1, resample_seeds=False)):
        for c in CLASSES:
            np.testing.assert_array_equal(res[c].delta, 0.0)
            np.testing.assert_array_equal(res[c].ci, 0.0)


def test_mirrored_detectors_give_an_interval_straddling_zero():
    """A finds the cars of frames 0..19, B those of frames 20..39: delta = 2.5 (m - 1) - 2.5 (39 - m) = 5 m - 100
    for m drawn frames of A's half; 0 at m = 20 and, with the quantiles 14 and 26 of m, the interval [-30, 30]."""
    gts, dets_a = one_car_frames(40, range(20))
    _, dets_b = one_car_frames(40, range(20, 40))
    res = paired_bootstrap([frame_ap_statistics(gts, dets_a)], [frame_ap_statistics(gts, dets_b)],
                           n_resamples=4000, seed=0)
    np.testing.assert_allclose(res["Car"].delta, 0.0, atol=1e-9)
    np.testing.assert_allclose(res["Car"].ci, [[-30.0, 30.0]] * 3, atol=1e-9)
    assert verdict_greater(res["Car"], 1) == "inconclusive"


def test_resampling_the_seeds_carries_the_training_noise():
    """A's seed 1 finds every car (AP 97.5 on any resample of 40 one-car frames), seed 2 none (AP 0); B finds every
    car. Point estimate (97.5 + 0) / 2 - 97.5 = -48.75 whatever the frames. Drawing A's two seeds with replacement
    gives -97.5, -48.75, 0 with probabilities 1/4, 1/2, 1/4: the 95 % interval is [-97.5, 0]; without seed
    resampling it collapses to the point."""
    gts, all_found = one_car_frames(40, range(40))
    _, none_found = one_car_frames(40, ())
    full, empty = frame_ap_statistics(gts, all_found), frame_ap_statistics(gts, none_found)
    res = paired_bootstrap([full, empty], [full], n_resamples=2000, seed=4)
    np.testing.assert_allclose(res["Car"].delta, -48.75, atol=1e-9)
    np.testing.assert_allclose(res["Car"].ci, [[-97.5, 0.0]] * 3, atol=1e-9)
    fixed = paired_bootstrap([full, empty], [full], n_resamples=200, seed=4, resample_seeds=False)
    np.testing.assert_allclose(fixed["Car"].ci, [[-48.75, -48.75]] * 3, atol=1e-9)


def test_bootstrap_input_checks_and_level():
    gts, dets = one_car_frames(10, range(10))
    st = frame_ap_statistics(gts, dets)
    with pytest.raises(ValueError, match="same frames"):
        paired_bootstrap([st], [frame_ap_statistics(*one_car_frames(11, range(11)))])
    other_gt = [labels([]) if f == 0 else g for f, g in enumerate(gts)]
    with pytest.raises(ValueError, match="same frames"):
        paired_bootstrap([st], [frame_ap_statistics(other_gt, dets)])
    with pytest.raises(ValueError, match="metric"):
        paired_bootstrap([st], [frame_ap_statistics(gts, dets, metric="bev")])
    with pytest.raises(ValueError, match="at least one"):
        paired_bootstrap([], [st])
    with pytest.raises(ValueError, match="level"):
        paired_bootstrap([st], [st], level=1.0)
    res = paired_bootstrap([st], [st], n_resamples=10, level=0.9)
    assert set(res["Car"].to_json()) == {"delta", "ci90"}


# ----------------------------------------------------------------------------------------- verdicts
def interval(lo: float, hi: float) -> BootstrapDelta:
    ci = np.array([[lo, hi], [lo - 10, hi - 10], [lo + 10, hi + 10]])
    return BootstrapDelta(ci.mean(axis=1), ci, 0.95, 1000)


@pytest.mark.parametrize("lo, hi, margin, want", [
    (0.5, 3.0, 0.0, "holds"), (-3.0, -0.5, 0.0, "refuted"), (-1.0, 2.0, 0.0, "inconclusive"),
    (0.5, 3.0, 1.0, "inconclusive"), (1.5, 3.0, 1.0, "holds"), (0.0, 3.0, 0.0, "inconclusive"),
])
def test_verdict_greater(lo, hi, margin, want):
    assert verdict_greater(interval(lo, hi), 0, margin) == want


@pytest.mark.parametrize("lo, hi, tol, want", [
    (-0.5, 0.8, 1.0, "holds"), (-1.0, 1.0, 1.0, "holds"), (1.2, 3.0, 1.0, "refuted"), (-3.0, -1.5, 1.0, "refuted"),
    (0.5, 1.5, 1.0, "inconclusive"), (-2.0, 2.0, 1.0, "inconclusive"),
])
def test_verdict_within(lo, hi, tol, want):
    assert verdict_within(interval(lo, hi), 0, tol) == want


def test_verdicts_pick_the_difficulty_and_check_it():
    b = interval(0.5, 3.0)  # moderate: [-9.5, -7], hard: [10.5, 13]
    assert verdict_greater(b, 1) == "refuted" and verdict_greater(b, "hard") == "holds"
    assert verdict_within(b, "moderate", 5.0) == "refuted"
    with pytest.raises(ValueError):
        verdict_greater(b, 3)
    with pytest.raises(ValueError):
        verdict_within(b, "medium", 1.0)
    with pytest.raises(ValueError):
        verdict_within(b, 0, -1.0)
