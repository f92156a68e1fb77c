"""The shipped weights (pipeline/weights): within the size budget, loadable with weights_only, and documented."""

from __future__ import annotations

from pathlib import Path

import pytest

WEIGHTS = Path(__file__).resolve().parents[2] / "pipeline" / "weights"
BUDGET_MB = 40.0


def _shipped() -> list[Path]:
    return sorted(WEIGHTS.rglob("*.pt"))


def test_all_shipped_weights_fit_the_budget():
    files = _shipped()
    assert files, f"no weights under {WEIGHTS}"
    total = sum(p.stat().st_size for p in files) / 2**20
    assert total <= BUDGET_MB, f"{total:.1f} MB of weights, budget {BUDGET_MB} MB"


@pytest.mark.parametrize("path", _shipped(), ids=lambda p: str(p.relative_to(WEIGHTS)))
def test_every_shipped_checkpoint_loads_and_is_documented(path):
    from pipeline.torchutil import load_checkpoint

    state = load_checkpoint(path)  # torch.load(weights_only=True) inside
    assert state["model"] and isinstance(state["meta"], dict)
    readme = (WEIGHTS / "README.md").read_text()
    # every file is listed in the README (its files table), beside the command that made it
    assert f"`{path.relative_to(WEIGHTS)}`" in readme
