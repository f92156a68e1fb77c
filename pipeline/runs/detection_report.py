"""``run detection``'s results as typed values, and its ``summary.md`` (the paper's Table 5 layout).

Pure: no file is read or written here; :mod:`pipeline.runs.detection` scores the runs, builds a
:class:`DetectionSummary` and writes ``summary.json`` (its :meth:`DetectionSummary.to_json`) and ``summary.md``
(:func:`markdown_summary`).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Mapping, Optional

from pipeline.report import finite_or_none, markdown_table

CLASSES = ("Car", "Pedestrian", "Cyclist")
DIFFS = ("Eas.", "Mod.", "Har.")
METRIC_KEYS = ("3d", "bev", "2d")
"""AP metrics of a summary, in ``summary.json``'s order."""
INPUT_LABELS = {"sparse": "Sparse LiDAR", "dense": "DenseLiDAR (w/o PP)", "dense_pp": "DenseLiDAR (w PP)",
                "pseudo": "Pseudo depth (IP-Basic)"}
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
PAPER_ROW = {"sparse": "Sparse LiDAR", "dense": "DenseLiDAR (w/o PP)", "dense_pp": "DenseLiDAR (w PP)"}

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


@dataclass(frozen=True)
class DetectionSummary:
    """``summary.json`` of ``run detection``: AP per input (R40, %) and the number of frustums per input."""

    data: str
    split: str
    frames: int
    inputs: Mapping[str, APBlock]
    frustums: Mapping[str, int]
    recall_points: int = 40

    def __post_init__(self) -> None:
        if list(self.inputs) != list(self.frustums):
            raise ValueError(f"inputs {list(self.inputs)} and frustum counts {list(self.frustums)} differ")

    def to_json(self) -> dict:
        """The ``summary.json`` layout: data, split, recall_points, inputs, frames, frustums (in this order)."""
        return {"data": self.data, "split": self.split, "recall_points": self.recall_points,
                "inputs": {n: b.to_json() for n, b in self.inputs.items()}, "frames": self.frames,
                "frustums": dict(self.frustums)}


def _cell(v: Optional[float]) -> str:
    return "n/a" if v is None else f"{v:.2f}"


def _input_label(name: str) -> str:
    return f"{INPUT_LABELS[name]} (`{name}`)"


def markdown_summary(summary: DetectionSummary, data_label: str, synthetic: bool,
                     weights_notes: Mapping[str, str]) -> str:
    """summary.md: the paper's Table 5 layout for these inputs, the paper's KITTI rows beside, BEV / 2D below."""
    ap_head = ["Input", *(f"{c} {d}" for c in CLASSES for d in DIFFS)]
    lines = [f"# F-PointNet 3D detection, {summary.split} split: sparse LiDAR vs DenseLiDAR depth", "",
             f"Data: {data_label} ({summary.frames} frames)."]
    if synthetic:
        lines.append("These are results on SYNTHETIC data: they are not KITTI results and do not compare "
                     "with the paper's numbers as such.")
    else:
        lines.append("Results on the given KITTI-layout data; the detector weights are listed below "
                     "(weights trained on the synthetic world make these numbers synthetic-to-real transfer).")
    rows = []
    for name, block in summary.inputs.items():
        paper = PAPER_TABLE5.get(PAPER_ROW.get(name, ""), None)
        beside = " / ".join(f"{paper[c][1]:.2f}" for c in CLASSES) if paper else "-"
        rows.append([_input_label(name), *(_cell(v) for c in CLASSES for v in block[c].ap_3d), beside,
                     str(summary.frustums[name])])
    lines += ["", "## AP_3D (R40, %) — the paper's Table 5 layout (IoU 0.7 Car, 0.5 Pedestrian / Cyclist)", "",
              markdown_table([*ap_head, "paper's KITTI Mod. Car / Ped / Cyc", "frustums"], rows)]
    paper_rows = [[f"paper, KITTI: {row}", *(f"{v:.2f}" for c in CLASSES for v in vals[c])]
                  for row, vals in PAPER_TABLE5.items()]
    lines += ["", "## The paper's KITTI numbers (Table 5: F-PointNet AP_3D R40 on KITTI val, %)", "",
              markdown_table(ap_head, paper_rows)]
    for metric, title in (("bev", "AP_BEV"), ("2d", "AP_2D")):
        rows = [[_input_label(name), *(_cell(v) for c in CLASSES for v in block[c].metric(metric))]
                for name, block in summary.inputs.items()]
        lines += ["", f"## {title} (R40, %)", "", markdown_table(ap_head, rows)]
    lines += ["", "n/a: no valid ground truth of that class and difficulty in these frames.", "", "## Detectors", ""]
    for name, note in weights_notes.items():
        lines.append(f"- `{name}`: {note}")
    return "\n".join(lines) + "\n"


__all__ = ["CLASSES", "DIFFS", "INPUT_LABELS", "PAPER_TABLE5", "PAPER_ROW", "ClassAP", "APBlock",
           "DetectionSummary", "ap_block", "markdown_summary"]
