"""Figures of the evaluators: odometry errors per segment length (as the devkit plots them) and trajectories
(through evo's plotting module). Files are written atomically; matplotlib runs headless (Agg)."""

from __future__ import annotations

import os
from pathlib import Path
from typing import Sequence

import numpy as np

from pipeline.viz import save_figure


def plot_per_length_errors(result, path: os.PathLike | str, title: str = "") -> Path:
    """Translation [%] and rotation [deg / 100 m] error against segment length [m] (two panels, PNG).

    ``result`` is an :class:`pipeline.eval.odometry.OdometryResult`.
    """
    from matplotlib.figure import Figure

    lengths = np.array(sorted(result.per_length))
    t = np.array([result.per_length[k].t_rel_pct for k in lengths], dtype=float)
    r = np.array([result.per_length[k].r_rel_deg_per_100m for k in lengths], dtype=float)
    fig = Figure(figsize=(10, 4), constrained_layout=True)
    for ax, y, label in ((fig.add_subplot(121), t, "Translation Error [%]"),
                         (fig.add_subplot(122), r, "Rotation Error [deg/100m]")):
        ax.plot(lengths, y, "b-o", label="estimate")
        ax.set_xlabel("Path Length [m]")
        ax.set_ylabel(label)
        ax.set_xlim(0, max(lengths) + 50)
        ax.set_ylim(bottom=0)
        ax.grid(True, alpha=0.3)
        ax.legend(loc="upper right")
    fig.suptitle(title or f"t_rel {result.t_rel_pct:.4f} %, r_rel {result.r_rel_deg_per_100m:.4f} deg/100m "
                          f"(align: {result.align})")
    return save_figure(fig, path)


def plot_trajectories(trajectories: Sequence, labels: Sequence[str], path: os.PathLike | str,
                      plot_mode: str = "xz") -> Path:
    """Top view (camera x-z plane by default) of evo trajectories through ``evo.tools.plot`` (PNG)."""
    from evo.tools import plot as evo_plot
    from matplotlib.figure import Figure

    mode = evo_plot.PlotMode[plot_mode]
    fig = Figure(figsize=(7, 7))
    ax = evo_plot.prepare_axis(fig, mode)
    styles = ["--", "-", "-.", ":"]
    colors = ["black", "tab:blue", "tab:red", "tab:green", "tab:orange", "tab:purple", "tab:brown", "tab:cyan"]
    for i, (traj, label) in enumerate(zip(trajectories, labels)):
        evo_plot.traj(ax, mode, traj, style=styles[i % 4], color=colors[i % len(colors)], label=label)
    return save_figure(fig, path)
