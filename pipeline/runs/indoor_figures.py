"""``run indoor``'s figure: RMSE [m] against the number of sampled points (log axis), one line per method and
the paper's Table 7 lines (its NYUv2 figures, dashed). Headless matplotlib (Agg), written atomically."""

from __future__ import annotations

import os
from pathlib import Path
from typing import Mapping

from pipeline.runs.indoor_report import LABELS, PAPER_LABEL, PAPER_TABLE7
from pipeline.viz import save_figure

STYLES = {"denselidar": ("tab:red", "o"), "dcu": ("tab:blue", "s"), "pseudo": ("tab:gray", "^")}


def plot_rmse_vs_samples(summary: Mapping, path: os.PathLike | str) -> Path:
    """The figure of ``summary`` (the ``summary.json`` of :mod:`pipeline.runs.indoor`) as a PNG at ``path``."""
    import matplotlib

    matplotlib.use("Agg")
    from matplotlib.figure import Figure

    samples = sorted(int(n) for n in summary["samples"])
    lines = dict(summary["methods"])
    if summary.get("pseudo"):
        lines["pseudo"] = summary["pseudo"]
    fig = Figure(figsize=(7, 4.5), constrained_layout=True)
    ax = fig.add_subplot(111)
    for name, values in lines.items():
        pts = [(n, values[str(n)]["rmse_m"]) for n in samples if values[str(n)]["rmse_m"] is not None]
        colour, marker = STYLES.get(name, ("k", "o"))
        ax.plot([p[0] for p in pts], [p[1] for p in pts], color=colour, marker=marker, label=LABELS.get(name, name))
    for name, colour in (("DenseLiDAR", "tab:red"), ("DeepLiDAR", "tab:blue")):
        pts = sorted(PAPER_TABLE7[name].items())
        ax.plot([p[0] for p in pts], [p[1] for p in pts], color=colour, ls="--", lw=1, marker=".",
                label=f"{PAPER_LABEL}: {name}")
    ax.set_xscale("log")
    ax.set_xlabel("sampled points per frame")
    ax.set_ylabel("RMSE [m]")
    ax.set_ylim(bottom=0)
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)
    data = summary["data"]
    ax.set_title(f"{data if len(data) < 90 else data[:87] + '...'}\nprotocol {summary['protocol']}", fontsize=8)
    return save_figure(fig, path)


__all__ = ["plot_rmse_vs_samples"]
