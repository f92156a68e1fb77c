"""Pure helpers for the runs' reports: one Markdown table builder and the JSON-safe number.

Nothing here reads or writes files; the run modules (``pipeline.runs``) build their ``summary.md`` and
``summary.json`` from these.
"""

from __future__ import annotations

import math
from typing import Optional, Sequence

ALIGN_RULES = {None: "---", "left": ":---", "right": "---:", "center": ":---:"}
"""Separator cell per column alignment (None: the renderer's default, left in GitHub's Markdown)."""


def _row(cells: Sequence[str]) -> str:
    # an empty cell renders as a single space: "| a | |", as the hand-built tables did
    return "|" + "|".join(f" {c} " if c else " " for c in cells) + "|"


def markdown_table(header: Sequence[str], rows: Sequence[Sequence[str]],
                   align: Optional[Sequence[Optional[str]]] = None) -> str:
    """A GitHub Markdown table: ``| h1 | h2 |``, ``|---|---|``, then one line per row; no trailing newline.

    Args:
        header: column titles (at least one).
        rows: one sequence of cell strings per row, each as long as ``header``; cells are written as given.
        align: per column None, "left", "right" or "center" (default: None for every column, plain ``---``).

    Raises:
        ValueError: an empty header, a row (or ``align``) of another length than the header, or an unknown
            alignment.
    """
    n = len(header)
    if n == 0:
        raise ValueError("a Markdown table needs at least one column")
    rules = [ALIGN_RULES[None]] * n
    if align is not None:
        if len(align) != n:
            raise ValueError(f"align has {len(align)} entries for {n} columns")
        bad = [a for a in align if a not in ALIGN_RULES]
        if bad:
            raise ValueError(f"unknown alignment {bad[0]!r}; expected one of None, 'left', 'right', 'center'")
        rules = [ALIGN_RULES[a] for a in align]
    for i, r in enumerate(rows):
        if len(r) != n:
            raise ValueError(f"row {i} has {len(r)} cells for {n} columns: {list(r)!r}")
    lines = [_row(header), "|" + "|".join(rules) + "|"]
    lines += [_row(r) for r in rows]
    return "\n".join(lines)


def finite_or_none(x) -> Optional[float]:
    """``float(x)``, or None for None, NaN and infinities (JSON has no NaN)."""
    return float(x) if x is not None and math.isfinite(float(x)) else None


__all__ = ["markdown_table", "finite_or_none", "ALIGN_RULES"]
