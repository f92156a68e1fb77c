"""Frame rendering: drives and sequences of the synthetic world, and what each frame produces (no file I/O).

A *drive* (object / depth-completion frames) or *sequence* (odometry) is a road, a world along it and the
ego's 10 Hz poses; both are pure functions of (seed, kind, index). Per frame the sensors are ray-cast
(:mod:`pipeline.synth.sensors`); object frames add labels (:mod:`pipeline.synth.labels`), the sparse depth
map of the scan (``sparse_depth_from_scan``), the fully dense depth of camera 2, and the semi-dense ground
truth, accumulated like KITTI's from the scans of the neighbouring frames and kept only where a return agrees
with the camera's own ray-cast depth (no penetration errors).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path
from typing import Optional

import numpy as np

from pipeline.errors import DataError
from pipeline.kitti.calib import Calib
from pipeline.kitti.files import Labels, read_poses
from pipeline.kitti.geometry import (
    points_in_boxes,
    project_velo,
    sparse_depth_from_scan,
    transform_points,
    velo_to_rect,
)
from pipeline.synth import meshes as M
from pipeline.synth.labels import LabelRules, ObjectView, bbox_of_pixels, build_labels, truncation
from pipeline.synth.presets import OnDemandSequence, SynthPreset
from pipeline.synth.raycast import Caster, cast_mesh_alone
from pipeline.synth.scene import VIEW_RANGE_M, AgentPose, World, build_world
from pipeline.synth.sensors import CameraImage, Rig, box_pixels, render_camera, scan_lidar
from pipeline.synth.textures import TextureBank
from pipeline.synth.trajectory import (
    FRAME_DT_S,
    drive_along,
    highway_path,
    loop_shape,
    path_through,
    planar_poses,
    planar_track_from_kitti,
    procedural_path,
    sized_loop,
    speed_profile,
)

DRIVE, SEQUENCE = 11, 12  # seed words of the two kinds of worlds
BACK_M, AHEAD_M = 60.0, 200.0  # road before the first and after the last pose


@dataclass(frozen=True)
class Setup:
    """A road, its world and the ego's poses ``T_world_rect`` (N, 4, 4) at ``times`` (N,) [s]."""

    world: World
    poses: np.ndarray
    times: np.ndarray
    seed_words: tuple[int, ...]


def _procedural(seed_words: tuple[int, ...], n_frames: int, camera_height_m: float) -> Setup:
    rng = np.random.default_rng(np.random.SeedSequence(list(seed_words) + [0]))
    cruise = rng.uniform(8.5, 11.0)
    path = procedural_path(rng, BACK_M + n_frames * cruise * FRAME_DT_S * 1.05 + AHEAD_M)
    s = drive_along(path, speed_profile(path, cruise), BACK_M, n_frames)
    xy, h = path.at(s)
    times = np.arange(n_frames) * FRAME_DT_S
    return Setup(build_world(path, times, s, seed_words), planar_poses(xy, h, camera_height_m), times, seed_words)


def _following(seed_words: tuple[int, ...], kitti_poses: np.ndarray, camera_height_m: float) -> Setup:
    xy, h = planar_track_from_kitti(kitti_poses)
    path, s = path_through(xy, BACK_M, AHEAD_M)
    times = np.arange(len(xy)) * FRAME_DT_S
    return Setup(build_world(path, times, s, seed_words), planar_poses(xy, h, camera_height_m), times, seed_words)


@lru_cache(maxsize=2)
def drive_setup(seed: int, drive: int, preset: SynthPreset, camera_height_m: float) -> Setup:
    """Object / depth-completion drive ``drive``: ``frames_per_drive + 2 gt_window`` frames."""
    return _procedural((seed, DRIVE, drive), preset.frames_per_drive + 2 * preset.gt_window, camera_height_m)


def load_trajectory(path: Path, n_frames: int) -> np.ndarray:
    """The first ``n_frames`` poses (N, 4, 4) of a KITTI pose file."""
    pf = read_poses(path)
    if len(pf.poses) < n_frames:
        raise DataError(f"the trajectory has {len(pf.poses)} poses, the preset needs {n_frames}", path)
    return pf.poses[:n_frames]


@lru_cache(maxsize=2)
def sequence_setup(seed: int, seq: int, n_frames: int, camera_height_m: float,
                   trajectory: Optional[str] = None) -> Setup:
    """Odometry sequence ``seq``; with ``trajectory`` (a KITTI pose file) it follows that file's track."""
    words = (seed, SEQUENCE, seq)
    if trajectory is not None:
        return _following(words, load_trajectory(Path(trajectory), n_frames), camera_height_m)
    return _procedural(words, n_frames, camera_height_m)


HIGHWAY_MPS = (24.0, 27.0)
"""Cruise speed range of the highway sequence [m/s] (KITTI's 01 drives about 25 m/s)."""
RESIDENTIAL_MPS = 8.0
LOOP_START_M, LOOP_END_GAP_M = 0.5, 1.0  # where the ego starts on the lap, and how far before the start it stops


@lru_cache(maxsize=2)
def on_demand_setup(seed: int, spec: OnDemandSequence, camera_height_m: float) -> Setup:
    """An on-demand sequence (:class:`pipeline.synth.presets.OnDemandSequence`): a highway, or a lap round a
    residential block sized so that its ``route_frames`` end ``LOOP_END_GAP_M`` before the lap's start."""
    words = (seed, SEQUENCE, spec.number)
    rng = np.random.default_rng(np.random.SeedSequence(list(words) + [0]))
    if spec.character == "highway":
        cruise = rng.uniform(*HIGHWAY_MPS)
        n = spec.frames
        path = highway_path(rng, BACK_M + n * cruise * FRAME_DT_S * 1.05 + AHEAD_M)
        s = drive_along(path, speed_profile(path, cruise), BACK_M, n)
    elif spec.character == "residential_loop":
        path, s = sized_loop(loop_shape(rng), spec.route_frames or spec.frames, RESIDENTIAL_MPS, 3.0, LOOP_START_M,
                             LOOP_END_GAP_M)
        if spec.frames > len(s):
            raise DataError(f"sequence {spec.seq}: the lap takes {len(s)} frames, {spec.frames} asked for")
        s = s[: spec.frames]
    else:
        raise DataError(f"unknown sequence character {spec.character!r}")
    xy, h = path.at(s)
    times = np.arange(len(s)) * FRAME_DT_S
    world = build_world(path, times, s, words, character=spec.character)
    return Setup(world, planar_poses(xy, h, camera_height_m), times, words)


def frame_rng(seed_words: tuple[int, ...], frame: int, purpose: int) -> np.random.Generator:
    """The random stream of one frame and purpose (1, 2: cameras 2, 3; 9: LiDAR; 5: detections)."""
    return np.random.default_rng(np.random.SeedSequence(list(seed_words) + [frame, purpose]))


# ----------------------------------------------------------------------------------------- frames
class FrameRenderer:
    """Renders the frames of one setup; the static world is culled to ``frames`` (indices) once."""

    def __init__(self, setup: Setup, rig: Rig, bank: TextureBank, frames: np.ndarray, nthreads: int = 1):
        self.setup, self.rig, self.bank = setup, rig, bank
        xy = setup.poses[np.asarray(frames), :2, 3]
        self.caster = Caster(setup.world.static_near(xy), nthreads=nthreads)
        self.nthreads = nthreads
        self._at: Optional[int] = None
        self._ref = None
        self._ref_at: Optional[int] = None
        self.agents: list[AgentPose] = []

    def goto(self, frame: int) -> None:
        """Put the agents where they are at ``frame``."""
        if self._at == frame:
            return
        T = self.setup.poses[frame]
        self.agents = self.setup.world.agents_at(float(self.setup.times[frame]), T[:2, 3], VIEW_RANGE_M + 30)
        self.caster.set_dynamic(M.concat([a.mesh for a in self.agents]))
        self.agent_corners = np.array([a.corners_world() for a in self.agents]).reshape(-1, 8, 3)
        self._at = frame

    def camera(self, frame: int, cam: int) -> CameraImage:
        """Camera ``cam`` (2 or 3) at ``frame``. Camera 3 reuses camera 2's shading where both see a surface,
        so camera 2 is always rendered first (its result is kept until the next frame)."""
        self.goto(frame)
        if cam != 2 and self._ref_at != frame:
            self.camera(frame, 2)
        img, ref = render_camera(self.caster, self.rig, cam, self.setup.poses[frame], self.setup.world, self.bank,
                                 frame_rng(self.setup.seed_words, frame, cam - 1), agent_corners=self.agent_corners,
                                 reference=self._ref if cam != 2 else None, make_reference=cam == 2)
        if cam == 2:
            self._ref, self._ref_at = ref, frame
        return img

    def T_world_velo(self, frame: int) -> np.ndarray:
        return self.rig.T_world_velo(self.setup.poses[frame])

    def scan(self, frame: int) -> np.ndarray:
        self.goto(frame)
        return scan_lidar(self.caster, self.rig, self.T_world_velo(frame), self.bank,
                          frame_rng(self.setup.seed_words, frame, 9))

    def object_views(self, frame: int, image: CameraImage, scan: np.ndarray) -> list[ObjectView]:
        """Measurements of the agents seen in ``image`` (camera 2 at ``frame``) for labelling."""
        self.goto(frame)
        rig, calib = self.rig, self.rig.calib
        H, W = rig.image_shape
        T_rect_world = np.linalg.inv(self.setup.poses[frame])
        inst = image.instance.ravel()
        order = np.argsort(inst, kind="stable")
        sorted_inst = inst[order]
        pts_rect = velo_to_rect(scan, calib)
        views = []
        for a, corners in zip(self.agents, self.agent_corners):
            lo, hi = np.searchsorted(sorted_inst, [a.agent.instance, a.agent.instance + 1])
            if hi == lo:
                continue
            pix = np.sort(order[lo:hi])
            loc = np.round(transform_points(T_rect_world, a.bottom_center_world[None])[0], 2)
            fwd_rect = T_rect_world[:3, :3] @ a.R[:, 0]
            ry = round(float(np.arctan2(-fwd_rect[2], fwd_rect[0])), 2)
            l, w, h = a.dims_lwh
            dims = np.round(np.array([h, w, l]), 2)
            rows, cols = np.divmod(pix, W)
            # the pixels it covers when alone: cast its mesh within the image rectangle of its box
            win = box_pixels(corners[None], self.setup.poses[frame], calib.P[2], (H, W))
            alone = cast_mesh_alone(a.mesh, image.origin, image.dirs[win], self.nthreads)
            full = int(alone.sum())
            reach = 0.5 * float(np.hypot(dims[1], dims[2])) + 0.01  # points near the box, then the exact test
            near = np.flatnonzero((np.abs(pts_rect[:, 0] - loc[0]) <= reach) & (np.abs(pts_rect[:, 2] - loc[2]) <= reach))
            n_pts = int(points_in_boxes(pts_rect[near], dims[None], loc[None], np.array([ry]))[0].sum())
            views.append(ObjectView(
                kind=a.agent.kind, dimensions=dims, location=loc, rotation_y=ry, visible_px=len(pix),
                full_px=max(full, len(pix)), bbox_visible=bbox_of_pixels(rows, cols),
                truncation=truncation(dims, loc, ry, calib.P[2], (H, W)), n_points=n_pts))
        return views


# ----------------------------------------------------------------------------------------- depth maps
def groundtruth_tolerance_m(depth_m: np.ndarray) -> np.ndarray:
    """How far [m] a return may lie from the camera's ray-cast depth and still count as the same surface.

    It covers the range noise and the depth change across half a pixel on slanted surfaces, and stays below
    1 m, so no kept value lies 1 m or more behind the surface the camera sees.
    """
    return np.minimum(0.1 + 0.02 * depth_m, 0.6)


def semi_dense_groundtruth(scans: list[tuple[np.ndarray, np.ndarray]], T_world_velo: np.ndarray, calib: Calib,
                           dense_m: np.ndarray, cam: int = 2) -> np.ndarray:
    """Semi-dense depth (H, W) [m] from scans accumulated into one frame, checked against the dense truth.

    Args:
        scans: (points (N, 4) in their own Velodyne frame, their 4x4 ``T_world_velo``) of the neighbouring
            frames (the frame's own scan included).
        T_world_velo: the Velodyne pose of the frame the map is made for.
        dense_m: (H, W) ray-cast depth of camera ``cam`` in that frame (0: sky).

    Every return is moved into the frame, projected, and kept where it agrees with ``dense_m`` within
    :func:`groundtruth_tolerance_m`; the nearest kept return per pixel is the value.
    """
    H, W = dense_m.shape
    T_inv = np.linalg.inv(T_world_velo)
    kept = []
    for pts, T_j in scans:
        p = transform_points(T_inv @ T_j, pts)
        vu, depth, idx = project_velo(p, calib, (H, W), cam)
        ref = dense_m[vu[:, 0], vu[:, 1]]
        ok = (ref > 0) & (np.abs(depth - ref) <= groundtruth_tolerance_m(ref))
        kept.append(p[idx[ok]])
    pts = np.concatenate(kept) if kept else np.zeros((0, 3))
    return sparse_depth_from_scan(pts, calib, (H, W), cam)


@dataclass(frozen=True)
class ObjectFrame:
    """Everything an object / depth-completion frame writes (camera 2 is the reference camera)."""

    rgb2: np.ndarray
    rgb3: np.ndarray
    scan: np.ndarray
    labels: Labels
    views: list[ObjectView]
    sparse_m: np.ndarray
    dense_m: np.ndarray
    groundtruth_m: np.ndarray


def penetration_share(sparse_m: np.ndarray, dense_m: np.ndarray, margin_m: float = 1.0) -> float:
    """Share of sparse pixels (with a dense value) lying more than ``margin_m`` behind the dense truth."""
    m = (sparse_m > 0) & (dense_m > 0)
    return float(((sparse_m[m] - dense_m[m]) > margin_m).mean()) if m.any() else 0.0


def render_drive_frames(renderer: FrameRenderer, frames: list[int], window: int,
                        rules: LabelRules = LabelRules()):
    """Yield (frame, :class:`ObjectFrame`) for the output ``frames`` of a drive, in order.

    Scans of frames ``frame - window .. frame + window`` are accumulated into each ground truth; each scan
    is cast once.
    """
    rig = renderer.rig
    n_total = len(renderer.setup.poses)
    need = sorted({j for k in frames for j in range(max(k - window, 0), min(k + window, n_total - 1) + 1)})
    scans: dict[int, np.ndarray] = {}
    pending: dict[int, tuple] = {}
    out_set = set(frames)
    for j in need:
        scans[j] = renderer.scan(j)
        if j in out_set:
            im2 = renderer.camera(j, 2)
            im3 = renderer.camera(j, 3)
            views = renderer.object_views(j, im2, scans[j])
            labels, kept = build_labels(views, rules)
            sparse = sparse_depth_from_scan(scans[j], rig.calib, rig.image_shape, 2)
            pending[j] = (im2.rgb, im3.rgb, labels, kept, sparse, im2.depth_m)
        for k in sorted(pending):
            last = min(k + window, n_total - 1)
            if last > j:
                continue
            rgb2, rgb3, labels, kept, sparse, dense = pending.pop(k)
            nb = [(scans[i], renderer.T_world_velo(i)) for i in range(max(k - window, 0), last + 1)]
            gt = semi_dense_groundtruth(nb, renderer.T_world_velo(k), rig.calib, dense)
            yield k, ObjectFrame(rgb2, rgb3, scans[k], labels, kept, sparse, dense, gt)
        for i in [i for i in scans if i < j - 2 * window]:
            del scans[i]
