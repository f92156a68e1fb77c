"""YAML -> frozen, typed dataclasses, with validation and ``--set key.path=value`` overrides.

A config class is a frozen dataclass whose fields are typed with ``int``, ``float``, ``str``, ``bool``,
``Optional[...]``, ``Literal[...]``, ``tuple[T, ...]``, ``list[T]`` or another config dataclass. Range limits
go in field metadata: ``field(default=1.0, metadata={"min": 0, "max": 10})``. Loading rejects unknown keys,
wrong types and out-of-range values with a :class:`~pipeline.errors.ConfigError` naming the key path.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import os
import types
import typing
from pathlib import Path
from typing import Any, Literal, Mapping, Optional, Sequence, TypeVar, Union

import yaml

from pipeline.errors import ConfigError

T = TypeVar("T")


def _type_name(tp: Any) -> str:
    return getattr(tp, "__name__", None) or str(tp).replace("typing.", "")


def _convert(value: Any, tp: Any, key: str) -> Any:
    """Check ``value`` against type ``tp`` and convert it (YAML lists -> tuples, ints -> floats)."""
    origin = typing.get_origin(tp)
    args = typing.get_args(tp)
    if origin in (Union, types.UnionType):
        if value is None and type(None) in args:
            return None
        errors = []
        for a in args:
            if a is type(None):
                continue
            try:
                return _convert(value, a, key)
            except ConfigError as e:
                errors.append(e.message)
        raise ConfigError(f"expected {_type_name(tp)}, got {value!r}", key)
    if origin is Literal:
        if value not in args:
            raise ConfigError(f"must be one of {list(args)}, got {value!r}", key)
        return value
    if origin in (tuple, list):
        if not isinstance(value, (list, tuple)):
            raise ConfigError(f"expected a list, got {value!r}", key)
        item_tp = args[0] if args else Any
        if origin is tuple and args and not (len(args) == 2 and args[1] is Ellipsis):
            if len(value) != len(args):
                raise ConfigError(f"expected {len(args)} items, got {len(value)}", key)
            return tuple(_convert(v, a, f"{key}[{i}]") for i, (v, a) in enumerate(zip(value, args)))
        return tuple(_convert(v, item_tp, f"{key}[{i}]") for i, v in enumerate(value))
    if dataclasses.is_dataclass(tp):
        if isinstance(value, tp):
            return value
        if not isinstance(value, Mapping):
            raise ConfigError(f"expected a mapping for {tp.__name__}, got {value!r}", key)
        return from_dict(tp, value, prefix=key)
    if tp is Any:
        return value
    if tp is bool:
        if not isinstance(value, bool):
            raise ConfigError(f"expected true/false, got {value!r}", key)
        return value
    if tp is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigError(f"expected an integer, got {value!r}", key)
        return value
    if tp is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ConfigError(f"expected a number, got {value!r}", key)
        return float(value)
    if tp is str:
        if not isinstance(value, str):
            raise ConfigError(f"expected a string, got {value!r}", key)
        return value
    raise ConfigError(f"unsupported config type {_type_name(tp)}", key)


def _check_range(value: Any, meta: Mapping[str, Any], key: str) -> None:
    if value is None:
        return
    values = value if isinstance(value, tuple) else (value,)
    for v in values:
        if not isinstance(v, (int, float)) or isinstance(v, bool):
            continue
        if "min" in meta and v < meta["min"]:
            raise ConfigError(f"must be >= {meta['min']}, got {v}", key)
        if "max" in meta and v > meta["max"]:
            raise ConfigError(f"must be <= {meta['max']}, got {v}", key)
        if "gt" in meta and not v > meta["gt"]:
            raise ConfigError(f"must be > {meta['gt']}, got {v}", key)


def from_dict(cls: type[T], data: Mapping[str, Any], prefix: str = "") -> T:
    """Build config dataclass ``cls`` from a mapping, validating every key (errors name the key path)."""
    hints = typing.get_type_hints(cls)
    fields = {f.name: f for f in dataclasses.fields(cls)}
    for k in data:
        if k not in fields:
            known = ", ".join(sorted(fields))
            raise ConfigError(f"unknown key (known: {known})", f"{prefix}.{k}" if prefix else str(k))
    kwargs = {}
    for name, f in fields.items():
        key = f"{prefix}.{name}" if prefix else name
        if name in data:
            value = _convert(data[name], hints[name], key)
        elif f.default is not dataclasses.MISSING:
            value = f.default
        elif f.default_factory is not dataclasses.MISSING:  # type: ignore[misc]
            value = f.default_factory()  # type: ignore[misc]
        else:
            raise ConfigError("required key missing", key)
        _check_range(value, f.metadata, key)
        kwargs[name] = value
    obj = cls(**kwargs)
    validate = getattr(obj, "validate", None)
    if callable(validate):
        validate(prefix)
    return obj


def to_dict(cfg: Any) -> Any:
    """Plain dict / list form of a config (for saving and hashing)."""
    if dataclasses.is_dataclass(cfg):
        return {f.name: to_dict(getattr(cfg, f.name)) for f in dataclasses.fields(cfg)}
    if isinstance(cfg, (list, tuple)):
        return [to_dict(v) for v in cfg]
    return cfg


def parse_override(item: str) -> tuple[list[str], Any]:
    """Split ``a.b=value`` into the key path and the value parsed as YAML (``1`` -> int, ``x`` -> str)."""
    if "=" not in item:
        raise ConfigError(f"override {item!r} must look like key.path=value")
    key, _, raw = item.partition("=")
    key = key.strip()
    if not key:
        raise ConfigError(f"override {item!r} has an empty key")
    try:
        value = yaml.safe_load(raw) if raw.strip() else ""
    except yaml.YAMLError:
        value = raw
    return key.split("."), value


def apply_overrides(data: dict, overrides: Sequence[str]) -> dict:
    """Return a copy of the raw config mapping with each ``key.path=value`` applied."""
    data = json.loads(json.dumps(data))
    for item in overrides:
        path, value = parse_override(item)
        node = data
        for part in path[:-1]:
            nxt = node.setdefault(part, {})
            if not isinstance(nxt, dict):
                raise ConfigError("cannot set a key below a value that is not a mapping", ".".join(path))
            node = nxt
        node[path[-1]] = value
    return data


def load_config(cls: type[T], path: Optional[os.PathLike | str] = None, overrides: Sequence[str] = ()) -> T:
    """Load ``cls`` from a YAML file (or its defaults when ``path`` is None), then apply overrides."""
    data: dict = {}
    if path is not None:
        p = Path(path)
        if not p.is_file():
            raise ConfigError("config file not found", p)
        try:
            loaded = yaml.safe_load(p.read_text())
        except yaml.YAMLError as e:
            raise ConfigError(f"not valid YAML ({e.__class__.__name__})", p) from None
        if loaded is None:
            loaded = {}
        if not isinstance(loaded, dict):
            raise ConfigError("top level must be a mapping", p)
        data = loaded
    return from_dict(cls, apply_overrides(data, overrides))


def config_hash(cfg: Any, keys: Optional[Sequence[str]] = None) -> str:
    """SHA-256 (first 16 hex digits) of the config, or of the listed dotted ``keys`` only."""
    d = to_dict(cfg)
    if keys is not None:
        picked = {}
        for k in keys:
            node = d
            for part in k.split("."):
                node = node[part]
            picked[k] = node
        d = picked
    return hashlib.sha256(json.dumps(d, sort_keys=True).encode()).hexdigest()[:16]


def dump_yaml(cfg: Any) -> str:
    """The resolved config as YAML text."""
    return yaml.safe_dump(to_dict(cfg), sort_keys=False)
