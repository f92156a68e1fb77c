"""``run slam``'s figures: every mode's trajectory against the ground truth, and the devkit's per-length errors."""

from __future__ import annotations

from pathlib import Path
from typing import Mapping, Optional, Sequence

import numpy as np

from pipeline.runs.slam_report import MODES, CrossSummary, RunRecord, SlamSummary


def representative_run(records: Sequence[RunRecord]) -> RunRecord | None:
    """The run a mode's figures show: the median t_rel of the scored runs, else the first tracked one."""
    ok = [r for r in records if not r.failed and r.trajectory]
    if not ok:
        return None
    scored = [r for r in ok if r.t_rel_pct is not None]
    return sorted(scored, key=lambda r: r.t_rel_pct)[(len(scored) - 1) // 2] if scored else ok[0]


def write_figures(fig_dir: Path, gt_cam0: np.ndarray, gt_path: Path, summary: SlamSummary,
                  records: Mapping[str, Sequence[RunRecord]], times_path: Path) -> list[Path]:
    """Trajectories of every mode against the ground truth, and the per-length errors of each mode.

    Args:
        fig_dir: folder of ``trajectories.png`` and ``per_length_<mode>.png``.
        gt_cam0: (N, 4, 4) ground-truth camera-0 poses of the frames that were run [m].
        gt_path: the ground-truth pose file the runs are scored against.
        summary: the sequence's summary (its name and data label title the figures).
        records: mode -> its runs' records; a mode's figures show its :func:`representative_run`, whose
            ``trajectory`` is its TUM file, scored as :func:`pipeline.runs.slam_report.score_run` scores it.
        times_path: the sequence's ``times.txt`` (the ground truth's timestamps).
    """
    from evo.core.trajectory import PosePath3D

    from pipeline.eval.odometry_files import evaluate_odometry_files
    from pipeline.eval.plots import plot_per_length_errors, plot_trajectories

    written = []
    trajs = [PosePath3D(poses_se3=list(gt_cam0))]
    labels = ["ground truth"]
    for name, recs in records.items():
        rep = representative_run(recs)
        if rep is None:
            continue
        align = MODES[name].align
        res, _, aligned = evaluate_odometry_files(gt_path, rep.trajectory, align, fmt="tum", times_path=times_path)
        trajs.append(aligned)
        t = "" if rep.t_rel_pct is None else f", t_rel {rep.t_rel_pct:.2f} %"
        labels.append(f"{name} (run {rep.run}{t}{', Sim(3)' if align == 'sim3' else ''})")
        if rep.t_rel_pct is not None:
            written.append(plot_per_length_errors(
                res, fig_dir / f"per_length_{name}.png",
                title=f"seq {summary.seq} {name}, run {rep.run}: t_rel {res.t_rel_pct:.2f} %, r_rel "
                      f"{res.r_rel_deg_per_100m:.2f} deg/100m (align {res.align}) - {summary.data}"))
    written.append(plot_trajectories(trajs, labels, fig_dir / "trajectories.png"))
    return written


def t_rel_axis_is_log(means: Sequence[Optional[float]], span: float = 20.0) -> bool:
    """Whether the t_rel figure needs a log axis: the positive means [%] span more than ``span`` times (a
    highway's tens of percent beside an urban sequence's tenths would leave the urban bars invisible)."""
    pos = [m for m in means if m is not None and m > 0]
    return len(pos) > 1 and max(pos) / min(pos) > span


def write_sequences_figure(path: Path, cross: CrossSummary) -> Path | None:
    """t_rel [%] per sequence and mode, bars at the mean with the runs' std as error bars; a mode whose runs all
    failed is marked 'failed', one with no scored run 'n/a'. None (nothing written) when no mode ran."""
    from matplotlib.figure import Figure

    from pipeline.viz import save_figure

    seqs = list(cross.modes)
    modes = [m for m in MODES if any(m in cross.modes[q] for q in seqs)]
    if not seqs or not modes:
        return None
    fig = Figure(figsize=(max(6.0, 1.6 * len(seqs) * max(1, len(modes)) / 3), 4.5), constrained_layout=True)
    ax = fig.add_subplot(111)
    width = 0.8 / len(modes)
    top = max([e.t_rel_pct.mean + (e.t_rel_pct.std or 0) for q in seqs for e in cross.modes[q].values()
               if e.t_rel_pct.mean is not None] or [1.0])
    means = [e.t_rel_pct.mean for q in seqs for e in cross.modes[q].values() if e.t_rel_pct.mean is not None]
    log = t_rel_axis_is_log(means)
    floor = 10 ** np.floor(np.log10(min(m for m in means if m > 0)) - 0.5) if log else 0.0
    for k, mode in enumerate(modes):
        x = np.arange(len(seqs)) + (k - (len(modes) - 1) / 2) * width
        for xi, q in zip(x, seqs):
            e = cross.modes[q].get(mode)
            if e is None:
                continue
            if e.t_rel_pct.mean is None:
                ax.text(xi, floor * 1.2 if log else 0.02 * top, "failed" if e.all_failed else "n/a", rotation=90,
                        ha="center", va="bottom", fontsize=7)
                continue
            ax.bar(xi, e.t_rel_pct.mean, width, yerr=e.t_rel_pct.std, capsize=3, color=f"C{k}",
                   label=MODES[mode].label if q == next(s for s in seqs if mode in cross.modes[s]) else None)
    kinds = {q: (cross.sequences[q].character or "").replace("_", " ") for q in seqs}
    ax.set_xticks(np.arange(len(seqs)), [f"{q}\n{kinds[q]}" if kinds[q] else q for q in seqs])
    ax.set_ylabel("t_rel [%] (mean ± std over runs)" + (", log scale" if log else ""))
    if log:
        ax.set_yscale("log")
        ax.set_ylim(floor, top * 2.0)
    else:
        ax.set_ylim(0, top * 1.15)
    ax.grid(True, axis="y", alpha=0.3)
    if ax.get_legend_handles_labels()[1]:
        ax.legend(fontsize=8)
    ax.set_title(f"ORB-SLAM3 across sequences - {cross.data}", fontsize=9)
    return save_figure(fig, path)


__all__ = ["representative_run", "t_rel_axis_is_log", "write_figures", "write_sequences_figure"]
