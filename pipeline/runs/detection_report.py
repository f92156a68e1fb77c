"""``run detection``'s results as typed values, and its ``summary.md`` (the paper's Table 5 layout).

Pure: no file is read or written here; :mod:`pipeline.runs.detection` scores the runs, builds a
:class:`DetectionSummary` and writes ``summary.json`` (its :meth:`DetectionSummary.to_json`) and ``summary.md``
(:func:`markdown_summary`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Mapping, Optional, Sequence, Union

from pipeline.report import finite_or_none, markdown_table

CLASSES = ("Car", "Pedestrian", "Cyclist")
DIFFS = ("Eas.", "Mod.", "Har.")
METRIC_KEYS = ("3d", "bev", "2d")
"""AP metrics of a summary, in ``summary.json``'s order."""
INPUT_LABELS = {"sparse": "Sparse LiDAR", "dense": "DenseLiDAR (w/o PP)", "dense_pp": "DenseLiDAR (w PP)",
                "pseudo": "Pseudo depth (IP-Basic)", "dcu": "Single DCU (baseline: designs off)"}
PAPER_TABLE5 = {
    # The paper's Table 5: F-PointNet AP_3D (R40, %) on KITTI val; (easy, moderate, hard) per class.
    "Sparse LiDAR": {"Car": (83.83, 71.17, 63.28), "Pedestrian": (64.93, 55.61, 49.14),
                     "Cyclist": (76.20, 56.91, 53.07)},
    "DeepLiDAR": {"Car": (78.99, 62.13, 53.93), "Pedestrian": (63.98, 54.05, 46.73), "Cyclist": (62.42, 44.72, 41.53)},
    "DCU": {"Car": (78.43, 61.43, 51.39), "Pedestrian": (59.95, 50.74, 43.15), "Cyclist": (62.84, 43.39, 41.18)},
    "DenseLiDAR (w/o PP)": {"Car": (84.47, 68.92, 61.21), "Pedestrian": (67.22, 56.50, 48.92),
                            "Cyclist": (79.95, 55.75, 51.43)},
    "DenseLiDAR (w PP)": {"Car": (85.52, 72.33, 64.39), "Pedestrian": (69.88, 60.88, 52.36),
                          "Cyclist": (83.70, 60.16, 56.02)},
}
PAPER_ROW = {"sparse": "Sparse LiDAR", "dense": "DenseLiDAR (w/o PP)", "dense_pp": "DenseLiDAR (w PP)", "dcu": "DCU"}

Triple = tuple[Optional[float], Optional[float], Optional[float]]
"""(easy, moderate, hard) AP [%]; None where undefined."""


def _triple(values, what: str) -> Triple:
    t = tuple(finite_or_none(v) for v in values)
    if len(t) != 3:
        raise ValueError(f"{what} needs 3 values (easy, moderate, hard), got {len(t)}")
    return t  # type: ignore[return-value]


@dataclass(frozen=True)
class ClassAP:
    """One class's AP [%] (R40) per difficulty (easy, moderate, hard) for the 3D, BEV and 2D overlaps.

    None where the difficulty has no valid ground truth or the value is not finite.
    """

    ap_3d: Triple
    ap_bev: Triple
    ap_2d: Triple

    def __post_init__(self) -> None:
        for k in METRIC_KEYS:
            object.__setattr__(self, f"ap_{k}", _triple(getattr(self, f"ap_{k}"), f"ap_{k}"))

    def metric(self, key: str) -> Triple:
        """The triple of ``key`` ("3d", "bev" or "2d")."""
        if key not in METRIC_KEYS:
            raise ValueError(f"metric must be one of {', '.join(METRIC_KEYS)}, got {key!r}")
        return getattr(self, f"ap_{key}")

    def to_json(self) -> dict[str, list[Optional[float]]]:
        """``{"3d": [e, m, h], "bev": [..], "2d": [..]}``."""
        return {k: list(self.metric(k)) for k in METRIC_KEYS}


@dataclass(frozen=True)
class APBlock:
    """AP of one input's detections: one :class:`ClassAP` per class, in :data:`CLASSES` order."""

    classes: Mapping[str, ClassAP]

    def __getitem__(self, cls: str) -> ClassAP:
        return self.classes[cls]

    def to_json(self) -> dict[str, dict[str, list[Optional[float]]]]:
        """``{class: {"3d": [e, m, h], "bev": [..], "2d": [..]}}``."""
        return {c: a.to_json() for c, a in self.classes.items()}


def ap_block(result) -> APBlock:
    """The R40 AP [%] of a :class:`pipeline.eval.detection.DetectionResult`, per class in :data:`CLASSES`.

    None where the difficulty has no valid ground truth (the devkit would print 0 there, which reads as a
    detector that found nothing) or the value is not finite.
    """
    table = result.ap(40)

    def triple(c: str, k: str) -> list[Optional[float]]:
        return [finite_or_none(x) if int(n) > 0 else None for x, n in zip(table[c][k], result.num_gt[c])]

    return APBlock({c: ClassAP(triple(c, "3d"), triple(c, "bev"), triple(c, "2d")) for c in CLASSES})


def _mean_std(values: Sequence[Optional[float]]) -> tuple[Optional[float], Optional[float]]:
    """Mean and sample std (ddof 1; 0 for one value) of ``values``; (None, None) if any is None or none given."""
    vals = [v for v in values if v is not None]
    if not vals or len(vals) != len(values):
        return None, None
    m = sum(vals) / len(vals)
    return m, (math.sqrt(sum((v - m) ** 2 for v in vals) / (len(vals) - 1)) if len(vals) > 1 else 0.0)


@dataclass(frozen=True)
class SeededAP:
    """AP of one input's detectors, one :class:`APBlock` per training seed, on one set of frustums.

    The mean and the sample standard deviation (ddof 1; 0 for a single seed) over the seeds, per class, metric
    and difficulty; None where some seed's value is None (no valid ground truth).
    """

    runs: tuple[APBlock, ...]

    def __post_init__(self) -> None:
        if not self.runs:
            raise ValueError("SeededAP needs at least one seed's APBlock")

    @property
    def seeds(self) -> int:
        return len(self.runs)

    def values(self, cls: str, metric: str) -> list[Triple]:
        return [r[cls].metric(metric) for r in self.runs]

    def mean(self, cls: str, metric: str) -> Triple:
        return tuple(_mean_std(c)[0] for c in zip(*self.values(cls, metric)))  # type: ignore[return-value]

    def std(self, cls: str, metric: str) -> Triple:
        return tuple(_mean_std(c)[1] for c in zip(*self.values(cls, metric)))  # type: ignore[return-value]

    def to_json(self) -> dict[str, dict[str, list[Optional[float]]]]:
        """``{class: {"3d": mean [e, m, h], "3d_std": [..], "bev": .., "bev_std": .., "2d": .., "2d_std": ..}}``."""
        classes = list(self.runs[0].classes)
        return {c: {k: list(v) for m in METRIC_KEYS for k, v in ((m, self.mean(c, m)), (f"{m}_std", self.std(c, m)))}
                for c in classes}


@dataclass(frozen=True)
class DetectionSummary:
    """``summary.json`` of ``run detection``: AP per input (R40, %, mean and std over its detectors' seeds), the
    number of frustums per input and, where measured, the comparison protocol: ``cross`` (each input's detectors
    on each input's frustums), ``deltas`` (paired bootstrap of AP_3D(input) - AP_3D(sparse)), ``claims`` (the
    paper's detection claims with verdicts), ``fill``, ``objects`` (per-object box quality), ``detector_2d`` (AP_2D
    of the 2D detections the frustums came from), ``valid_gt`` and the bootstrap's settings."""

    data: str
    split: str
    frames: int
    inputs: Mapping[str, Union[APBlock, SeededAP]]
    frustums: Mapping[str, int]
    recall_points: int = 40
    cross: Mapping[str, Mapping[str, SeededAP]] = field(default_factory=dict)
    deltas: Mapping[str, Mapping[str, dict]] = field(default_factory=dict)
    claims: Sequence[Mapping[str, Any]] = ()
    checks: Sequence[Mapping[str, Any]] = ()
    fill: Mapping[str, Mapping[str, dict]] = field(default_factory=dict)
    objects: Mapping[str, Mapping[str, dict]] = field(default_factory=dict)
    detector_2d: Optional[Mapping[str, Triple]] = None
    valid_gt: Mapping[str, Sequence[int]] = field(default_factory=dict)
    bootstrap: Optional[Mapping[str, Any]] = None
    n_study: Optional[Mapping[str, Any]] = None
    detector_2d_profile: Optional[Mapping[str, Mapping[str, Any]]] = None

    def __post_init__(self) -> None:
        if list(self.inputs) != list(self.frustums):
            raise ValueError(f"inputs {list(self.inputs)} and frustum counts {list(self.frustums)} differ")
        object.__setattr__(self, "inputs", {n: b if isinstance(b, SeededAP) else SeededAP((b,))
                                            for n, b in self.inputs.items()})

    @property
    def seeds(self) -> Union[int, dict[str, int]]:
        """Detectors (training seeds) per input: one number when every input has the same."""
        k = {n: b.seeds for n, b in self.inputs.items()}
        return next(iter(k.values())) if len(set(k.values())) == 1 else k

    def to_json(self) -> dict:
        """The ``summary.json`` layout: data, split, recall_points, inputs, seeds, frames, frustums, then the
        protocol's keys where measured (cross, deltas, claims, fill, objects, detector_2d, valid_gt, bootstrap)."""
        out: dict = {"data": self.data, "split": self.split, "recall_points": self.recall_points,
                     "inputs": {n: b.to_json() for n, b in self.inputs.items()}, "seeds": self.seeds,
                     "frames": self.frames, "frustums": dict(self.frustums)}
        if self.cross:
            out["cross"] = {d: {f: b.to_json() for f, b in row.items()} for d, row in self.cross.items()}
        if self.deltas:
            out["deltas"] = {n: dict(v) for n, v in self.deltas.items()}
        if self.claims:
            out["claims"] = [dict(c) for c in self.claims]
        if self.checks:
            out["checks"] = [dict(c) for c in self.checks]
        if self.fill:
            out["fill"] = {n: dict(v) for n, v in self.fill.items()}
        if self.objects:
            out["objects"] = {n: dict(v) for n, v in self.objects.items()}
        if self.detector_2d is not None:
            out["detector_2d"] = {c: {"2d": list(v), **dict((self.detector_2d_profile or {}).get(c, {}))}
                                  for c, v in self.detector_2d.items()}
        if self.valid_gt:
            out["valid_gt"] = {c: [int(x) for x in v] for c, v in self.valid_gt.items()}
        if self.bootstrap is not None:
            out["bootstrap"] = dict(self.bootstrap)
        if self.n_study is not None:
            out["n_study"] = dict(self.n_study)
        return out


# ----------------------------------------------------------------------------------------- claims
DEGENERATE_GT = 10
"""Below this many valid (moderate) ground-truth objects of a class, R40 AP takes only a few values."""
WITHIN_POINTS = 3.0
"""The tolerance of the paper's "dense w/o PP is on a par with sparse" claim [AP points]."""


CROSS_TOLERANCE = 10.0
"""How far [AP points] an input's detectors may fall below the sparse detectors on the scan's own frustums before
the report calls their training suspect."""


def cross_checks(cross: Mapping[str, Mapping[str, "SeededAP"]], tolerance: float = CROSS_TOLERANCE) -> list[dict]:
    """Each input's detectors on the sparse frustums against the sparse detectors (moderate AP_3D, seed means).

    A detector trained on depth that scores far below the sparse detectors on the scan's own points has not
    learned F-PointNet's task, whatever its depth: such a row measures its training, not the depth. One entry
    per input and class: the difference and ``ok`` (within ``tolerance`` points, or None without ground truth).
    """
    out: list[dict] = []
    if "sparse" not in cross or "sparse" not in cross["sparse"]:
        return out
    ref = cross["sparse"]["sparse"]
    for name, row in cross.items():
        if name == "sparse" or "sparse" not in row:
            continue
        for c in CLASSES:
            a, b = row["sparse"].mean(c, "3d")[1], ref.mean(c, "3d")[1]
            d = None if a is None or b is None else a - b
            out.append({"input": name, "class": c, "on": "sparse", "difference": d, "tolerance": tolerance,
                        "ok": None if d is None else bool(d >= -tolerance)})
    return out


def paper_claims(deltas: Mapping[str, Mapping[str, Any]], pp_vs_dense: Optional[Mapping[str, Any]] = None,
                 level: float = 0.95) -> list[dict]:
    """The paper's detection claims (section VI-B, Table 5) at moderate difficulty, each with a verdict.

    Args:
        deltas: input -> class -> :class:`pipeline.eval.ap_bootstrap.BootstrapDelta` of AP_3D(input) -
            AP_3D(sparse).
        pp_vs_dense: class -> BootstrapDelta of AP_3D(dense_pp) - AP_3D(dense).
        level: the intervals' level, for the text.

    Claims (each present only when its deltas are): dense_pp beats sparse for Pedestrian and for Cyclist;
    dense (w/o PP) stays within :data:`WITHIN_POINTS` of sparse, per class; PP improves on w/o PP, per class.
    Verdicts: ``holds`` / ``refuted`` / ``inconclusive`` by the interval (:mod:`pipeline.eval.ap_bootstrap`).
    """
    from pipeline.eval.ap_bootstrap import verdict_greater, verdict_within

    mod = 1
    out: list[dict] = []

    def entry(text: str, inp: str, ref: str, cls: str, b, verdict: str) -> dict:
        return {"claim": text, "input": inp, "reference": ref, "class": cls, "difficulty": "moderate",
                "delta": float(b.delta[mod]), "ci": [float(b.ci[mod][0]), float(b.ci[mod][1])],
                "level": level, "verdict": verdict}

    for cls in ("Pedestrian", "Cyclist"):
        b = deltas.get("dense_pp", {}).get(cls)
        if b is not None:
            out.append(entry(f"DenseLiDAR with PP beats sparse LiDAR for {cls} (moderate AP_3D)", "dense_pp",
                             "sparse", cls, b, verdict_greater(b, mod)))
    for cls in CLASSES:
        b = deltas.get("dense", {}).get(cls)
        if b is not None:
            out.append(entry(f"DenseLiDAR w/o PP stays within {WITHIN_POINTS:g} points of sparse LiDAR for {cls} "
                             "(moderate AP_3D)", "dense", "sparse", cls, b, verdict_within(b, mod, WITHIN_POINTS)))
    for cls in CLASSES:
        b = (pp_vs_dense or {}).get(cls)
        if b is not None:
            out.append(entry(f"Post-processing improves on w/o PP for {cls} (moderate AP_3D)", "dense_pp", "dense",
                             cls, b, verdict_greater(b, mod)))
    return out


# ----------------------------------------------------------------------------------------- worlds
def world_spread(summaries: Mapping[str, Mapping[str, Any]], unseen: Sequence[str]) -> dict:
    """Moderate AP_3D (seed mean) of each input and class on several worlds' val splits, and its mean and sample
    std over the ``unseen`` worlds (worlds no detector trained on); the same for the 2D detections' AP_2D and for
    the deltas to sparse. ``summaries``: world name -> that world's ``summary.json`` content."""
    names = list(summaries)
    bad = [u for u in unseen if u not in summaries]
    if bad:
        raise ValueError(f"unseen worlds {bad} have no summary")
    first = summaries[names[0]]
    mod = 1
    out: dict = {"worlds": names, "unseen": list(unseen), "inputs": {}, "detector_2d": {}, "deltas": {}}
    for inp in first["inputs"]:
        out["inputs"][inp] = {}
        for c in CLASSES:
            per = {w: summaries[w]["inputs"][inp][c]["3d"][mod] for w in names}
            m, sd = _mean_std([per[w] for w in unseen])
            out["inputs"][inp][c] = {"per_world": per, "mean_unseen": m, "std_unseen": sd}
    for c in CLASSES:
        per = {w: (summaries[w].get("detector_2d") or {}).get(c, {}).get("2d", [None] * 3)[mod] for w in names}
        m, sd = _mean_std([per[w] for w in unseen])
        prof = {w: {k: v for k, v in (summaries[w].get("detector_2d") or {}).get(c, {}).items() if k != "2d"}
                for w in names}
        out["detector_2d"][c] = {"per_world": per, "mean_unseen": m, "std_unseen": sd, "profile": prof}
    for inp in first.get("deltas", {}):
        out["deltas"][inp] = {c: {"per_world": {w: {"delta": summaries[w]["deltas"][inp][c]["delta"][mod],
                                                    "ci95": summaries[w]["deltas"][inp][c]["ci95"][mod]}
                                                for w in names if inp in summaries[w].get("deltas", {})}}
                              for c in CLASSES}
    return out


def markdown_worlds(spread: Mapping[str, Any], split: str) -> str:
    """worlds.md: moderate AP_3D per input, class and world, with the spread over the unseen worlds."""
    names, unseen = spread["worlds"], spread["unseen"]
    head = ["input", "class", *(f"{w}{'' if w in unseen else ' (train world)'}" for w in names),
            "unseen worlds: mean ± std"]
    rows = []
    for inp, per_class in spread["inputs"].items():
        for c, v in per_class.items():
            rows.append([f"`{inp}`", c, *(_cell(v["per_world"][w]) for w in names),
                         _pm(v["mean_unseen"], v["std_unseen"], len(unseen))])
    for c, v in spread["detector_2d"].items():
        rows.append(["2D detections: AP_2D", c, *(_cell(v["per_world"][w]) for w in names),
                     _pm(v["mean_unseen"], v["std_unseen"], len(unseen))])
    prof_rows = []
    for c, v in spread["detector_2d"].items():
        for w in names:
            p = v.get("profile", {}).get(w, {})
            if p:
                prof_rows.append([c, w, _num(p.get("gt_per_frame"), 2), _num(p.get("median_gt_height_px"), 0),
                                  _num(p.get("detections_per_frame"), 2), _pct(p.get("background_share")),
                                  _num(p.get("median_score_matched"), 2), _num(p.get("median_score_background"), 2)])
    lines = [f"# F-PointNet on worlds the detectors never saw ({split} split, moderate, R40 %)", "",
             "SYNTHETIC worlds: not KITTI results. The train world's val split shares its streets, buildings and "
             "car models with the train split; the other worlds were rendered apart (another seed).", "",
             markdown_table(head, rows)]
    if spread["deltas"]:
        rows = []
        for inp, per_class in spread["deltas"].items():
            for c, v in per_class.items():
                rows.append([f"`{inp}` - `sparse`", c, *(
                    "n/a" if w not in v["per_world"] or v["per_world"][w]["delta"] is None else
                    f"{v['per_world'][w]['delta']:+.2f} [{v['per_world'][w]['ci95'][0]:+.2f}, "
                    f"{v['per_world'][w]['ci95'][1]:+.2f}]" for w in names)])
        lines += ["", "## Differences to sparse LiDAR per world (95 % paired-bootstrap intervals)", "",
                  markdown_table(["difference", "class", *names], rows)]
    if prof_rows:
        lines += ["", "## The 2D detections per world", "", "What the AP_2D differences come from: ground-truth boxes "
                  "per frame and their size, detections per frame, the share on no object and the median scores.",
                  "", markdown_table(["class", "world", "GT boxes / frame", "median GT height [px]",
                                      "detections / frame", "on no object", "median score (on a box)",
                                      "median score (on nothing)"], prof_rows)]
    return "\n".join(lines) + "\n"


#: the columns of ``holdout_curves.csv`` (one row per detector and epoch)
HOLDOUT_COLUMNS = ("input", "seed", "epoch", "lr", "train_seconds_cum", "train_loss", "holdout_loss",
                   "holdout_box_error", "kept")


def holdout_curve_rows(detectors: Mapping[str, Sequence[Mapping[str, Any]]]) -> list[dict]:
    """Each detector's held-out learning curve from its checkpoint meta, as rows of :data:`HOLDOUT_COLUMNS`.

    ``detectors``: input -> the metas of its detectors (``history``: one record per epoch trained; ``extra``:
    ``train_seed`` and ``best_epoch``, the kept epoch). ``train_seconds_cum`` is the training time up to and
    including the epoch [s], rounded; ``kept`` is 1 on the epoch whose weights the file holds. A detector without a
    held-out set has NaN held-out columns.
    """
    rows = []
    for name, metas in detectors.items():
        for k, meta in enumerate(metas):
            extra = meta.get("extra", {})
            seed = extra.get("train_seed", k)
            kept = extra.get("best_epoch", meta.get("epoch"))
            total = 0.0
            for rec in meta.get("history", []):
                total += float(rec.get("seconds", 0.0))
                rows.append({"input": name, "seed": int(seed), "epoch": int(rec["epoch"]), "lr": float(rec["lr"]),
                             "train_seconds_cum": int(round(total)), "train_loss": float(rec["total"]),
                             "holdout_loss": float(rec.get("holdout_loss", float("nan"))),
                             "holdout_box_error": float(rec.get("holdout_box_error", float("nan"))),
                             "kept": int(rec["epoch"] == kept)})
    return rows


def _cell(v: Optional[float]) -> str:
    return "n/a" if v is None else f"{v:.2f}"


def _pm(mean: Optional[float], std: Optional[float], seeds: int) -> str:
    if mean is None:
        return "n/a"
    return f"{mean:.2f}" if seeds < 2 or std is None else f"{mean:.2f} ± {std:.2f}"


def _input_label(name: str) -> str:
    return f"{INPUT_LABELS[name]} (`{name}`)"


def _d2_line(summary: DetectionSummary) -> list[str]:
    """The 2D detections' own moderate AP_2D, to read beside a 3D table (empty without it)."""
    if summary.detector_2d is None:
        return []
    vals = " / ".join(_cell(summary.detector_2d[c][1]) for c in CLASSES)
    return ["", f"The 2D detections these frustums come from have a moderate AP_2D of {vals} (Car / Ped / Cyc)."]


def _protocol_sections(summary: DetectionSummary) -> list[str]:
    lines: list[str] = []
    mod = 1
    if summary.cross:
        names = list(summary.cross)
        head = ["detector trained on", *(f"on `{f}` frustums: Car / Ped / Cyc" for f in names)]
        rows = [[f"`{d}`", *(" / ".join(_pm(b.mean(c, "3d")[mod], b.std(c, "3d")[mod], b.seeds) for c in CLASSES)
                             for b in (summary.cross[d][f] for f in names))] for d in names]
        lines += ["", "## Cross-evaluation: moderate AP_3D (R40, %) of each input's detectors on each input's "
                  "frustums", "", "A row is one input's detectors (mean ± std over seeds); the diagonal is the table "
                  "above. A detector that fails on the scan's own points (column `sparse`) is a failed training, "
                  "not a property of the depth.", "", markdown_table(head, rows), *_d2_line(summary)]
        bad = [c for c in summary.checks if c["ok"] is False]
        if bad:
            lines += ["", "**Suspect trainings** (more than "
                      f"{bad[0]['tolerance']:g} points below the sparse detectors on the scan's own frustums): "
                      + ", ".join(f"`{c['input']}` {c['class']} ({c['difference']:+.2f})" for c in bad)
                      + ". Their rows measure the training, not the depth."]
        elif summary.checks:
            lines += ["", f"Every input's detectors are within {summary.checks[0]['tolerance']:g} points of the "
                      "sparse detectors on the scan's own frustums (moderate AP_3D)."]
    if summary.deltas:
        b = summary.bootstrap or {}
        rows = []
        for name, per_class in summary.deltas.items():
            for c in CLASSES:
                d = per_class.get(c)
                if d is None:
                    continue
                rows.append([f"`{name}` - `sparse`", c, *(
                    "n/a" if v is None else f"{v:+.2f} [{lo:+.2f}, {hi:+.2f}]"
                    for v, (lo, hi) in zip(d["delta"], d["ci95"]))])
        lines += ["", "## Differences to sparse LiDAR: AP_3D(input) - AP_3D(sparse), 95 % bootstrap intervals", "",
                  f"Paired bootstrap over the val frames ({b.get('resamples', '?')} resamples; the same frames for "
                  "both inputs" + ("; each input's seeds resampled too" if b.get("resample_seeds") else "") +
                  "); the point value is the difference of the seed means.", "",
                  markdown_table(["difference", "class", "easy", "moderate", "hard"], rows), *_d2_line(summary)]
    if summary.claims:
        lines += ["", "## The paper's claims, tested", ""]
        for c in summary.claims:
            lines.append(f"- **{c['verdict']}**: {c['claim']}: {c['delta']:+.2f} points, "
                         f"{c['level']:.0%} interval [{c['ci'][0]:+.2f}, {c['ci'][1]:+.2f}]")
        lines.append("")
        lines.append("holds: the interval lies on the claim's side; refuted: on the other side; inconclusive: it "
                     "straddles the bound.")
    if summary.n_study:
        rows = []
        for name, per_n in summary.n_study["inputs"].items():
            (n_a, a), (n_b, b) = per_n.items()
            d = summary.n_study["deltas"][name]
            fill = summary.n_study["fill"][name]
            seeds = summary.n_study.get("seeds", {}).get(name, {})
            for c in CLASSES:
                delta = d[c]
                rows.append([f"`{name}`", c, _pm(a[c]["3d"][mod], a[c]["3d_std"][mod], 2),
                             _pm(b[c]["3d"][mod], b[c]["3d_std"][mod], 2),
                             " / ".join(str(seeds.get(n, "?")) for n in (n_a, n_b)),
                             "n/a" if delta["delta"][mod] is None else
                             f"{delta['delta'][mod]:+.2f} [{delta['ci95'][mod][0]:+.2f}, {delta['ci95'][mod][1]:+.2f}]",
                             _pct(fill[n_a].get(c, {}).get("received_share")),
                             _pct(fill[n_b].get(c, {}).get("received_share"))])
        lines += ["", "## N study: moderate AP_3D at N = " + " vs N = ".join(next(iter(
            summary.n_study["inputs"].values())).keys()) + " frustum points", "",
            "Detectors trained and evaluated at the paper's N = 1024 (M = 512) beside the default's, mean +- std "
            "over the training seeds each N has; the interval is the paired bootstrap of the difference (larger N "
            "minus default; frames resampled, and seeds with them).", "",
            markdown_table(["input", "class", "default N", "N = 1024", "seeds (default / 1024)", "difference [95 %]",
                            "frustums with depth-map points (default N)", "(N = 1024)"], rows), *_d2_line(summary)]
    if summary.fill:
        def offsets(v):
            return " / ".join("-" if v.get(k) is None else f"{v[k]:+.3f}"
                              for k in ("scan_range_offset_m", "fill_range_offset_m"))

        rows = [[f"`{n}`", c, str(v["frustums"]), _pct(v["received_share"]), _pct(v["mean_point_share"]),
                 f"{_pct(v.get('scan_in_box'))} / {_pct(v.get('fill_in_box'))}", offsets(v)]
                for n, per in summary.fill.items() for c, v in per.items()]
        lines += ["", "## Which frustums got depth-map points", "", "Depth inputs take the scan's points first and "
                  "fill up to N with depth-map points: a frustum with N or more scan points is the same for every "
                  "input. Where the points lie, over the frustums whose 2D box meets a ground-truth box of their "
                  "class (2D IoU >= 0.5): the mean share of the scan's / the filled points inside that object's 3D "
                  "box (0.1 m larger a side), and their median range offset from the box centre within 1 m of it "
                  "[m] (negative: in front of the centre).", "",
                  markdown_table(["input", "class", "val frustums", "with depth-map points",
                                  "mean share of depth-map points (those)", "in the GT box: scan / filled",
                                  "range - centre: scan / filled"], rows)]
    if summary.objects:
        rows = [[f"`{n}`", c, str(v["objects"]), _pct(v["matched_share"]), _num(v["median_best_iou_3d"], 3),
                 _num(v["median_centre_error_m"], 3)] for n, per in summary.objects.items() for c, v in per.items()]
        lines += ["", "## Box quality per object", "", "Each ground-truth box of the class (any difficulty) and the "
                  "prediction of its class with the largest 3D IoU (else the nearest centre); mean over seeds.", "",
                  markdown_table(["input", "class", "GT boxes", "with a prediction", "median best 3D IoU",
                                  "median centre error [m]"], rows)]
    return lines


def _pct(v: Optional[float]) -> str:
    return "n/a" if v is None else f"{100 * v:.1f} %"


def _num(v: Optional[float], digits: int) -> str:
    return "n/a" if v is None else f"{v:.{digits}f}"


def markdown_summary(summary: DetectionSummary, data_label: str, synthetic: bool,
                     weights_notes: Mapping[str, str]) -> str:
    """summary.md: the paper's Table 5 layout for these inputs (mean ± std over seeds), the 2D detections' own
    AP_2D beside it, the paper's KITTI rows, BEV / 2D, and the protocol's sections where measured."""
    ap_head = ["Input", *(f"{c} {d}" for c in CLASSES for d in DIFFS)]
    lines = [f"# F-PointNet 3D detection, {summary.split} split: sparse LiDAR vs DenseLiDAR depth", "",
             f"Data: {data_label} ({summary.frames} frames)."]
    if synthetic:
        lines.append("These are results on SYNTHETIC data: they are not KITTI results and do not compare "
                     "with the paper's numbers as such.")
    else:
        lines.append("Results on the given KITTI-layout data; the detector weights are listed below "
                     "(weights trained on the synthetic world make these numbers synthetic-to-real transfer).")
    seeds = summary.seeds
    lines.append(f"Detectors per input (training seeds): {seeds}; cells are mean ± std over them." if seeds != 1
                 else "One detector per input (one training seed): no spread over seeds is measured.")
    rows = []
    for name, b in summary.inputs.items():
        paper = PAPER_TABLE5.get(PAPER_ROW.get(name, ""), None)
        beside = " / ".join(f"{paper[c][1]:.2f}" for c in CLASSES) if paper else "-"
        rows.append([_input_label(name), *(_pm(m, s, b.seeds) for c in CLASSES
                                           for m, s in zip(b.mean(c, "3d"), b.std(c, "3d"))),
                     beside, str(summary.frustums[name])])
    if summary.detector_2d is not None:
        rows.append(["2D detections (their own AP_2D)", *(_cell(v) for c in CLASSES for v in summary.detector_2d[c]),
                     "-", "-"])
    lines += ["", "## AP_3D (R40, %) — the paper's Table 5 layout (IoU 0.7 Car, 0.5 Pedestrian / Cyclist)", "",
              markdown_table([*ap_head, "paper's KITTI Mod. Car / Ped / Cyc", "frustums"], rows)]
    if summary.detector_2d is not None:
        lines += ["", "The last row is the AP_2D of the 2D detections the frustums were cut from (an upper bound "
                  "on what the 3D stage can reach: it cannot find what the 2D detector missed)."]
    if summary.detector_2d_profile:
        rows = [[c, _num(v["gt_per_frame"], 2), _num(v["median_gt_height_px"], 0), _num(v["detections_per_frame"], 2),
                 _pct(v["matched_share"]), _pct(v["background_share"]), _num(v["median_score_matched"], 2),
                 _num(v["median_score_background"], 2)] for c, v in summary.detector_2d_profile.items()]
        lines += ["", "The 2D detections, per class: ground-truth boxes and detections per frame, the share of "
                  "detections on a ground-truth box of the class (2D IoU >= 0.5) and on no object (IoU < 0.3), "
                  "and their median scores.", "",
                  markdown_table(["class", "GT boxes / frame", "median GT height [px]", "detections / frame",
                                  "on a GT box", "on no object", "median score (on a box)",
                                  "median score (on nothing)"], rows)]
    thin = [f"{c} ({n[1]})" for c, n in summary.valid_gt.items() if n[1] < DEGENERATE_GT]
    if thin:
        lines += ["", f"**Degenerate AP**: fewer than {DEGENERATE_GT} valid moderate ground-truth objects for "
                  f"{', '.join(thin)}. R40 AP of so few objects takes only a few values (one object: 0 or 100 "
                  "in steps of 2.5); read the per-object box quality below instead."]
    paper_rows = [[f"paper, KITTI: {row}", *(f"{v:.2f}" for c in CLASSES for v in vals[c])]
                  for row, vals in PAPER_TABLE5.items()]
    lines += ["", "## The paper's KITTI numbers (Table 5: F-PointNet AP_3D R40 on KITTI val, %)", "",
              markdown_table(ap_head, paper_rows)]
    for metric, title in (("bev", "AP_BEV"), ("2d", "AP_2D")):
        rows = [[_input_label(name), *(_pm(m, s, b.seeds) for c in CLASSES
                                       for m, s in zip(b.mean(c, metric), b.std(c, metric)))]
                for name, b in summary.inputs.items()]
        lines += ["", f"## {title} (R40, %)", "", markdown_table(ap_head, rows)]
    lines += _protocol_sections(summary)
    lines += ["", "n/a: no valid ground truth of that class and difficulty in these frames.", "", "## Detectors", ""]
    for name, note in weights_notes.items():
        lines.append(f"- `{name}`: {note}")
    return "\n".join(lines) + "\n"


__all__ = ["CLASSES", "DIFFS", "INPUT_LABELS", "PAPER_TABLE5", "PAPER_ROW", "DEGENERATE_GT", "WITHIN_POINTS",
           "CROSS_TOLERANCE", "HOLDOUT_COLUMNS", "ClassAP", "APBlock", "SeededAP", "DetectionSummary", "ap_block",
           "cross_checks", "paper_claims", "markdown_summary", "holdout_curve_rows",
           "world_spread", "markdown_worlds"]
