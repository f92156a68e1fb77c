"""Typed experiment configs: ``load_config(ExperimentConfig, "configs/x.yaml", ["a.b=1"])``.

The machinery is in :mod:`pipeline.config.core`; each pipeline stage owns one section module here.
"""

from pipeline.config.core import (
    apply_overrides,
    config_hash,
    dump_yaml,
    from_dict,
    load_config,
    parse_override,
    to_dict,
)
from pipeline.config.experiment import DataConfig, ExperimentConfig, RunConfig

__all__ = [
    "DataConfig", "ExperimentConfig", "RunConfig", "apply_overrides", "config_hash", "dump_yaml", "from_dict",
    "load_config", "parse_override", "to_dict",
]
