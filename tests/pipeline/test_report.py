"""The one Markdown table builder and the JSON-safe number (pipeline.report)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from pipeline.report import finite_or_none, markdown_table


def test_table_layout_by_hand():
    got = markdown_table(["map", "RMSE mm"], [["sparse", "1.50"], ["GT+", "0.25"]])
    assert got == "| map | RMSE mm |\n|---|---|\n| sparse | 1.50 |\n| GT+ | 0.25 |"


def test_header_only_and_single_column():
    assert markdown_table(["a"], []) == "| a |\n|---|"
    assert markdown_table(("x", "y", "z"), ()) == "| x | y | z |\n|---|---|---|"


def test_empty_cell_is_one_space():
    # as the SLAM report's "+DeepLiDARD | not run here | | |" row always was
    got = markdown_table(["m", "a", "b", "c"], [["row", "", "", "9"]])
    assert got == "| m | a | b | c |\n|---|---|---|---|\n| row | | | 9 |"


def test_alignment_rules():
    got = markdown_table(["l", "r", "c", "d"], [["1", "2", "3", "4"]], align=["left", "right", "center", None])
    assert got.splitlines()[1] == "|:---|---:|:---:|---|"


@pytest.mark.parametrize("rows", [[["1"]], [["1", "2"], ["1", "2", "3"]], [["1", "2"], []]])
def test_ragged_rows_rejected(rows):
    with pytest.raises(ValueError, match="cells for 2 columns"):
        markdown_table(["a", "b"], rows)


def test_bad_header_or_align_rejected():
    with pytest.raises(ValueError, match="at least one column"):
        markdown_table([], [])
    with pytest.raises(ValueError, match="align has 1 entries for 2 columns"):
        markdown_table(["a", "b"], [], align=["left"])
    with pytest.raises(ValueError, match="unknown alignment 'middle'"):
        markdown_table(["a"], [], align=["middle"])


def test_finite_or_none():
    assert finite_or_none(None) is None
    assert finite_or_none(float("nan")) is None and finite_or_none(-math.inf) is None
    assert finite_or_none(np.float32(np.inf)) is None
    v = finite_or_none(np.float32(0.5))
    assert v == 0.5 and type(v) is float
    assert finite_or_none(3) == 3.0 and type(finite_or_none(3)) is float
