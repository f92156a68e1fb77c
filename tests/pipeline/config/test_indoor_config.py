"""Config section ``indoor`` and the indoor study's default config."""

from __future__ import annotations

from pathlib import Path

import pytest

from pipeline.config import ExperimentConfig, load_config
from pipeline.config.indoor import DEFAULT_SAMPLES
from pipeline.errors import ConfigError
from pipeline.nyu.protocol import MAX_DEPTH_M, PAPER_SAMPLE_COUNTS

CONFIG = Path(__file__).resolve().parents[3] / "configs" / "indoor_default.yaml"


def test_defaults_are_the_papers():
    cfg = load_config(ExperimentConfig)
    assert cfg.indoor.samples == DEFAULT_SAMPLES == PAPER_SAMPLE_COUNTS
    assert cfg.indoor.protocol == "paper" and cfg.indoor.max_depth_m == MAX_DEPTH_M


@pytest.mark.parametrize("override, key, fragment", [
    ("indoor.sampels=[1]", "indoor.sampels", "unknown key"),
    ("indoor.samples=[100, 100]", "indoor.samples", "twice"),
    ("indoor.samples=[0]", "indoor.samples", ">= 1"),
    ("indoor.protocol=nyu", "indoor.protocol", "must be one of"),
    ("indoor.train_samples_max=50", "indoor.train_samples_max", ">= train_samples_min"),
    ("indoor.holdout_frames=x", "indoor.holdout_frames", "expected an integer"),
])
def test_bad_values_name_the_key(override, key, fragment):
    with pytest.raises(ConfigError, match=fragment) as e:
        load_config(ExperimentConfig, None, [override])
    assert e.value.path == key


def test_the_default_config_is_sized_for_the_indoor_study():
    cfg = load_config(ExperimentConfig, CONFIG)
    c = cfg.completion
    assert c.width == 0.125 and c.top_crop == 0 and c.min_depth_m == 0.1 and c.holdout_drives == 0
    assert c.crop_h <= 228 and c.crop_w <= 304  # the crops fit both protocols' frames
    assert cfg.data.synth_preset == "indoor" and cfg.indoor.holdout_frames > 0
    assert "step" in CONFIG.read_text() and "log-uniform" in CONFIG.read_text()
