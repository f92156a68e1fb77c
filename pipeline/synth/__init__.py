"""The embedded synthetic world: a procedural street, ray-cast into exact KITTI layouts.

``render_world(out, preset, seed)`` writes ``object/``, ``depth_completion/`` and ``odometry/`` trees that the
KITTI readers of :mod:`pipeline.kitti` load unchanged; ``ensure_world`` renders them on first use. Modules:
``presets`` (sizes, sensor rig), ``trajectory`` (roads, ego poses), ``meshes`` / ``scene`` (the world),
``textures`` / ``shading`` (appearance), ``raycast`` / ``sensors`` (open3d ray casting, cameras, LiDAR),
``labels`` / ``detections`` (annotations, simulated 2D detections), ``render`` (frames), ``writers`` (trees),
``figure`` (the overview PNG).
"""

from pipeline.synth.presets import PRESETS, SynthPreset, get_preset, load_sensors
from pipeline.synth.writers import SynthResult, ensure_world, render_world

__all__ = ["PRESETS", "SynthPreset", "SynthResult", "ensure_world", "get_preset", "load_sensors", "render_world"]
