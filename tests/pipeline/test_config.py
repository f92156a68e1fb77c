"""Typed configs: validation errors name the key path; overrides; hashing."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal, Optional

import pytest

from pipeline.config import ExperimentConfig, config_hash, dump_yaml, load_config
from pipeline.errors import ConfigError


@dataclass(frozen=True)
class Inner:
    threshold_m: float = field(default=1.0, metadata={"gt": 0})
    mode: Literal["global", "dynamic"] = "global"
    widths: tuple[int, ...] = (32, 64)


@dataclass(frozen=True)
class Outer:
    name: str = "x"
    inner: Inner = field(default_factory=Inner)
    epochs: int = field(default=25, metadata={"min": 1})
    weights: Optional[str] = None


def write(tmp_path, text):
    p = tmp_path / "c.yaml"
    p.write_text(text)
    return p


def test_defaults_and_types(tmp_path):
    cfg = load_config(Outer, write(tmp_path, "inner:\n  threshold_m: 2\n  widths: [1, 2, 3]\n"))
    assert cfg.inner.threshold_m == 2.0 and isinstance(cfg.inner.threshold_m, float)
    assert cfg.inner.widths == (1, 2, 3) and cfg.epochs == 25 and cfg.weights is None


@pytest.mark.parametrize("text,key,msg", [
    ("inner:\n  treshold_m: 1\n", "inner.treshold_m", "unknown key"),
    ("epochs: 2.5\n", "epochs", "expected an integer"),
    ("epochs: true\n", "epochs", "expected an integer"),
    ("inner:\n  threshold_m: fast\n", "inner.threshold_m", "expected a number"),
    ("inner:\n  threshold_m: 0\n", "inner.threshold_m", "must be > 0"),
    ("epochs: 0\n", "epochs", "must be >= 1"),
    ("inner:\n  mode: adaptive\n", "inner.mode", "must be one of"),
    ("inner:\n  widths: [1, x]\n", "inner.widths[1]", "expected an integer"),
    ("inner: 3\n", "inner", "expected a mapping"),
])
def test_errors_name_the_key(tmp_path, text, key, msg):
    with pytest.raises(ConfigError, match=msg) as e:
        load_config(Outer, write(tmp_path, text))
    assert e.value.path == key


def test_overrides(tmp_path):
    cfg = load_config(Outer, write(tmp_path, "epochs: 3\n"), ["epochs=7", "inner.mode=dynamic", "weights=a/b.pt"])
    assert cfg.epochs == 7 and cfg.inner.mode == "dynamic" and cfg.weights == "a/b.pt"
    with pytest.raises(ConfigError) as e:
        load_config(Outer, None, ["inner.nope=1"])
    assert e.value.path == "inner.nope"
    with pytest.raises(ConfigError, match="key.path=value"):
        load_config(Outer, None, ["epochs"])


def test_hash_tracks_only_named_keys():
    a, b = Outer(), Outer(name="y")
    assert config_hash(a) != config_hash(b)
    assert config_hash(a, ["inner.threshold_m"]) == config_hash(b, ["inner.threshold_m"])
    assert "threshold_m: 1.0" in dump_yaml(a)


def test_bad_yaml_and_missing_file(tmp_path):
    with pytest.raises(ConfigError, match="not found"):
        load_config(Outer, tmp_path / "none.yaml")
    with pytest.raises(ConfigError, match="mapping"):
        load_config(Outer, write(tmp_path, "- 1\n- 2\n"))


def test_experiment_shard_validation():
    with pytest.raises(ConfigError) as e:
        load_config(ExperimentConfig, None, ["run.shard_index=2", "run.shard_count=2"])
    assert e.value.path == "run.shard_index"


def test_shipped_configs_load():
    from pathlib import Path

    for p in sorted((Path(__file__).resolve().parents[2] / "configs").glob("*.yaml")):
        load_config(ExperimentConfig, p)
