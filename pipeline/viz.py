"""Figures shared by the stages: colour-mapped depth maps and bird's-eye point views (matplotlib, Agg).

Depth is shown with one fixed colour scale (``turbo``, 0 to ``max_m`` metres, black = no value) so that maps
of one figure compare directly; errors with a diverging scale in metres.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Optional, Sequence

import numpy as np

from pipeline.fsutil import atomic_path


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def save_figure(fig, path: os.PathLike | str, dpi: int = 100) -> Path:
    """Write a matplotlib figure to ``path`` as PNG, atomically (a temporary name, then a rename; its folder made
    first), and release it; returns the path."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format="png", dpi=dpi)
    _plt().close(fig)
    return path


def colorize_depth(depth_m: np.ndarray, max_m: float = 80.0) -> np.ndarray:
    """(H, W, 3) uint8 RGB of a depth map [m]: turbo colour map over [0, max_m], black where there is no value."""
    plt = _plt()
    d = np.clip(np.asarray(depth_m, np.float64) / max_m, 0, 1)
    rgb = (plt.get_cmap("turbo")(d)[..., :3] * 255).astype(np.uint8)
    rgb[~(np.asarray(depth_m) > 0)] = 0
    return rgb


def depth_panels_figure(panels: Sequence[tuple[str, np.ndarray, str]], title: str = "", max_m: float = 80.0,
                        err_max_m: float = 5.0):
    """A matplotlib figure of one column of panels ``(caption, array, kind)``; kind ``rgb`` (H, W, 3 uint8),
    ``depth`` [m, fixed scale 0..``max_m``] or ``error`` [m, -``err_max_m``..``err_max_m``]."""
    plt = _plt()
    h, w = np.asarray(panels[0][1]).shape[:2]
    # figure width from the image aspect, so every panel (colour bar or not) fills the same column width
    fig, axes = plt.subplots(len(panels), 1, figsize=(1.9 * w / max(h, 1) + 1.2, 2.1 * len(panels)),
                             squeeze=False, layout="constrained")
    for ax, (caption, arr, kind) in zip(axes[:, 0], panels):
        if kind == "rgb":
            ax.imshow(arr)
            # an invisible colour bar keeps the RGB panel as wide as the depth panels below it
            fig.colorbar(plt.cm.ScalarMappable(), ax=ax, fraction=0.015, pad=0.01).ax.set_visible(False)
        elif kind == "depth":
            im = ax.imshow(np.where(arr > 0, arr, np.nan), cmap="turbo", vmin=0, vmax=max_m, interpolation="nearest")
            ax.set_facecolor("black")
            fig.colorbar(im, ax=ax, fraction=0.015, pad=0.01, label="m")
        else:
            im = ax.imshow(arr, cmap="RdBu_r", vmin=-err_max_m, vmax=err_max_m, interpolation="nearest")
            ax.set_facecolor("lightgrey")
            fig.colorbar(im, ax=ax, fraction=0.015, pad=0.01, label="m")
        ax.set_title(caption, fontsize=9, loc="left")
        ax.set_xticks([])
        ax.set_yticks([])
    if title:
        fig.suptitle(title, fontsize=10)
    return fig


def save_depth_panels(path: os.PathLike | str, panels: Sequence[tuple[str, np.ndarray, str]], title: str = "",
                      max_m: float = 80.0, err_max_m: float = 5.0) -> None:
    """Write :func:`depth_panels_figure` to ``path`` (atomically)."""
    save_figure(depth_panels_figure(panels, title, max_m, err_max_m), path, dpi=90)


def save_bev_clouds(path: os.PathLike | str, clouds: Sequence[tuple[str, np.ndarray]], title: str = "",
                    x_range_m: tuple[float, float] = (-25, 25), z_range_m: tuple[float, float] = (0, 60),
                    boxes: Optional[Sequence[tuple[np.ndarray, str]]] = None) -> None:
    """Bird's-eye views (x right, z forward, rectified camera frame [m]) of point sets side by side.

    ``boxes``: optional (corners (N, 8, 3), colour) pairs drawn on every panel (their bottom face).
    """
    plt = _plt()
    fig, axes = plt.subplots(1, len(clouds), figsize=(4.2 * len(clouds), 5), squeeze=False)
    for ax, (caption, pts) in zip(axes[0], clouds):
        pts = np.asarray(pts)
        n_all = len(pts)
        if len(pts) > 60000:
            pts = pts[np.random.default_rng(0).choice(len(pts), 60000, replace=False)]
        ax.scatter(pts[:, 0], pts[:, 2], s=0.2, c=-pts[:, 1], cmap="viridis", linewidths=0)
        for corners, colour in boxes or ():
            for c in np.asarray(corners):
                b = c[[0, 1, 2, 3, 0]]
                ax.plot(b[:, 0], b[:, 2], color=colour, lw=1)
        ax.set_xlim(*x_range_m)
        ax.set_ylim(*z_range_m)
        ax.set_aspect("equal")
        ax.set_title(f"{caption}: {n_all} points", fontsize=9)
        ax.set_xlabel("x [m]")
        ax.set_ylabel("z [m]")
    if title:
        fig.suptitle(title, fontsize=10)
    save_figure(fig, path, dpi=90)
