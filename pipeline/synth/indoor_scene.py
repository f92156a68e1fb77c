"""The indoor world's scene types: materials, lights, rooms, and a camera's walk through a room (pure numpy).

Room frame = world frame: x along the room's width, y along its length, z up, metres; the floor is z = 0 and
the room's inside is [0, W] x [0, L] x [0, H]. Triangles carry an :class:`IndoorMaterial` (values from 64 on,
apart from the street world's :class:`~pipeline.synth.meshes.Material`) and a colour multiplying its texture.
The rooms themselves are built in :mod:`pipeline.synth.indoor_rooms`, their furniture in
:mod:`pipeline.synth.indoor_furniture`.

Camera frame: x right, y down, z forward (the NYUv2 colour camera's image frame: row down, column right);
poses are ``T_world_cam`` (4, 4).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from enum import IntEnum

import numpy as np

from pipeline.synth.meshes import Mesh

ROOM_WORD = 21
"""Seed word of the indoor rooms (the street world's drives and sequences use 11 and 12)."""


class IndoorMaterial(IntEnum):
    """Indoor surface kinds (see :func:`pipeline.synth.indoor_textures.indoor_albedo`)."""

    PAINT = 64
    WALLPAPER = 65
    CEILING = 66
    CEILING_PANELS = 67
    PLANKS = 68
    FLOOR_TILES = 69
    CARPET = 70
    RUG = 71
    WOOD = 72
    FABRIC = 73
    STONE = 74
    METAL = 75
    LEAVES = 76
    BOOK = 77
    PAINTING = 78
    PLASTIC = 79
    SCREEN = 80
    LAMP = 81
    WINDOW = 82


EMISSIVE = (IndoorMaterial.LAMP, IndoorMaterial.WINDOW)
"""Materials that emit light: their colour is radiance; they are not lit."""


@dataclass(frozen=True)
class Light:
    """A point light: ``position_m`` (3,) in the room, ``intensity`` (3,) linear RGB [irradiance x m^2]."""

    position_m: np.ndarray
    intensity: np.ndarray


@dataclass(frozen=True)
class Room:
    """One room: its kind (``bedroom`` ...), inside ``size_m`` (W, L, H), triangles, lights, the ambient
    irradiance (3,) linear RGB, and ``footprints`` (K, 4) ``x0, y0, x1, y1`` [m] of what stands on its floor."""

    kind: str
    size_m: tuple[float, float, float]
    mesh: Mesh
    lights: tuple[Light, ...]
    ambient: np.ndarray
    footprints: np.ndarray = field(default_factory=lambda: np.zeros((0, 4)))

    def is_free(self, xy: np.ndarray, wall_m: float = 0.5, furniture_m: float = 0.3) -> bool:
        """True when a camera at floor point ``xy`` (2,) stands ``wall_m`` from the walls and ``furniture_m``
        from every footprint."""
        W, L, _ = self.size_m
        x, y = float(xy[0]), float(xy[1])
        if not (wall_m <= x <= W - wall_m and wall_m <= y <= L - wall_m):
            return False
        if len(self.footprints) == 0:
            return True
        f = self.footprints
        dx = np.maximum(np.maximum(f[:, 0] - x, x - f[:, 2]), 0)
        dy = np.maximum(np.maximum(f[:, 1] - y, y - f[:, 3]), 0)
        return bool((np.hypot(dx, dy) >= furniture_m).all())


def room_rng(seed: int, index: int, purpose: int = 0) -> np.random.Generator:
    """The random stream of room ``index`` (purpose 0: the room, 1: the camera walk, 2 + k: frame k's noise)."""
    return np.random.default_rng(np.random.SeedSequence([seed, ROOM_WORD, index, purpose]))


# ----------------------------------------------------------------------------------------- camera
def camera_pose(position_m, yaw: float, pitch: float, roll: float = 0.0) -> np.ndarray:
    """``T_world_cam`` (4, 4) of a camera at ``position_m`` (3,): heading ``yaw`` [rad] from +x towards +y,
    ``pitch`` [rad] up positive, ``roll`` [rad] about the optical axis (the image turns clockwise)."""
    cy, sy, cp, sp = np.cos(yaw), np.sin(yaw), np.cos(pitch), np.sin(pitch)
    fwd = np.array([cp * cy, cp * sy, sp])
    right = np.array([sy, -cy, 0.0])
    down = np.cross(fwd, right)
    cr, sr = np.cos(roll), np.sin(roll)
    right, down = cr * right + sr * down, -sr * right + cr * down
    T = np.eye(4)
    T[:3, :3] = np.column_stack([right, down, fwd])
    T[:3, 3] = position_m
    return T


def camera_walk(room: Room, rng: np.random.Generator, n_frames: int) -> np.ndarray:
    """Poses ``T_world_cam`` (n_frames, 4, 4) of a person's short walk with a hand-held camera.

    Eye height 1.2-1.7 m, looking into the room (towards a piece of furniture drawn by its floor area, or the
    room's middle, give or take 25 deg) and down by 5-30 deg; each frame steps 0.1-0.25 m, turns a few degrees and tilts a little. Every position stands
    clear of the walls and the furniture (:meth:`Room.is_free`); where a step would not, the walker stays for a
    frame and then walks another way. The walk starts rather near the room's edge (the farther from the middle, the
    likelier), so most views look across the room.
    """
    W, L, _ = room.size_m
    centre = np.array([W / 2, L / 2])
    grid = np.stack(np.meshgrid(np.arange(0.5, W - 0.49, 0.1), np.arange(0.5, L - 0.49, 0.1)), -1).reshape(-1, 2)
    free = [g for g in grid if room.is_free(g)]
    if not free:
        free = [centre]  # a room too full to walk in: stand in its middle
    far = np.array([np.hypot(*(g - centre)) for g in free]) ** 2 + 0.05  # rather from the room's edge, across it
    xy = np.array(free[int(rng.choice(len(free), p=far / far.sum()))], float)
    target = centre
    if len(room.footprints):  # look at the furniture: a piece drawn by its floor area
        f = room.footprints
        area = np.maximum((f[:, 2] - f[:, 0]) * (f[:, 3] - f[:, 1]), 1e-3)
        k = int(rng.choice(len(f), p=area / area.sum()))
        if np.hypot(*((f[k, :2] + f[k, 2:]) / 2 - xy)) > 0.8:
            target = (f[k, :2] + f[k, 2:]) / 2
    to = target - xy
    yaw = np.arctan2(to[1], to[0]) if np.hypot(*to) > 0.6 else rng.uniform(-np.pi, np.pi)
    yaw += np.radians(rng.uniform(-25, 25))
    heading = yaw + np.radians(rng.uniform(-70, 70))  # the walk may go sideways of the view
    height = rng.uniform(1.2, 1.7)
    pitch = -np.radians(rng.uniform(5, 30))
    roll = np.radians(rng.uniform(-3, 3))
    step = rng.uniform(0.1, 0.25)
    turn = np.radians(rng.uniform(-5, 5))
    poses = []
    for _ in range(n_frames):
        poses.append(camera_pose([xy[0], xy[1], height + rng.uniform(-0.01, 0.01)], yaw, pitch, roll))
        nxt = xy + step * np.array([np.cos(heading), np.sin(heading)])
        if room.is_free(nxt):
            xy = nxt
        else:  # blocked: stay this frame, walk another way after it
            heading += rng.uniform(0.5, 1.0) * np.pi
        yaw += turn + np.radians(rng.normal(0, 1.5))
        pitch = float(np.clip(pitch + np.radians(rng.normal(0, 1.5)), -np.radians(35), -np.radians(2)))
        roll = float(np.clip(roll + np.radians(rng.normal(0, 0.5)), -np.radians(4), np.radians(4)))
    return np.array(poses)
