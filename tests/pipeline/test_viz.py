"""Figures: the depth colour map and the panel layout."""

import numpy as np
import pytest

from pipeline.viz import colorize_depth, depth_panels_figure, save_depth_panels


def test_colorize_depth_black_where_empty_and_fixed_scale():
    d = np.array([[0.0, 40.0, 80.0, 200.0]], np.float32)
    rgb = colorize_depth(d, max_m=80.0)
    assert rgb.shape == (1, 4, 3) and rgb.dtype == np.uint8
    assert (rgb[0, 0] == 0).all()  # no value
    assert (rgb[0, 2] == rgb[0, 3]).all()  # beyond max_m saturates to the top colour
    assert not (rgb[0, 1] == rgb[0, 2]).all()


def test_panels_share_one_column_width(tmp_path):
    """The RGB panel (no colour bar) is laid out as wide as the depth and error panels (with colour bars)."""
    import matplotlib.pyplot as plt

    rng = np.random.default_rng(0)
    rgb = rng.integers(0, 255, (60, 200, 3), dtype=np.uint8)
    depth = rng.uniform(0, 80, (60, 200)).astype(np.float32)
    fig = depth_panels_figure([("rgb", rgb, "rgb"), ("depth", depth, "depth"), ("error", depth - 40, "error")])
    fig.canvas.draw()
    images = [ax for ax in fig.axes if ax.images and ax.get_title(loc="left")]
    assert len(images) == 3
    boxes = [ax.get_window_extent() for ax in images]
    assert boxes[0].width == pytest.approx(boxes[1].width, rel=0.02)
    assert boxes[0].x0 == pytest.approx(boxes[1].x0, abs=3)
    plt.close(fig)
    out = tmp_path / "p.png"
    save_depth_panels(out, [("rgb", rgb, "rgb"), ("depth", depth, "depth")])
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
