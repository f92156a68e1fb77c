"""The procedural driving world laid along a road path: static street furniture and moving agents.

World frame: x east, y north, z up [m], road surface z = 0. The road follows a :class:`RoadPath` (the ego
lane's centre line); its cross-section (lateral offsets [m], left positive) is :class:`CrossSection`:
ego lane, a dashed centre line, the opposite lane, parking strips, kerbs (15 cm), sidewalks, lawns or
forecourts, then two rows of buildings (facades with windows, doors, shops, signs), trees, street lamps,
traffic signs, street furniture (bollards, bins, benches, bike stands), zebra crossings and lane arrows.
Agents (cars, vans, pedestrians, cyclists) are parked, walk or drive along the road; their meshes are built in
a local frame (x forward, y left, z up, origin at the bottom centre) whose bounding box becomes the KITTI
label box.

Everything is a function of the seed; the static mesh can be culled to the neighbourhood of some sensor
positions (:meth:`World.static_near`) without changing any ray within ``VIEW_RANGE_M``.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from functools import lru_cache
from typing import Optional

import numpy as np
from scipy.spatial import cKDTree

from pipeline.synth import meshes as M
from pipeline.synth.meshes import Material, Mesh
from pipeline.synth.textures import FACADE_STYLES
from pipeline.synth.trajectory import PATH_STEP_M, RoadPath

AGENT_INSTANCE_BASE = 1_000_000
"""Instance ids of agents are AGENT_INSTANCE_BASE + agent index; static objects use 0.., ground stuff -1."""

VIEW_RANGE_M = 150.0
"""Camera rays end here (the sky beyond); the LiDAR's own range is shorter."""

CULL_RADIUS_M = 260.0
"""Static objects farther than this from every sensor position of a work unit cannot affect a ray: camera
rays end at VIEW_RANGE_M and sun-shadow rays rise above the tallest roof within about 100 m."""


@dataclass(frozen=True)
class CrossSection:
    """Lateral layout of the street [m, left of the ego-lane centre line positive]."""

    right_kerb: float = -4.0
    left_kerb: float = 7.5
    centre_line: float = 1.75
    edge_lines: tuple[float, float] = (-1.85, 5.35)
    line_width: float = 0.12
    sidewalk: float = 3.0
    kerb_top: float = 0.15
    kerb_height: float = 0.15
    lawn: tuple[float, float] = (8.0, 23.0)
    opposite_lane: float = 3.5
    parking: tuple[float, float] = (-2.9, 6.4)
    bike: tuple[float, float] = (-1.35, 4.9)
    walk_right: tuple[float, float] = (-5.3, -6.3)
    walk_left: tuple[float, float] = (8.8, 9.8)

    @property
    def road_band(self) -> tuple[float, float]:
        return self.right_kerb, self.left_kerb

    @property
    def street_band(self) -> tuple[float, float]:
        """Road plus sidewalks: no building may stand here."""
        return self.right_kerb - self.sidewalk, self.left_kerb + self.sidewalk


XS = CrossSection()


# ----------------------------------------------------------------------------------------- road index
class RoadIndex:
    """Which points lie within a lateral band of the road, at any pass of the path."""

    def __init__(self, path: RoadPath):
        self.path = path
        self.tree = cKDTree(path.xy)
        self.fwd = np.stack([np.cos(path.heading), np.sin(path.heading)], axis=1)

    def in_band(self, pts: np.ndarray, lo: float, hi: float, exclude_s: Optional[tuple[float, float]] = None
                ) -> np.ndarray:
        """(M,) bool: the point's perpendicular foot on some path sample falls within [lo, hi] laterally.

        ``exclude_s`` ignores path samples whose arc length lies in that range (the piece's own stretch).
        """
        pts = np.asarray(pts, dtype=np.float64).reshape(-1, 2)
        r = max(abs(lo), abs(hi)) + PATH_STEP_M
        lists = self.tree.query_ball_point(pts, r)
        counts = np.array([len(x) for x in lists])
        out = np.zeros(len(pts), bool)
        if counts.sum() == 0:
            return out
        pi = np.repeat(np.arange(len(pts)), counts)
        si = np.concatenate([np.asarray(x, dtype=np.int64) for x in lists if len(x)])
        d = pts[pi] - self.path.xy[si]
        f = self.fwd[si]
        a = d[:, 0] * f[:, 0] + d[:, 1] * f[:, 1]
        b = -d[:, 0] * f[:, 1] + d[:, 1] * f[:, 0]
        hit = (np.abs(a) <= PATH_STEP_M * 0.55) & (b >= lo) & (b <= hi)
        if exclude_s is not None:
            s = self.path.s[si]
            hit &= ~((s >= exclude_s[0]) & (s <= exclude_s[1]))
        np.logical_or.at(out, pi, hit)
        return out


class Occupancy:
    """A coarse ground-plane occupancy grid (0.5 m cells) of placed footprints."""

    def __init__(self, cell: float = 0.5):
        self.cell = cell
        self.cells: set[tuple[int, int]] = set()

    def _cells(self, corners: np.ndarray) -> list[tuple[int, int]]:
        lo = np.floor(corners.min(axis=0) / self.cell).astype(int)
        hi = np.floor(corners.max(axis=0) / self.cell).astype(int)
        xs, ys = np.meshgrid(np.arange(lo[0], hi[0] + 1), np.arange(lo[1], hi[1] + 1), indexing="ij")
        c = (np.stack([xs.ravel(), ys.ravel()], 1) + 0.5) * self.cell
        inside = np.ones(len(c), bool)
        n = len(corners)
        for i in range(n):  # convex polygon, counter-clockwise or clockwise: same-side test
            p, q = corners[i], corners[(i + 1) % n]
            cross = (q[0] - p[0]) * (c[:, 1] - p[1]) - (q[1] - p[1]) * (c[:, 0] - p[0])
            inside &= cross * np.sign(_area(corners)) >= -1e-9
        return [tuple(x) for x in np.floor(c[inside] / self.cell).astype(int)]

    def free(self, corners: np.ndarray) -> bool:
        return not any(c in self.cells for c in self._cells(corners))

    def add(self, corners: np.ndarray) -> None:
        self.cells.update(self._cells(corners))


def _area(poly: np.ndarray) -> float:
    x, y = poly[:, 0], poly[:, 1]
    return 0.5 * float(np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y))


def _circle(c: np.ndarray, r: float, n: int = 8) -> np.ndarray:
    a = np.arange(n) * 2 * np.pi / n
    return c + r * np.stack([np.cos(a), np.sin(a)], 1)


# ----------------------------------------------------------------------------------------- agents
AGENT_KINDS = ("Car", "Van", "Pedestrian", "Cyclist")
CAR_COLOURS = np.array([[0.85, 0.85, 0.85], [0.6, 0.6, 0.62], [0.08, 0.08, 0.09], [0.55, 0.06, 0.05],
                        [0.08, 0.15, 0.45], [0.25, 0.26, 0.28], [0.75, 0.72, 0.62], [0.1, 0.3, 0.15],
                        [0.85, 0.55, 0.1], [0.4, 0.42, 0.5]])
CLOTH_COLOURS = np.array([[0.1, 0.1, 0.12], [0.2, 0.25, 0.45], [0.5, 0.1, 0.1], [0.7, 0.7, 0.7],
                          [0.35, 0.3, 0.2], [0.15, 0.35, 0.2], [0.8, 0.6, 0.2], [0.45, 0.45, 0.5]])
SKIN = np.array([[0.85, 0.66, 0.52], [0.62, 0.45, 0.33], [0.36, 0.24, 0.17], [0.92, 0.75, 0.62]])


@dataclass(frozen=True)
class Agent:
    """A road user. Its arc length at time t is ``s0 + speed * t``, or the ego's plus ``follow`` gap.

    ``follow`` is (gap [m], amplitude [m], period [s]): a lead (gap > 0) or trailing car in the ego lane.
    ``facing`` is +1 along the path, -1 against it.
    """

    index: int
    kind: str
    lateral: float
    s0: float
    speed: float
    facing: int
    look: int
    on_sidewalk: bool = False
    follow: Optional[tuple[float, float, float]] = None

    @property
    def instance(self) -> int:
        return AGENT_INSTANCE_BASE + self.index


@dataclass(frozen=True)
class AgentPose:
    """An agent at one instant: its world mesh and its box (local bounding box, padded) in the world."""

    agent: Agent
    mesh: Mesh
    R: np.ndarray  # (3, 3) local -> world rotation (about z)
    t: np.ndarray  # (3,) world position of the local origin
    box_center_local: np.ndarray  # (3,) bottom centre of the box in the local frame
    dims_lwh: np.ndarray  # (3,) length, width, height [m]

    @property
    def heading(self) -> float:
        return float(np.arctan2(self.R[1, 0], self.R[0, 0]))

    @property
    def bottom_center_world(self) -> np.ndarray:
        return self.R @ self.box_center_local + self.t

    def corners_world(self) -> np.ndarray:
        """(8, 3) world corners of the (padded) box."""
        c = self.box_center_local
        l, w, h = self.dims_lwh
        sx = np.array([1, 1, -1, -1, 1, 1, -1, -1]) * l / 2
        sy = np.array([1, -1, -1, 1, 1, -1, -1, 1]) * w / 2
        sz = np.array([0, 0, 0, 0, 1, 1, 1, 1]) * h
        local = np.stack([c[0] + sx, c[1] + sy, c[2] + sz], axis=1)
        return local @ self.R.T + self.t


BOX_PAD_M = 0.05
"""Label boxes are the agent mesh's bounding box grown by this at the sides and the top (so that returns
with range noise stay inside); the bottom stays where the agent stands."""


def _car_mesh(rng: np.random.Generator, van: bool) -> Mesh:
    if van:
        l, w, h = rng.uniform(4.6, 5.4), rng.uniform(1.85, 2.0), rng.uniform(1.9, 2.3)
    else:
        l, w, h = rng.uniform(3.6, 4.6), rng.uniform(1.6, 1.82), rng.uniform(1.38, 1.58)
    col = CAR_COLOURS[rng.integers(len(CAR_COLOURS))] * rng.uniform(0.9, 1.1)
    parts: list[Mesh] = []
    z_b, wheel_r = 0.25, 0.31 if not van else 0.34
    hl, hw = l / 2, w / 2
    if van:
        cab = 0.95
        parts.append(M.part(*M.box(-hl, -hw, z_b, hl - cab, hw, h), Material.CAR_PAINT, col))
        parts.append(M.part(*M.box(hl - cab, -hw, z_b, hl, hw, 1.0), Material.CAR_PAINT, col))
        wv, wf = M.prism(np.array([[hl - cab, -hw], [hl - 0.12, -hw], [hl - 0.12, hw], [hl - cab, hw]]),
                         np.array([[hl - cab, -hw + 0.05], [hl - cab + 0.25, -hw + 0.05],
                                   [hl - cab + 0.25, hw - 0.05], [hl - cab, hw - 0.05]]), 1.0, h - 0.05)
        parts.append(M.part(wv, wf[:-2], Material.CAR_GLASS))
        parts.append(M.part(wv, wf[-2:], Material.CAR_PAINT, col))
        parts.append(M.part(*M.box(-hl + 0.3, -hw - 0.005, 1.15, hl - cab - 0.2, hw + 0.005, h - 0.35),
                            Material.CAR_GLASS))
    else:
        z_top = z_b + 0.42 * (h - z_b) + 0.12
        parts.append(M.part(*M.box(-hl, -hw, z_b, hl, hw, z_top), Material.CAR_PAINT, col))
        f0, f1 = rng.uniform(0.22, 0.3), rng.uniform(0.02, 0.12)
        b0, b1 = rng.uniform(0.3, 0.38), rng.uniform(0.2, 0.28)
        cv, cf = M.prism(np.array([[-b0 * l, -0.48 * w], [f0 * l, -0.48 * w], [f0 * l, 0.48 * w], [-b0 * l, 0.48 * w]]),
                         np.array([[-b1 * l, -0.42 * w], [f1 * l, -0.42 * w], [f1 * l, 0.42 * w], [-b1 * l, 0.42 * w]]),
                         z_top, h)
        parts.append(M.part(cv, cf[:-2], Material.CAR_GLASS))
        parts.append(M.part(cv, cf[-2:], Material.CAR_PAINT, col))
    for sx in (-1, 1):  # bumpers, lights, plates
        x0, x1 = (hl, hl + 0.04) if sx > 0 else (-hl - 0.04, -hl)
        parts.append(M.part(*M.box(x0, -hw, z_b, x1, hw, z_b + 0.2), Material.PLASTIC))
        xa, xb = (hl, hl + 0.02) if sx > 0 else (-hl - 0.02, -hl)
        light = Material.LIGHT_FRONT if sx > 0 else Material.LIGHT_REAR
        zl = 0.62 if not van else 0.75
        for sy in (-1, 1):
            y0 = sy * (hw - 0.28)
            parts.append(M.part(*M.box(xa, min(y0, y0 + sy * 0.22), zl, xb, max(y0, y0 + sy * 0.22), zl + 0.12), light))
        xp0, xp1 = (hl + 0.04, hl + 0.05) if sx > 0 else (-hl - 0.05, -hl - 0.04)
        parts.append(M.part(*M.box(xp0, -0.26, z_b + 0.05, xp1, 0.26, z_b + 0.16), Material.PLATE))
    wv, wf = M.cylinder(wheel_r, -0.1, 0.1, sides=10, cap=True)
    wv = wv @ M.rot_x(np.pi / 2).T
    for sx in (-1, 1):
        for sy in (-1, 1):
            xw = sx * (hl - (0.8 if not van else 0.85))
            parts.append(M.part(wv + [xw, sy * (hw - 0.1), wheel_r], wf, Material.TYRE))
            rv, rf = M.cylinder(0.19, 0.0, 0.012, sides=8, cap=True)
            rv = rv @ M.rot_x(-sy * np.pi / 2).T
            parts.append(M.part(rv + [xw, sy * (hw + 0.0), wheel_r], rf, Material.RIM))
    return M.concat(parts)


@dataclass(frozen=True)
class _Walker:
    """A pedestrian's parts in the standing pose: limbs (with their hinge points), torso and head."""

    legs: tuple[tuple[Mesh, np.ndarray], ...]
    arms: tuple[tuple[Mesh, np.ndarray], ...]
    body: Mesh


@lru_cache(maxsize=4096)
def _walker(look: int) -> _Walker:
    rng = np.random.default_rng(look)
    H = rng.uniform(1.55, 1.92)
    s = H / 1.75
    shirt = CLOTH_COLOURS[rng.integers(len(CLOTH_COLOURS))]
    trousers = CLOTH_COLOURS[rng.integers(len(CLOTH_COLOURS))]
    skin = SKIN[rng.integers(len(SKIN))]
    hair = np.array([0.08, 0.06, 0.05]) if rng.random() < 0.7 else np.array([0.5, 0.4, 0.25])
    hip, shoulder = 0.52 * H, 0.81 * H
    legs, arms = [], []
    for side in (-1, 1):
        hinge = np.array([0.0, side * 0.1 * s, hip])
        v, f = M.box(-0.075 * s, -0.07 * s, -hip, 0.075 * s, 0.07 * s, 0.0)
        legs.append((M.part(v + hinge, f, Material.CLOTH, trousers), hinge))
        hinge = np.array([0.0, side * 0.25 * s, shoulder - 0.02])
        v, f = M.box(-0.05 * s, -0.05 * s, -0.33 * H, 0.05 * s, 0.05 * s, 0.0)
        arms.append((M.part(v + hinge, f, Material.CLOTH, shirt), hinge))
    hv, hf = M.icosphere(1)
    body = M.concat([
        M.part(*M.box(-0.12 * s, -0.2 * s, hip - 0.02, 0.12 * s, 0.2 * s, shoulder + 0.02), Material.CLOTH, shirt),
        M.part(hv * [0.1 * s, 0.085 * s, 0.115 * s] + [0.0, 0.0, H - 0.115 * s], hf, Material.SKIN, skin),
        M.part(hv * [0.105 * s, 0.09 * s, 0.07 * s] + [-0.015, 0.0, H - 0.065 * s], hf, Material.HAIR, hair),
    ])
    return _Walker(tuple(legs), tuple(arms), body)


def _pedestrian_mesh(look: int, phase: float) -> Mesh:
    """A pedestrian mid-stride: legs swing by 0.38 sin(phase) about the hips, arms the other way."""
    w = _walker(look)
    swing = 0.38 * np.sin(phase)
    parts = []
    for (leg, hinge), sg in zip(w.legs, (1, -1)):
        R = M.rot_y(sg * swing)
        parts.append(leg.transformed(R, hinge - R @ hinge))
    for (arm, hinge), sg in zip(w.arms, (1, -1)):
        R = M.rot_y(-sg * swing * 0.8)
        parts.append(arm.transformed(R, hinge - R @ hinge))
    return M.concat(parts + [w.body])


def _cyclist_mesh(rng: np.random.Generator) -> Mesh:
    frame = CAR_COLOURS[rng.integers(len(CAR_COLOURS))]
    shirt = CLOTH_COLOURS[rng.integers(len(CLOTH_COLOURS))]
    trousers = CLOTH_COLOURS[rng.integers(len(CLOTH_COLOURS))]
    skin = SKIN[rng.integers(len(SKIN))]
    r = 0.34
    parts = []
    wv, wf = M.cylinder(r, -0.02, 0.02, sides=12, cap=True)
    wv = wv @ M.rot_x(np.pi / 2).T
    for x in (-0.52, 0.52):
        parts.append(M.part(wv + [x, 0.0, r], wf, Material.TYRE))
    for (xa, za, xb, zb) in ((-0.52, r, 0.0, 0.45), (0.0, 0.45, 0.45, 0.85), (-0.1, 0.85, 0.45, 0.85),
                             (-0.52, r, -0.1, 0.85), (0.52, r, 0.45, 0.95)):
        L = np.hypot(xb - xa, zb - za)
        v, f = M.box(0.0, -0.02, -0.02, L, 0.02, 0.02)
        v = v @ M.rot_y(-np.arctan2(zb - za, xb - xa)).T + [xa, 0.0, za]
        parts.append(M.part(v, f, Material.BIKE, frame))
    parts.append(M.part(*M.box(0.4, -0.28, 0.93, 0.48, 0.28, 0.97), Material.BIKE, (0.1, 0.1, 0.1)))
    v, f = M.box(-0.12, -0.18, 0.0, 0.12, 0.18, 0.6)
    v = v @ M.rot_y(0.55).T + [-0.12, 0.0, 0.95]
    parts.append(M.part(v, f, Material.CLOTH, shirt))
    for side in (-1, 1):
        v, f = M.box(-0.06, -0.06, -0.8, 0.06, 0.06, 0.0)
        v = v @ M.rot_y(side * 0.35).T + [-0.05, side * 0.12, 0.98]
        parts.append(M.part(v, f, Material.CLOTH, trousers))
        v, f = M.box(-0.04, -0.04, -0.55, 0.04, 0.04, 0.0)
        v = v @ M.rot_y(1.1).T + [0.22, side * 0.2, 1.42]
        parts.append(M.part(v, f, Material.CLOTH, shirt))
    hv, hf = M.icosphere(1)
    parts.append(M.part(hv * [0.11, 0.09, 0.12] + [0.22, 0.0, 1.6], hf, Material.SKIN, skin))
    parts.append(M.part(hv * [0.14, 0.12, 0.08] + [0.2, 0.0, 1.68], hf, Material.PLASTIC, frame))
    return M.concat(parts)


@lru_cache(maxsize=4096)
def _rigid_agent_mesh(kind: str, look: int) -> Mesh:
    rng = np.random.default_rng(look)
    if kind == "Cyclist":
        return _cyclist_mesh(rng)
    return _car_mesh(rng, van=kind == "Van")


WALK_POSES = 16  # a stride is drawn in this many poses


@lru_cache(maxsize=8192)
def _walker_mesh(look: int, pose: int) -> Mesh:
    return _pedestrian_mesh(look, 2 * np.pi * pose / WALK_POSES)


def agent_local_mesh(agent: Agent, travelled_m: float) -> Mesh:
    """The agent's mesh in its local frame; pedestrians swing their legs with the distance walked (a stride
    of 1.5 m, drawn in ``WALK_POSES`` poses)."""
    if agent.kind == "Pedestrian":
        pose = int(np.floor(travelled_m / 1.5 * WALK_POSES)) % WALK_POSES if agent.speed != 0 else 0
        return _walker_mesh(agent.look, pose)
    return _rigid_agent_mesh(agent.kind, agent.look)


# ----------------------------------------------------------------------------------------- world
@dataclass
class World:
    """A street world: static mesh (with per-object culling data), agents, sun, the ego's track."""

    path: RoadPath
    static: Mesh
    tri_object: np.ndarray  # (T,) object index of each static triangle, -1 = always kept
    obj_center: np.ndarray  # (O, 2)
    obj_radius: np.ndarray  # (O,)
    agents: list[Agent]
    ego_times: np.ndarray
    ego_s: np.ndarray
    sun: np.ndarray  # (3,) unit vector towards the sun
    sidewalk_ok: np.ndarray  # (2, N) bool per path sample: right / left sidewalk present
    seed_words: tuple[int, ...] = field(default=())
    _still: dict = field(default_factory=dict, repr=False, compare=False)  # poses of agents that never move

    def static_near(self, xy: np.ndarray, radius: float = CULL_RADIUS_M) -> Mesh:
        """Static triangles of the objects within ``radius`` of any of the points ``xy`` (K, 2)."""
        xy = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
        tree = cKDTree(xy)
        d, _ = tree.query(self.obj_center)
        keep_obj = d <= radius + self.obj_radius
        keep = (self.tri_object < 0) | keep_obj[np.maximum(self.tri_object, 0)]
        return self.static.select(np.nonzero(keep)[0])

    def agent_s(self, agent: Agent, t: float) -> float:
        if agent.follow is not None:
            gap, amp, period = agent.follow
            s_ego = float(np.interp(t, self.ego_times, self.ego_s))
            return s_ego + gap + amp * np.sin(2 * np.pi * t / period + agent.look % 7)
        return agent.s0 + agent.speed * t

    def agents_at(self, t: float, center_xy: np.ndarray, radius: float) -> list[AgentPose]:
        """Agents present at time ``t`` [s] within ``radius`` of ``center_xy``, posed in the world (the pose of
        an agent that never moves is computed once)."""
        out = []
        c = np.asarray(center_xy, dtype=np.float64)
        for a in self.agents:
            s = self.agent_s(a, t)
            if s < 0 or s > self.path.length:
                continue
            pose = self._still.get(a.index)  # only agents that never move are kept
            if pose is None:
                p, h = self.path.offset(np.array([s]), np.array([a.lateral]))
                if np.linalg.norm(p[0] - c) > radius:
                    continue
                pose = self._pose(a, s, p, h)
                if a.speed == 0 and a.follow is None:
                    self._still[a.index] = pose
            elif np.linalg.norm(pose.t[:2] - c) > radius:
                continue
            out.append(pose)
        return out

    def _pose(self, a: Agent, s: float, p: np.ndarray, h: np.ndarray) -> AgentPose:
        """Agent ``a`` at arc length ``s``, at the offset point p (1, 2) with path heading h (1,)."""
        heading = float(h[0]) + (0.0 if a.facing > 0 else np.pi)
        z0 = 0.0
        if a.on_sidewalk:
            side = 0 if a.lateral < 0 else 1
            k = min(int(round(s / PATH_STEP_M)), self.sidewalk_ok.shape[1] - 1)
            z0 = XS.kerb_top if self.sidewalk_ok[side, k] else 0.0
        local = agent_local_mesh(a, abs(s - a.s0))
        lo, hi = local.bounds()
        lo = lo - [BOX_PAD_M, BOX_PAD_M, 0.0]
        hi = hi + BOX_PAD_M
        R = M.rot_z(heading)
        tw = np.array([p[0, 0], p[0, 1], z0])
        mesh = local.transformed(R, tw).with_instance(a.instance)
        return AgentPose(a, mesh, R, tw, np.array([(lo[0] + hi[0]) / 2, (lo[1] + hi[1]) / 2, lo[2]]), hi - lo)


def _rng(words: tuple[int, ...], *more: int) -> np.random.Generator:
    return np.random.default_rng(np.random.SeedSequence(list(words) + list(more)))


class _Builder:
    """Collects static objects (meshes with a culling centre and radius)."""

    def __init__(self) -> None:
        self.meshes: list[Mesh] = []
        self.objects: list = []  # per mesh: an object index, -1 (always kept), or (T,) indices
        self.centers: list[np.ndarray] = []
        self.radii: list[float] = []
        self.next_instance = 0

    def add(self, mesh: Mesh, always: bool = False) -> None:
        if not len(mesh):
            return
        if always:
            self.meshes.append(mesh)
            self.objects.append(-1)
            return
        lo, hi = mesh.bounds()
        self.meshes.append(mesh)
        self.objects.append(len(self.centers))
        self.centers.append((lo[:2] + hi[:2]) / 2)
        self.radii.append(float(np.linalg.norm(hi[:2] - lo[:2]) / 2))

    def add_pieces(self, mesh: Mesh, piece: np.ndarray) -> None:
        """Add ``mesh`` whose triangles belong to culling pieces ``piece`` (T,) (any integer labels)."""
        if not len(mesh):
            return
        labels, inv = np.unique(piece, return_inverse=True)
        c = mesh.vertices[mesh.triangles].mean(axis=1)[:, :2]
        centers = np.zeros((len(labels), 2))
        np.add.at(centers, inv, c)
        centers /= np.bincount(inv, minlength=len(labels))[:, None]
        far = np.linalg.norm(mesh.vertices[mesh.triangles][:, :, :2] - centers[inv][:, None, :], axis=2).max(axis=1)
        radii = np.zeros(len(labels))
        np.maximum.at(radii, inv, far)
        base = len(self.centers)
        self.meshes.append(mesh)
        self.objects.append(base + inv)
        self.centers += list(centers)
        self.radii += list(radii)

    def instance(self) -> int:
        self.next_instance += 1
        return self.next_instance - 1


def _band_strip(path: RoadPath, lat_a: float, lat_b: float, z_a: float, z_b: float, step: int
                ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Quads between the offset lines ``lat_a`` (height ``z_a``) and ``lat_b`` (``z_b``) along the whole path.

    Returns vertices (2N, 3), triangles (2(N-1), 3), the piece of every triangle (``step`` samples a piece)
    and the (N, 2) ground points of both lines (for band tests).
    """
    n = len(path.s)
    a, _ = path.offset(path.s, np.full(n, lat_a))
    b, _ = path.offset(path.s, np.full(n, lat_b))
    V, F = M.quad_strip(np.column_stack([a, np.full(n, z_a)]), np.column_stack([b, np.full(n, z_b)]))
    piece = np.tile(np.arange(n - 1) // step, 2)
    return V, F, piece, np.vstack([a, b])


def _pieces_clear(index: RoadIndex, pts: np.ndarray, n: int, step: int, lo: float, hi: float,
                  exclude_own_m: Optional[float] = None, path: Optional[RoadPath] = None) -> np.ndarray:
    """(pieces,) bool: no point of the piece (both lines, samples of the piece) lies in band [lo, hi]."""
    n_pieces = (n - 2) // step + 1
    if exclude_own_m is None:
        bad_pt = index.in_band(pts, lo, hi)
    else:  # each point against the path away from its own stretch (in blocks of 100 m)
        bad_pt = np.zeros(len(pts), bool)
        for k in range(0, n, 200):
            sel = np.r_[k:min(k + 200, n)]
            sel = np.concatenate([sel, n + sel])
            rng_s = (path.s[k] - exclude_own_m, path.s[min(k + 199, n - 1)] + exclude_own_m)
            bad_pt[sel] = index.in_band(pts[sel], lo, hi, exclude_s=rng_s)
    bs = bad_pt[:n] | bad_pt[n:]
    bad = np.zeros(n_pieces, bool)
    i = np.arange(n)
    np.logical_or.at(bad, np.minimum(i // step, n_pieces - 1), bs)  # samples of a piece: p*step .. (p+1)*step
    edge = (i % step == 0) & (i > 0)
    np.logical_or.at(bad, i[edge] // step - 1, bs[edge])
    return ~bad


def _add_ground_and_slabs(b: _Builder, path: RoadPath, index: RoadIndex, rng: np.random.Generator) -> np.ndarray:
    lo, hi = path.xy.min(axis=0) - 500, path.xy.max(axis=0) + 500
    gv = np.array([[lo[0], lo[1], 0.0], [hi[0], lo[1], 0.0], [hi[0], hi[1], 0.0], [lo[0], hi[1], 0.0]])
    b.add(M.part(gv, np.array([[0, 1, 2], [0, 2, 3]]), Material.ASPHALT), always=True)
    n = len(path.s)
    step = 4  # pieces of 2 m
    ok = np.zeros((2, n), bool)
    kerbs = (XS.right_kerb, XS.left_kerb)
    road_lo, road_hi = XS.right_kerb + 0.05, XS.left_kerb - 0.05
    for side, sign in ((0, -1.0), (1, 1.0)):
        kerb = kerbs[side]
        lat_k, lat_sw = kerb + sign * 0.15, kerb + sign * XS.sidewalk
        lat_l1, lat_l2 = kerb + sign * XS.lawn[0], kerb + sign * XS.lawn[1]
        paving_style = int(rng.integers(2))
        # kerb stone, kerb face and sidewalk form one unit per piece
        Vk, Fk, pk, ptk = _band_strip(path, kerb, lat_k, XS.kerb_top, XS.kerb_top, step)
        Vf, Ff, pf, _ = _band_strip(path, kerb, kerb, 0.0, XS.kerb_height, step)
        Vs, Fs, ps, pts = _band_strip(path, lat_k, lat_sw, XS.kerb_top, XS.kerb_top, step)
        clear = _pieces_clear(index, np.vstack([ptk[:n], pts[n:]]), n, step, road_lo, road_hi)
        for V, F, pc, mat, par in ((Vk, Fk, pk, Material.KERB, 0), (Vf, Ff, pf, Material.KERB, 0),
                                   (Vs, Fs, ps, Material.SIDEWALK, paving_style)):
            keep = clear[pc]
            b.add_pieces(M.part(V, F[keep], mat, param=par), side * 10 ** 7 + pc[keep])
        good = np.repeat(clear, step)[: n - 1]
        ok[side, :-1] |= good
        ok[side, 1:] |= good
        # forecourts: grass, dry grass or paving in 40 m stretches
        kinds = rng.integers(3, size=int(path.length // 40) + 2)
        for band, (la, lb) in enumerate(((lat_sw, lat_l1), (lat_l1, lat_l2))):
            V, F, pc, pts = _band_strip(path, la, lb, XS.kerb_top, XS.kerb_top, step)
            clear = _pieces_clear(index, pts, n, step, XS.right_kerb - 0.2, XS.left_kerb + 0.2)
            kind = kinds[(path.s[np.minimum(pc * step, n - 1)] // 40).astype(int)]
            for k, mat, col, par in ((0, Material.SIDEWALK, (0.95, 0.92, 0.9), 1 - paving_style),
                                     (1, Material.GRASS, (1.0, 1.0, 1.0), 0), (2, Material.GRASS, (1.1, 1.0, 0.8), 0)):
                keep = clear[pc] & (kind == k)
                b.add_pieces(M.part(V, F[keep], mat, col, param=par), (side * 10 + band + 1) * 10 ** 7 + pc[keep])
    return ok


def _add_markings(b: _Builder, path: RoadPath, index: RoadIndex) -> None:
    n = len(path.s)
    hw = XS.line_width / 2
    z = 0.004
    road = (XS.right_kerb, XS.left_kerb)
    # dashed centre line: 3 m dashes, 6 m gaps
    step = int(9.0 / PATH_STEP_M)
    V, F, pc, pts = _band_strip(path, XS.centre_line - hw, XS.centre_line + hw, z, z, step)
    dash = (np.tile(np.arange(n - 1), 2) % step) < int(3.0 / PATH_STEP_M)
    clear = _pieces_clear(index, pts, n, step, *road, exclude_own_m=25.0, path=path)
    keep = dash & clear[pc]
    b.add_pieces(M.part(V, F[keep], Material.PAINT), 5 * 10 ** 7 + pc[keep])
    for j, lat in enumerate(XS.edge_lines):  # solid lines along the parking strips, in 4 m pieces
        step = 8
        V, F, pc, pts = _band_strip(path, lat - 0.05, lat + 0.05, z, z, step)
        clear = _pieces_clear(index, pts, n, step, *road, exclude_own_m=25.0, path=path)
        keep = clear[pc]
        b.add_pieces(M.part(V, F[keep], Material.PAINT), (6 + j) * 10 ** 7 + pc[keep])


def _flat_quad(path: RoadPath, s0: float, s1: float, lat0: float, lat1: float, z: float) -> tuple[np.ndarray, np.ndarray]:
    """A quad lying on the road between arc lengths s0..s1 and laterals lat0..lat1 (straight approximation)."""
    a, _ = path.offset(np.array([s0, s1, s1, s0]), np.array([lat0, lat0, lat1, lat1]))
    return np.column_stack([a, np.full(4, z)]), np.array([[0, 1, 2], [0, 2, 3]])


def _add_crossings_and_arrows(b: _Builder, path: RoadPath, index: RoadIndex, rng: np.random.Generator) -> None:
    """Zebra crossings (0.5 m stripes across the road) now and then, and straight-ahead arrows in the lanes."""
    kappa = np.abs(np.gradient(path.heading, PATH_STEP_M))
    z = 0.005
    s = rng.uniform(30, 120)
    while s < path.length - 10:
        k = int(s / PATH_STEP_M)
        lo_i, hi_i = max(k - 20, 0), min(k + 20, len(kappa) - 1)
        if kappa[lo_i:hi_i].max() < 0.005:  # on a straight stretch
            parts = []
            lat = XS.right_kerb + 0.4
            while lat < XS.left_kerb - 0.6:
                V, F = _flat_quad(path, s, s + 3.0, lat, lat + 0.5, z)
                parts.append(M.part(V, F, Material.PAINT))
                lat += 1.0
            probe = np.vstack([m.vertices[:, :2] for m in parts])
            if not index.in_band(probe, XS.right_kerb, XS.left_kerb, exclude_s=(s - 25, s + 28)).any():
                b.add(M.concat(parts))
            s += rng.uniform(90, 220)
        else:
            s += 10.0
    s = rng.uniform(10, 40)
    while s < path.length - 10:  # arrows: a shaft and a head, in the ego lane and the opposite one
        k = int(s / PATH_STEP_M)
        if kappa[max(k - 12, 0):min(k + 12, len(kappa) - 1)].max() < 0.005:
            for lane, sign in ((0.0, 1.0), (XS.opposite_lane, -1.0)):
                a0, a1 = (s, s + 3.0) if sign > 0 else (s + 5.0, s + 2.0)
                V1, F1 = _flat_quad(path, min(a0, a1), max(a0, a1), lane - 0.08, lane + 0.08, z)
                tip = a1 + sign * 2.0
                head, _ = path.offset(np.array([a1, a1, tip]), np.array([lane - 0.45, lane + 0.45, lane]))
                V2 = np.column_stack([head, np.full(3, z)])
                arrow = M.concat([M.part(V1, F1, Material.PAINT), M.part(V2, np.array([[0, 1, 2]]), Material.PAINT)])
                if not index.in_band(arrow.vertices[:, :2], XS.right_kerb, XS.left_kerb,
                                     exclude_s=(s - 25, s + 30)).any():
                    b.add(arrow)
        s += rng.uniform(40, 90)


def _furniture(kind: int, rng: np.random.Generator) -> Mesh:
    """Street furniture in a local frame (x along the kerb, z up): 0 bollard, 1 bin, 2 bench, 3 bike stand."""
    if kind == 0:
        v, f = M.cylinder(0.09, 0.0, 0.9, sides=8)
        band_v, band_f = M.cylinder(0.095, 0.7, 0.78, sides=8, cap=False)
        return M.concat([M.part(v, f, Material.METAL, (0.35, 0.35, 0.38)),
                         M.part(band_v, band_f, Material.SIGN, (0.95, 0.95, 0.95))])
    if kind == 1:
        col = [(0.15, 0.35, 0.15), (0.3, 0.3, 0.32), (0.1, 0.2, 0.5), (0.6, 0.45, 0.1)][rng.integers(4)]
        return M.concat([M.part(*M.box(-0.3, -0.3, 0.0, 0.3, 0.3, 0.95), Material.BIKE, col),
                         M.part(*M.box(-0.32, -0.34, 0.95, 0.32, 0.32, 1.02), Material.PLASTIC),
                         M.part(*M.box(-0.2, -0.31, 0.55, 0.2, -0.3, 0.7), Material.SIGN, (0.9, 0.9, 0.9))])
    if kind == 2:
        parts = [M.part(*M.box(-0.9, -0.25, 0.42, 0.9, 0.2, 0.47), Material.BIKE, (0.45, 0.3, 0.18)),
                 M.part(*M.box(-0.9, 0.18, 0.5, 0.9, 0.22, 0.85), Material.BIKE, (0.45, 0.3, 0.18))]
        for x in (-0.75, 0.75):
            parts.append(M.part(*M.box(x - 0.04, -0.22, 0.0, x + 0.04, 0.2, 0.42), Material.METAL))
        return M.concat(parts)
    bike = _rigid_agent_mesh("Cyclist", int(rng.integers(2 ** 31)))
    frame = bike.select(np.flatnonzero(np.isin(bike.material, [Material.TYRE, Material.BIKE])))
    hoop_v, hoop_f = M.box(-0.3, -0.03, 0.0, 0.3, 0.03, 0.75)
    return M.concat([frame.transformed(M.rot_z(np.pi / 2), [0.0, 0.0, 0.0]), M.part(hoop_v, hoop_f, Material.METAL)])


def _add_furniture(b: _Builder, path: RoadPath, index: RoadIndex, occ: Occupancy, rng: np.random.Generator) -> None:
    for sign, kerb in ((-1.0, XS.right_kerb), (1.0, XS.left_kerb)):
        s = rng.uniform(0, 8)
        while s < path.length:
            kind = int(rng.choice(4, p=[0.35, 0.3, 0.15, 0.2]))
            lat = kerb + sign * (0.45 if kind == 0 else rng.uniform(2.4, 2.7))
            n = int(rng.integers(3, 7)) if kind in (0, 3) else 1  # bollards and bikes come in rows
            for j in range(n):
                sj = s + j * (1.6 if kind == 0 else 0.8)
                p, h = path.offset(np.array([sj]), np.array([lat]))
                foot = _circle(p[0], 0.5)
                if index.in_band(foot, XS.right_kerb - 0.1, XS.left_kerb + 0.1).any() or not occ.free(foot):
                    continue
                occ.add(foot)
                inst = b.instance()
                mesh = _furniture(kind, rng).with_instance(inst)
                b.add(mesh.transformed(M.rot_z(h[0] + (0.0 if sign < 0 else np.pi)), [p[0, 0], p[0, 1], XS.kerb_top]))
            s += rng.uniform(6, 18) + n * 1.5


BUILDING_TINTS = np.array([[0.8, 0.75, 0.68], [0.7, 0.45, 0.35], [0.9, 0.88, 0.8], [0.6, 0.62, 0.65],
                           [0.85, 0.7, 0.5], [0.55, 0.5, 0.45], [0.75, 0.8, 0.85], [0.9, 0.8, 0.7],
                           [0.65, 0.3, 0.25], [0.8, 0.82, 0.75]])


def _building(b: _Builder, corners: np.ndarray, height: float, style: int, tint: np.ndarray) -> None:
    inst = b.instance()
    parts = []
    for k in range(4):
        p, q = corners[k], corners[(k + 1) % 4]
        V = np.array([[p[0], p[1], 0.0], [q[0], q[1], 0.0], [q[0], q[1], height], [p[0], p[1], height]])
        e = (q - p) / np.linalg.norm(q - p)
        frames = (np.tile([p[0], p[1], 0.0], (2, 1)), np.tile([e[0], e[1], 0.0], (2, 1)),
                  np.tile([0.0, 0.0, 1.0], (2, 1)))
        parts.append(M.part(V, np.array([[0, 1, 2], [0, 2, 3]]), Material.FACADE, tint, inst, style, frames=frames))
    roof = np.column_stack([corners, np.full(4, height)])
    parts.append(M.part(roof, np.array([[0, 1, 2], [0, 2, 3]]), Material.ROOF, instance=inst))
    b.add(M.concat(parts))


def _lot_corners(path: RoadPath, s_mid: float, width: float, near: float, far: float) -> np.ndarray:
    """(4, 2) corners [m], counter-clockwise, of a building lot ``width`` long along the road centred at arc length
    ``s_mid``, between the lateral offsets ``near`` and ``far`` (left of the road's direction positive)."""
    p, h = path.at(np.array([s_mid]))
    f = np.array([np.cos(h[0]), np.sin(h[0])])
    left = np.array([-f[1], f[0]])
    c = p[0]
    corners = np.array([c - f * width / 2 + left * near, c + f * width / 2 + left * near,
                        c + f * width / 2 + left * far, c - f * width / 2 + left * far])
    return corners[::-1] if _area(corners) < 0 else corners


def _lot_is_free(corners: np.ndarray, index: RoadIndex, occ: Occupancy) -> bool:
    """True when no point of the lot's outline lies in the street band and the lot overlaps nothing placed."""
    edges = np.vstack([corners[k] + (corners[(k + 1) % 4] - corners[k]) * t
                       for k in range(4) for t in np.linspace(0, 1, 8, endpoint=False)])
    return not index.in_band(edges, *XS.street_band).any() and occ.free(corners)


def _place_building(b: _Builder, corners: np.ndarray, floors_n: tuple[int, int], rng: np.random.Generator) -> float:
    """A building of a random facade style, floor count in ``floors_n`` and tint on the lot; returns its height [m].
    Draws from ``rng`` in this order: style, floors, tint."""
    style = int(rng.integers(len(FACADE_STYLES)))
    st = FACADE_STYLES[style]
    height = st.ground_m + int(rng.integers(*floors_n)) * st.floor_m
    tint = BUILDING_TINTS[rng.integers(len(BUILDING_TINTS))] * rng.uniform(0.85, 1.1)
    _building(b, corners, height, style, tint)
    return height


BUILDING_ROWS = (  # (distance of the front behind the sidewalk [m], depth [m], floors above the ground floor)
    ((0.3, 3.5), (8.0, 16.0), (1, 7)),
    ((22.0, 28.0), (10.0, 20.0), (2, 10)),
)
"""Streets are lined with a row of buildings, with more rows behind (a skyline rather than an empty plain)."""


def _add_buildings(b: _Builder, path: RoadPath, index: RoadIndex, occ: Occupancy, rng: np.random.Generator) -> None:
    for (setback_m, depth_m, floors_n), (sign, kerb) in ((r, k) for r in BUILDING_ROWS
                                                         for k in ((-1.0, XS.right_kerb), (1.0, XS.left_kerb))):
        s = rng.uniform(0, 10)
        while s < path.length:
            width = rng.uniform(8, 26)
            if rng.random() < 0.35:
                s += rng.uniform(2, 12)
            setback = rng.uniform(*setback_m)
            depth = rng.uniform(*depth_m)
            near = kerb + sign * (XS.sidewalk + setback)
            corners = _lot_corners(path, s + width / 2, width, near, near + sign * depth)
            if not _lot_is_free(corners, index, occ):
                s += 2.0
                continue
            occ.add(corners)
            _place_building(b, corners, floors_n, rng)
            s += width


def _tree(b: _Builder, c: np.ndarray, z0: float, rng: np.random.Generator) -> float:
    inst = b.instance()
    trunk_h = rng.uniform(2.6, 3.6)
    r_t = rng.uniform(0.12, 0.2)
    crown_r = rng.uniform(1.4, 2.2)
    tv, tf = M.cylinder(r_t, 0.0, trunk_h + crown_r, sides=6, cap=False, radius_top=r_t * 0.6)
    parts = [M.part(tv + [c[0], c[1], z0], tf, Material.BARK, instance=inst)]
    sv, sf = M.icosphere(1)
    tint = np.array([1.0, 1.0, 1.0]) * rng.uniform(0.8, 1.15) + [rng.uniform(-0.1, 0.15), 0, 0]
    for _ in range(int(rng.integers(3, 6))):
        rr = crown_r * rng.uniform(0.55, 0.8)
        off = rng.normal(0, crown_r * 0.3, 3)
        off[2] = abs(off[2]) * 0.6
        jitter = 1 + rng.uniform(-0.15, 0.15, (len(sv), 1))
        v = sv * jitter * [rr, rr, rr * rng.uniform(0.8, 1.1)] + [c[0] + off[0], c[1] + off[1],
                                                                  z0 + trunk_h + crown_r * 0.9 + off[2]]
        parts.append(M.part(v, sf, Material.FOLIAGE, tint, inst))
    b.add(M.concat(parts))
    return crown_r


def _add_trees_and_poles(b: _Builder, path: RoadPath, index: RoadIndex, occ: Occupancy,
                         rng: np.random.Generator) -> None:
    for sign, kerb in ((-1.0, XS.right_kerb), (1.0, XS.left_kerb)):
        lat_tree = kerb + sign * 0.85
        s = rng.uniform(0, 10)
        avenue = rng.random() < 0.7
        while s < path.length and avenue:  # street trees on the sidewalk
            p, _ = path.offset(np.array([s]), np.array([lat_tree]))
            if not index.in_band(_circle(p[0], 0.5), XS.right_kerb - 0.3, XS.left_kerb + 0.3).any() \
                    and occ.free(_circle(p[0], 0.5)):
                occ.add(_circle(p[0], 0.5))
                _tree(b, p[0], XS.kerb_top, rng)
            s += rng.uniform(7, 16)
        s = rng.uniform(0, 20)
        while s < path.length:  # trees in lawns and forecourts
            lat = kerb + sign * rng.uniform(XS.sidewalk + 2.0, XS.lawn[1] - 2.0)
            p, _ = path.offset(np.array([s]), np.array([lat]))
            foot = _circle(p[0], 2.3)
            if not index.in_band(foot, *XS.street_band).any() and occ.free(foot):
                occ.add(foot)
                _tree(b, p[0], XS.kerb_top, rng)
            s += rng.uniform(6, 25)
        s = rng.uniform(0, 15)
        lat_pole = kerb + sign * 0.45
        while s < path.length:  # street lamps
            p, h = path.offset(np.array([s]), np.array([lat_pole]))
            if not index.in_band(_circle(p[0], 0.3), XS.right_kerb - 0.2, XS.left_kerb + 0.2).any() \
                    and occ.free(_circle(p[0], 0.3)):
                occ.add(_circle(p[0], 0.3))
                inst = b.instance()
                H = rng.uniform(6.5, 8.0)
                pv, pf = M.cylinder(0.09, 0.0, H, sides=8, cap=True, radius_top=0.06)
                R = M.rot_z(h[0] + (np.pi / 2 if sign < 0 else -np.pi / 2))
                arm = M.box(0.0, -0.04, H - 0.1, 1.8, 0.04, H - 0.02)
                head = M.box(1.5, -0.15, H - 0.25, 2.1, 0.15, H - 0.08)
                lamp = M.concat([M.part(pv, pf, Material.METAL, instance=inst),
                                 M.part(*arm, Material.METAL, instance=inst),
                                 M.part(*head, Material.LAMP, instance=inst)])
                b.add(lamp.transformed(R, [p[0, 0], p[0, 1], XS.kerb_top]))
            s += rng.uniform(24, 36)
        s = rng.uniform(5, 40)
        while s < path.length:  # traffic signs facing the traffic of that side
            p, h = path.offset(np.array([s]), np.array([kerb + sign * 0.35]))
            if occ.free(_circle(p[0], 0.2)) and not index.in_band(_circle(p[0], 0.2), XS.right_kerb - 0.1,
                                                                   XS.left_kerb + 0.1).any():
                occ.add(_circle(p[0], 0.2))
                inst = b.instance()
                pv, pf = M.cylinder(0.035, 0.0, 2.3, sides=6)
                colour = [(0.75, 0.05, 0.05), (0.05, 0.2, 0.6), (0.9, 0.9, 0.9), (0.9, 0.7, 0.05)][rng.integers(4)]
                plate = M.box(-0.03, -0.32, 2.0, 0.0, 0.32, 2.64)
                rim = M.box(-0.02, -0.34, 1.98, 0.01, 0.34, 2.66)
                sign_mesh = M.concat([M.part(pv, pf, Material.METAL, instance=inst),
                                      M.part(*rim, Material.SIGN, (0.9, 0.9, 0.9), inst),
                                      M.part(*plate, Material.SIGN, colour, inst, param=1)])
                facing = h[0] + (np.pi if sign < 0 else 0.0)
                b.add(sign_mesh.transformed(M.rot_z(facing), [p[0, 0], p[0, 1], XS.kerb_top]))
            s += rng.uniform(30, 90)


def _add_agents(path: RoadPath, rng: np.random.Generator, duration_s: float, ego_s_range: tuple[float, float]
                ) -> list[Agent]:
    agents: list[Agent] = []
    kappa = np.abs(np.gradient(np.unwrap(path.heading), PATH_STEP_M))
    curvy = np.convolve(kappa > 0.01, np.ones(61), mode="same") > 0  # within 15 m of a bend

    def add(kind: str, lateral: float, s0: float, speed: float, facing: int, **kw) -> None:
        agents.append(Agent(len(agents), kind, lateral, s0, speed, facing, int(rng.integers(2 ** 31)), **kw))

    for lat, facing in ((XS.parking[0], 1), (XS.parking[1], -1)):  # parked cars and vans
        density = rng.uniform(0.2, 0.9)
        s = rng.uniform(0, 6)
        while s < path.length:
            kind = "Van" if rng.random() < 0.12 else "Car"
            length = 5.4 if kind == "Van" else 4.6
            k = int(s / PATH_STEP_M)
            if rng.random() < density and not curvy[min(k, len(curvy) - 1)]:
                add(kind, lat + rng.normal(0, 0.08), s + length / 2, 0.0, facing if rng.random() < 0.9 else -facing)
                s += length + rng.uniform(0.6, 2.5)
            else:
                s += rng.uniform(3, 12)
    span = path.length
    s = rng.uniform(0, 40)
    while s < span + 12 * duration_s:  # oncoming traffic
        v = rng.uniform(7, 12)
        add("Van" if rng.random() < 0.15 else "Car", XS.opposite_lane + rng.normal(0, 0.1), s, -v, -1)
        s += rng.uniform(25, 90)
    if rng.random() < 0.6:  # a lead car in the ego lane
        add("Van" if rng.random() < 0.2 else "Car", rng.normal(0, 0.1), 0.0, 0.0, 1,
            follow=(rng.uniform(12, 35), rng.uniform(0, 5), rng.uniform(8, 20)))
    if rng.random() < 0.4:  # and one behind
        add("Car", rng.normal(0, 0.1), 0.0, 0.0, 1, follow=(-rng.uniform(9, 20), rng.uniform(0, 3), rng.uniform(8, 20)))
    for lat, sign in ((XS.bike[0], 1.0), (XS.bike[1], -1.0)):  # cyclists
        n = rng.poisson(path.length / 120)
        for _ in range(n):
            v = rng.uniform(3.5, 6.5)
            add("Cyclist", lat + rng.normal(0, 0.08), rng.uniform(0, path.length + v * duration_s), sign * v,
                int(sign))
    for lines in (XS.walk_right, XS.walk_left):  # pedestrians
        n = rng.poisson(path.length * rng.uniform(0.02, 0.07))
        for _ in range(n):
            k = int(rng.integers(2))
            direction = 1.0 if k == 0 else -1.0
            v = 0.0 if rng.random() < 0.25 else rng.uniform(1.0, 1.6)
            s0 = rng.uniform(ego_s_range[0] - 20, ego_s_range[1] + 60)
            facing = int(direction) if v > 0 else int(rng.choice([-1, 1]))
            add("Pedestrian", lines[k] + rng.normal(0, 0.1), s0, direction * v, facing, on_sidewalk=True)
    return agents


HOUSE_ROWS = (  # (front garden [m], depth [m], floors above the ground floor): low houses, a second row behind
    ((2.0, 7.0), (8.0, 12.0), (0, 2)),
    ((20.0, 30.0), (8.0, 12.0), (0, 2)),
)


def _add_houses(b: _Builder, path: RoadPath, index: RoadIndex, occ: Occupancy, rng: np.random.Generator) -> None:
    """Detached low houses (one or two storeys, pitched roofs) behind front gardens, with gaps between them."""
    for (garden_m, depth_m, floors_n), (sign, kerb) in ((r, k) for r in HOUSE_ROWS
                                                        for k in ((-1.0, XS.right_kerb), (1.0, XS.left_kerb))):
        s = rng.uniform(0, 8)
        while s < path.length:
            width = rng.uniform(8, 13)
            near = kerb + sign * (XS.sidewalk + rng.uniform(*garden_m))
            corners = _lot_corners(path, s + width / 2, width, near, near + sign * rng.uniform(*depth_m))
            if not _lot_is_free(corners, index, occ):
                s += 2.0
                continue
            occ.add(corners)
            height = _place_building(b, corners, floors_n, rng)
            # a pitched roof over the depth: corners k and 3 - k share a side across the depth in either order
            ridge = corners + 0.48 * (corners[::-1] - corners)
            rv, rf = M.prism(corners, ridge, height, height + rng.uniform(1.8, 3.2))
            b.add(M.part(rv, rf, Material.ROOF, (0.55, 0.3, 0.25) if rng.random() < 0.6 else (0.35, 0.35, 0.38),
                         instance=b.instance()))
            s += width + rng.uniform(3, 12)


def _add_highway_verges(b: _Builder, path: RoadPath, rng: np.random.Generator) -> np.ndarray:
    """The asphalt plane, grass verges from the carriageway's edges out to 150 m, and distant low hills."""
    lo, hi = path.xy.min(axis=0) - 500, path.xy.max(axis=0) + 500
    gv = np.array([[lo[0], lo[1], 0.0], [hi[0], lo[1], 0.0], [hi[0], hi[1], 0.0], [lo[0], hi[1], 0.0]])
    b.add(M.part(gv, np.array([[0, 1, 2], [0, 2, 3]]), Material.ASPHALT), always=True)
    for side, (a, z) in enumerate(((XS.right_kerb, -VIEW_RANGE_M), (XS.left_kerb, VIEW_RANGE_M))):
        V, F, pc, _ = _band_strip(path, a, z, 0.02, 0.02, 40)
        b.add_pieces(M.part(V, F, Material.GRASS, (1.05, 1.0, 0.85)), (side + 1) * 10 ** 7 + pc)
    sv, sf = M.icosphere(2)
    for sign in (-1.0, 1.0):  # hills far beside the road: terrain, not structures
        s = rng.uniform(0, 150)
        while s < path.length:
            r, hgt = rng.uniform(40, 80), rng.uniform(8, 25)
            p, _ = path.offset(np.array([s]), np.array([sign * (r + rng.uniform(25, 60))]))
            v = sv * [r, r * rng.uniform(0.6, 1.0), hgt] + [p[0, 0], p[0, 1], -0.25 * hgt]
            b.add(M.part(v, sf, Material.GRASS, np.array([0.9, 1.0, 0.8]) * rng.uniform(0.8, 1.1)))
            s += rng.uniform(100, 250)
    return np.zeros((2, len(path.s)), bool)


def _add_highway_furniture(b: _Builder, path: RoadPath, rng: np.random.Generator) -> None:
    """Guard rails (a beam on posts every 4 m) along both edges, sparse tall poles with signs, distant trees."""
    for sign, kerb in ((-1.0, XS.right_kerb), (1.0, XS.left_kerb)):
        lat = kerb + sign * 0.7
        V, F, pc, _ = _band_strip(path, lat, lat, 0.5, 0.8, 16)
        b.add_pieces(M.part(V, F, Material.METAL, (0.75, 0.76, 0.78)), (3 + sign) * 10 ** 7 + pc)
        pv, pf = M.box(-0.06, -0.06, 0.0, 0.06, 0.06, 0.75)
        for s in np.arange(rng.uniform(0, 4), path.length, 4.0):
            p, h = path.offset(np.array([s]), np.array([lat + sign * 0.12]))
            b.add(M.part(pv, pf, Material.METAL, (0.5, 0.5, 0.52)).transformed(M.rot_z(h[0]), [p[0, 0], p[0, 1], 0.0]))
        s = rng.uniform(20, 120)
        while s < path.length:  # a tall pole with a sign plate, now and then
            p, h = path.offset(np.array([s]), np.array([kerb + sign * rng.uniform(2.5, 4.0)]))
            inst = b.instance()
            H = rng.uniform(6.0, 9.0)
            pole_v, pole_f = M.cylinder(0.1, 0.0, H, sides=8)
            plate = M.box(-0.05, -1.0, H - 1.6, 0.05, 1.0, H)
            mesh = M.concat([M.part(pole_v, pole_f, Material.METAL, instance=inst),
                             M.part(*plate, Material.SIGN, (0.05, 0.35, 0.15), inst, param=1)])
            b.add(mesh.transformed(M.rot_z(h[0] + (np.pi if sign < 0 else 0.0)), [p[0, 0], p[0, 1], 0.0]))
            s += rng.uniform(150, 400)
        s = rng.uniform(0, 60)
        while s < path.length:  # clumps of trees well away from the carriageway
            for _ in range(int(rng.integers(2, 6))):
                p, _ = path.offset(np.array([s + rng.uniform(-8, 8)]), np.array([sign * rng.uniform(35, 70)]))
                _tree(b, p[0], 0.02, rng)
            s += rng.uniform(60, 160)


def _add_highway_agents(path: RoadPath, rng: np.random.Generator, duration_s: float) -> list[Agent]:
    """Oncoming traffic at highway speed, a lead car in the ego lane and now and then one behind."""
    agents: list[Agent] = []

    def add(kind: str, lateral: float, s0: float, speed: float, facing: int, **kw) -> None:
        agents.append(Agent(len(agents), kind, lateral, s0, speed, facing, int(rng.integers(2 ** 31)), **kw))

    s = rng.uniform(0, 100)
    while s < path.length + 30 * duration_s:
        v = rng.uniform(22, 32)
        add("Van" if rng.random() < 0.2 else "Car", XS.opposite_lane + rng.normal(0, 0.15), s, -v, -1)
        s += rng.uniform(80, 300)
    add("Van" if rng.random() < 0.3 else "Car", rng.normal(0, 0.1), 0.0, 0.0, 1,
        follow=(rng.uniform(30, 60), rng.uniform(0, 8), rng.uniform(10, 25)))
    if rng.random() < 0.5:
        add("Car", rng.normal(0, 0.1), 0.0, 0.0, 1, follow=(-rng.uniform(25, 45), rng.uniform(0, 5), rng.uniform(10, 25)))
    return agents


WORLD_CHARACTERS = ("urban", "highway", "residential_loop")


def build_world(path: RoadPath, ego_times: np.ndarray, ego_s: np.ndarray, seed_words: tuple[int, ...],
                character: str = "urban") -> World:
    """The world along ``path`` for an ego driving ``ego_s`` (arc lengths) at ``ego_times`` [s].

    ``character``: ``urban`` (the drives and sequences 00 / 01: facades, shops, street furniture), ``highway``
    (grass verges, guard rails, sparse poles, distant hills and trees: open sky, few structures near the road)
    or ``residential_loop`` (the urban street with low houses instead of blocks, and no car driving with the
    ego: on a closed lap it would vanish where the road's two ends meet).
    """
    if character not in WORLD_CHARACTERS:
        raise ValueError(f"unknown world character {character!r} (known: {', '.join(WORLD_CHARACTERS)})")
    rng = _rng(seed_words, 1)
    index = RoadIndex(path)
    occ = Occupancy()
    b = _Builder()
    duration_s = float(ego_times[-1] - ego_times[0])
    if character == "highway":
        ok = _add_highway_verges(b, path, _rng(seed_words, 2))
        _add_markings(b, path, index)
        _add_highway_furniture(b, path, _rng(seed_words, 3))
        agents = _add_highway_agents(path, _rng(seed_words, 5), duration_s)
    else:
        ok = _add_ground_and_slabs(b, path, index, _rng(seed_words, 2))
        _add_markings(b, path, index)
        _add_crossings_and_arrows(b, path, index, _rng(seed_words, 6))
        _add_trees_and_poles(b, path, index, occ, _rng(seed_words, 3))
        _add_furniture(b, path, index, occ, _rng(seed_words, 7))
        if character == "residential_loop":
            _add_houses(b, path, index, occ, _rng(seed_words, 4))
        else:
            _add_buildings(b, path, index, occ, _rng(seed_words, 4))
        agents = _add_agents(path, _rng(seed_words, 5), duration_s, (float(ego_s.min()), float(ego_s.max())))
        if character == "residential_loop":
            agents = [replace(a, index=i) for i, a in enumerate(a for a in agents if a.follow is None)]
    az = rng.uniform(0, 2 * np.pi)
    el = np.radians(rng.uniform(35, 60))
    sun = np.array([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)])
    static = M.concat(b.meshes)
    tri_obj = np.concatenate([np.full(len(m), o, np.int32) if np.isscalar(o) else np.asarray(o, np.int32)
                              for m, o in zip(b.meshes, b.objects)])
    return World(path=path, static=static, tri_object=tri_obj, obj_center=np.array(b.centers).reshape(-1, 2),
                 obj_radius=np.array(b.radii), agents=agents, ego_times=np.asarray(ego_times, np.float64),
                 ego_s=np.asarray(ego_s, np.float64), sun=sun, sidewalk_ok=ok, seed_words=tuple(seed_words))
