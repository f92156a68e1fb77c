"""The root experiment config: removed keys are rejected as unknown, by name."""

from __future__ import annotations

import dataclasses

import pytest

from pipeline.config import ExperimentConfig, RunConfig, load_config
from pipeline.errors import ConfigError


@pytest.mark.parametrize("key", ["workers", "shard_index", "shard_count"])
def test_removed_run_keys_are_unknown(key):
    with pytest.raises(ConfigError) as e:
        load_config(ExperimentConfig, None, [f"run.{key}=2"])
    assert e.value.path == f"run.{key}"
    assert e.value.message == "unknown key (known: seed)"


def test_removed_run_keys_are_unknown_in_a_yaml_file(tmp_path):
    p = tmp_path / "x.yaml"
    p.write_text("run:\n  seed: 3\n  workers: 2\n")
    with pytest.raises(ConfigError) as e:
        load_config(ExperimentConfig, p)
    assert str(e.value) == "run.workers: unknown key (known: seed)"


def test_run_seed_still_loads():
    assert [f.name for f in dataclasses.fields(RunConfig)] == ["seed"]
    assert load_config(ExperimentConfig, None, ["run.seed=7"]).run.seed == 7
