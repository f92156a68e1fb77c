"""The embedded synthetic world: a procedural street, ray-cast into exact KITTI layouts.

``render_world(out, preset, seed)`` writes ``object/``, ``depth_completion/`` and ``odometry/`` trees that the
KITTI readers of :mod:`pipeline.kitti` load unchanged; ``ensure_world`` renders them on first use. Modules:
``presets`` (sizes, sensor rig, folder names), ``trajectory`` (roads, ego poses), ``meshes`` / ``scene`` (the
world), ``textures`` / ``shading`` (appearance), ``raycast`` / ``sensors`` (open3d ray casting, cameras, LiDAR),
``labels`` / ``detections`` (annotations, simulated 2D detections), ``render`` (frames), ``writers`` (trees),
``figure`` (the overview PNG).

The indoor world (``--preset indoor``): ``indoor_scene`` (materials, rooms, the camera's walk),
``indoor_furniture`` and ``indoor_rooms`` (what a room holds), ``indoor_textures`` (tiles, albedo),
``indoor_render`` (RGB-D views with the NYUv2 camera) and ``indoor_writers`` (Ma's NYUv2 layout:
``render_indoor``, ``ensure_indoor``).

The names from ``writers`` are loaded on first use, so that importing a light module (``presets``,
``trajectory``) does not load open3d and the renderer.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

from pipeline.synth.presets import PRESETS, SynthPreset, embedded_root, get_preset, load_sensors

if TYPE_CHECKING:  # pragma: no cover
    from pipeline.synth.indoor_writers import ensure_indoor, render_indoor
    from pipeline.synth.writers import SynthResult, ensure_world, render_world

_LAZY = {"SynthResult": "pipeline.synth.writers", "ensure_world": "pipeline.synth.writers",
         "render_world": "pipeline.synth.writers", "ensure_indoor": "pipeline.synth.indoor_writers",
         "render_indoor": "pipeline.synth.indoor_writers"}

__all__ = ["PRESETS", "SynthPreset", "SynthResult", "embedded_root", "ensure_indoor", "ensure_world", "get_preset",
           "load_sensors", "render_indoor", "render_world"]


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        value = getattr(importlib.import_module(_LAZY[name]), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
