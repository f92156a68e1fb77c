"""``run indoor``'s results: per-frame scores averaged into ``summary.json``, and ``summary.md`` beside the
paper's Table 7 (its NYUv2 figures).

Pure: nothing is read or written here; :mod:`pipeline.runs.indoor` scores the frames and writes the files.
Per-frame records are those of :func:`pipeline.completion.indoor.score_indoor_frame`; a method's value at a
sample count is the mean over frames of the per-frame metric (RMSE [m] per frame, then averaged, as the NYUv2
depth-completion work reports it with a batch of one).
"""

from __future__ import annotations

from typing import Mapping, Sequence

import numpy as np

from pipeline.report import finite_or_none, markdown_table

METRICS = ("rmse_m", "rel", "delta1")
LABELS = {
    "denselidar": "DenseLiDAR",
    "dcu": "single DCU (stand-in for DeepLiDAR)",
    "pseudo": "pseudo depth (IP-Basic, indoor fill)",
}
PAPER_TABLE7 = {
    # The paper's Table 7: RMSE [m] on NYUv2 (labelled set, 2:1 split) per number of sampled points.
    "DeepLiDAR": {100: 0.381, 300: 0.339, 500: 0.320, 1000: 0.289, 3000: 0.255, 5000: 0.189, 10000: 0.149},
    "DenseLiDAR": {100: 0.298, 300: 0.270, 500: 0.258, 1000: 0.231, 3000: 0.199, 5000: 0.147, 10000: 0.101},
}
PAPER_LABEL = "paper's Table 7 (NYUv2)"
TRAINING_NOTE = ("one model per method, trained on crops whose number of sampled points is drawn log-uniformly "
                 "from [{lo}, {hi}] over the whole frame, and evaluated at every count (the paper does not say "
                 "how it trained per count)")
PROTOCOL_NOTES = {
    "paper": "the paper's: full 480x640 frames, N uniformly sampled valid pixels per frame (the same pixels at "
             "every evaluation: seed from the frame index and N), depth capped at {max:g} m",
    "ma": "Ma et al.'s: resized to 240x320, centre crop 228x304 (intrinsics halved and shifted), N uniformly "
          "sampled valid pixels per frame (seed from the frame index and N), depth capped at {max:g} m",
}


def average_scores(records: Sequence[Mapping[str, Mapping[str, Mapping[str, float]]]], methods: Sequence[str],
                   samples: Sequence[int]) -> dict[str, dict[str, dict[str, float | None]]]:
    """Mean over frames of every metric, per method (``pseudo`` included when present) and sample count.

    Returns ``{method: {"<n>": {"rmse_m", "rel", "delta1"[, "points_in"]}}}``; NaN becomes None.
    """
    if not records:
        raise ValueError("no frame records to average")
    out: dict[str, dict[str, dict[str, float | None]]] = {}
    for m in methods:
        out[m] = {}
        for n in samples:
            rows = [r[m][str(n)] for r in records]
            keys = [k for k in (*METRICS, "points_in") if k in rows[0]]
            out[m][str(n)] = {k: finite_or_none(float(np.mean([row[k] for row in rows]))) for k in keys}
    return out


def falls_monotonically(values: Mapping[str, Mapping[str, float | None]], samples: Sequence[int],
                        key: str = "rmse_m") -> bool:
    """True when ``key`` strictly falls as the number of points grows (sorted ``samples``)."""
    v = [values[str(n)][key] for n in sorted(samples)]
    return all(a is not None and b is not None and b < a for a, b in zip(v, v[1:]))


def _cell(v: float | None, digits: int = 3) -> str:
    return "-" if v is None else f"{v:.{digits}f}"


def markdown_summary(summary: Mapping) -> str:
    """``summary.md``: RMSE [m] per sample count for both methods and the pseudo depth, the paper's Table 7
    beside (labelled as its NYUv2 figures), then REL and delta1, and what the numbers rest on."""
    samples = [int(n) for n in summary["samples"]]
    methods = summary["methods"]
    pseudo = summary.get("pseudo")
    cols = [*methods, *(["pseudo"] if pseudo else [])]
    values = {**methods, **({"pseudo": pseudo} if pseudo else {})}
    synthetic = bool(summary.get("synthetic"))
    lines = ["# Indoor study (the paper's Table 7)", "",
             f"Data: {summary['data']}; split `{summary['split']}`, {summary['frames']} frames.", ""]
    if synthetic:
        lines += ["**These are synthetic frames, not NYUv2**: the columns marked NYUv2 are the paper's figures on "
                  "real NYUv2, shown for reference, not a like-for-like comparison.", ""]
    lines += [f"Protocol: {summary['protocol_note']}.", "", f"Training: {summary['training']}.", "",
              "## RMSE [m]", ""]
    header = ["points", *(LABELS.get(c, c) for c in cols), *(f"{PAPER_LABEL}: {k}" for k in PAPER_TABLE7)]
    rows = []
    for n in samples:
        paper = [_cell(PAPER_TABLE7[k].get(n)) for k in PAPER_TABLE7]
        rows.append([str(n), *(_cell(values[c][str(n)]["rmse_m"]) for c in cols), *paper])
    lines += [markdown_table(header, rows), ""]
    for key, title in (("rel", "REL"), ("delta1", "δ < 1.25")):
        lines += [f"## {title}", "", markdown_table(
            ["points", *(LABELS.get(c, c) for c in cols)],
            [[str(n), *(_cell(values[c][str(n)][key]) for c in cols)] for n in samples]), ""]
    lines += ["## Notes", ""]
    for m in methods:
        verdict = "falls" if falls_monotonically(methods[m], samples) else "does not fall"
        lines.append(f"- {LABELS.get(m, m)}: RMSE {verdict} monotonically from {samples[0]} to {samples[-1]} points.")
    if "denselidar" in methods and all("points_in" in methods["denselidar"][str(n)] for n in samples):
        kept = ", ".join(f"{n}: {methods['denselidar'][str(n)]['points_in']:.0f}" for n in samples)
        lines.append(f"- Points reaching DenseLiDAR after rectification (mean per frame): {kept}.")
    lines += ["- The single DCU is DenseLiDAR's baseline with all three designs off (raw points and their mask, "
              "depth predicted directly, no structural loss): the project's stand-in for DeepLiDAR, not DeepLiDAR "
              "(three DCUs and surface normals).",
              "- The pseudo depth is IP-Basic's fast fill adapted to uniform samples (no column extrapolation, "
              "nearest filled depth in the remaining holes, then the Gaussian; see pipeline/completion/indoor.py).",
              f"- The paper's columns are its {PAPER_LABEL} RMSE: the labelled NYUv2 set split 2:1, its own "
              "training, which it does not describe per count."]
    return "\n".join(lines) + "\n"
