"""Road centre lines and the ego vehicle's 10 Hz trajectory along them.

World frame: x east, y north, z up [m]. A :class:`RoadPath` is the centre line of the ego lane, sampled every
``PATH_STEP_M``; headings are counter-clockwise from +x [rad]. Ego poses are 4x4 ``T_world_rect``: the pose of
the rectified camera-0 frame (x right, y down, z forward), level, ``camera_height_m`` above the road.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pipeline.errors import DataError

PATH_STEP_M = 0.5
FRAME_DT_S = 0.1  # 10 Hz, as KITTI's Velodyne and cameras


@dataclass(frozen=True)
class RoadPath:
    """A densely sampled centre line: points (N, 2), headings (N,) [rad, unwrapped: continuous along the
    path], arc lengths (N,) [m]."""

    xy: np.ndarray
    heading: np.ndarray
    s: np.ndarray

    @property
    def length(self) -> float:
        return float(self.s[-1])

    def at(self, s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Points (M, 2) and headings (M,) at arc lengths ``s`` (clamped to the path)."""
        s = np.clip(np.asarray(s, dtype=np.float64), 0.0, self.length)
        x = np.interp(s, self.s, self.xy[:, 0])
        y = np.interp(s, self.s, self.xy[:, 1])
        h = np.interp(s, self.s, self.heading)
        return np.stack([x, y], axis=-1), h

    def offset(self, s: np.ndarray, lateral: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Points (M, 2) ``lateral`` metres left of the centre line at ``s``, and the headings there."""
        p, h = self.at(s)
        lat = np.asarray(lateral, dtype=np.float64)
        return p + np.stack([-np.sin(h), np.cos(h)], axis=-1) * lat[..., None], h


def path_from_curvature(kappa: np.ndarray, start_xy=(0.0, 0.0), start_heading: float = 0.0) -> RoadPath:
    """Integrate a curvature profile [1/m] sampled every ``PATH_STEP_M`` into a path (midpoint rule)."""
    kappa = np.asarray(kappa, dtype=np.float64)
    h = start_heading + np.concatenate([[0.0], np.cumsum((kappa[1:] + kappa[:-1]) / 2 * PATH_STEP_M)])
    hm = (h[1:] + h[:-1]) / 2
    steps = np.stack([np.cos(hm), np.sin(hm)], axis=1) * PATH_STEP_M
    xy = np.vstack([[start_xy], np.asarray(start_xy) + np.cumsum(steps, axis=0)])
    return RoadPath(xy, h, np.arange(len(kappa)) * PATH_STEP_M)


def _min_dist_to(points: np.ndarray, others: np.ndarray) -> float:
    if len(others) == 0:
        return np.inf
    d = np.linalg.norm(points[:, None, :] - others[None, ::4, :], axis=2)
    return float(d.min())


def procedural_path(rng: np.random.Generator, length_m: float, straight_m=(50.0, 160.0),
                    turn_radius_m=(12.0, 20.0), clearance_m: float = 40.0) -> RoadPath:
    """A street route of ``length_m``: straights joined by 90-degree corners (or gentle bends).

    Corners are arcs with curvature ramps (4 m) at either end; a corner whose next straight would come within
    ``clearance_m`` of the route so far is turned the other way, or replaced by a bend.
    """
    n = int(np.ceil(length_m / PATH_STEP_M)) + 1
    kappa = np.zeros(n)
    i = int(rng.uniform(*straight_m) / PATH_STEP_M)
    ramp = int(4.0 / PATH_STEP_M)
    while i < n:
        r = rng.uniform(*turn_radius_m)
        big = rng.random() < 0.75
        angle = np.pi / 2 if big else np.radians(rng.uniform(10, 30))
        if not big:
            r *= rng.uniform(4, 8)
        arc = max(int(angle * r / PATH_STEP_M) - ramp, 1)
        prof = np.concatenate([np.linspace(0, 1, ramp), np.ones(arc), np.linspace(1, 0, ramp)]) / r
        first = 1.0 if rng.random() < 0.5 else -1.0
        chosen = 0.0
        for sign in (first, -first):
            trial = kappa.copy()
            seg = trial[i: i + len(prof)]
            seg[:] = sign * prof[: len(seg)]
            look = min(n, i + len(prof) + int(70 / PATH_STEP_M))
            p = path_from_curvature(trial[:look])
            head = p.xy[i:]
            past = p.xy[: max(i - int(clearance_m * 1.5 / PATH_STEP_M), 0)]
            if _min_dist_to(head, past) > clearance_m:
                chosen = sign
                break
        seg = kappa[i: i + len(prof)]
        seg[:] = chosen * prof[: len(seg)]
        i += len(prof) + int(rng.uniform(*straight_m) / PATH_STEP_M)
    return path_from_curvature(kappa)


def speed_profile(path: RoadPath, cruise_mps: float, lateral_accel: float = 2.0, accel: float = 1.2) -> np.ndarray:
    """Speeds (N,) [m/s] along ``path``: ``cruise_mps``, slowed for curvature, with acceleration limits."""
    kappa = np.abs(np.gradient(np.unwrap(path.heading), PATH_STEP_M))
    v = np.minimum(cruise_mps, np.sqrt(lateral_accel / np.maximum(kappa, 1e-9)))
    for i in range(1, len(v)):  # forward pass: acceleration limit
        v[i] = min(v[i], np.sqrt(v[i - 1] ** 2 + 2 * accel * PATH_STEP_M))
    for i in range(len(v) - 2, -1, -1):  # backward pass: braking limit
        v[i] = min(v[i], np.sqrt(v[i + 1] ** 2 + 2 * accel * PATH_STEP_M))
    return v


def drive_along(path: RoadPath, speeds: np.ndarray, s_start: float, n_frames: int) -> np.ndarray:
    """Arc lengths (n_frames,) of the ego at 10 Hz, starting at ``s_start`` (midpoint integration)."""
    s = np.empty(n_frames)
    s[0] = s_start
    for i in range(1, n_frames):
        v0 = np.interp(s[i - 1], path.s, speeds)
        vm = np.interp(s[i - 1] + 0.5 * FRAME_DT_S * v0, path.s, speeds)
        s[i] = s[i - 1] + FRAME_DT_S * vm
    if s[-1] > path.length:
        raise DataError(f"the ego trajectory ({s[-1]:.0f} m) runs past the end of its road ({path.length:.0f} m)")
    return s


def planar_poses(xy: np.ndarray, heading: np.ndarray, camera_height_m: float) -> np.ndarray:
    """4x4 ``T_world_rect`` (N, 4, 4): level camera at ``xy`` (N, 2) looking along ``heading`` (N,)."""
    xy = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
    h = np.asarray(heading, dtype=np.float64).reshape(-1)
    T = np.tile(np.eye(4), (len(h), 1, 1))
    T[:, :3, 0] = np.stack([np.sin(h), -np.cos(h), np.zeros_like(h)], 1)  # right
    T[:, :3, 1] = [0.0, 0.0, -1.0]  # down
    T[:, :3, 2] = np.stack([np.cos(h), np.sin(h), np.zeros_like(h)], 1)  # forward
    T[:, 0, 3], T[:, 1, 3], T[:, 2, 3] = xy[:, 0], xy[:, 1], camera_height_m
    return T


def relative_poses(T_world_rect: np.ndarray) -> np.ndarray:
    """KITTI odometry poses (N, 4, 4): camera 0 at frame i in the camera-0 frame of frame 0."""
    return np.linalg.inv(T_world_rect[0])[None] @ T_world_rect


def planar_track_from_kitti(poses: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Ground-plane track of KITTI camera-0 poses (N, 4, 4): positions (N, 2) and headings (N,).

    The camera frame's x (right) and z (forward) become world -y and x; height, pitch and roll are dropped
    (the synthetic world is flat).
    """
    poses = np.asarray(poses, dtype=np.float64)
    if poses.ndim != 3 or poses.shape[1:] != (4, 4):
        raise DataError(f"poses must be (N, 4, 4), got {poses.shape}")
    xy = np.stack([poses[:, 2, 3], -poses[:, 0, 3]], axis=1)
    fwd = poses[:, :3, 2]
    heading = np.arctan2(-fwd[:, 0], fwd[:, 2])
    return xy, heading


def path_through(xy: np.ndarray, back_m: float, ahead_m: float, smooth_m: float = 3.0) -> tuple[RoadPath, np.ndarray]:
    """A smooth road centre line through a track (N, 2), extended straight ``back_m`` / ``ahead_m``.

    Returns the path and the arc length of every track point (its nearest path sample's).
    """
    xy = np.asarray(xy, dtype=np.float64)
    seg = np.linalg.norm(np.diff(xy, axis=0), axis=1)
    cum = np.concatenate([[0.0], np.cumsum(seg)])
    if cum[-1] < 1.0:
        raise DataError("the trajectory moves less than 1 m: no road can be laid along it")
    s_res = np.arange(0.0, cum[-1], PATH_STEP_M)
    pts = np.stack([np.interp(s_res, cum, xy[:, 0]), np.interp(s_res, cum, xy[:, 1])], axis=1)
    sigma = smooth_m / PATH_STEP_M
    k = np.arange(-int(3 * sigma), int(3 * sigma) + 1)
    w = np.exp(-0.5 * (k / sigma) ** 2)
    w /= w.sum()
    padded = np.vstack([np.repeat(pts[:1], len(k), 0), pts, np.repeat(pts[-1:], len(k), 0)])
    sm = np.stack([np.convolve(padded[:, j], w, mode="same") for j in range(2)], axis=1)[len(k):-len(k)]
    d0 = sm[min(8, len(sm) - 1)] - sm[0]
    d1 = sm[-1] - sm[max(len(sm) - 9, 0)]
    d0 /= max(np.linalg.norm(d0), 1e-9)
    d1 /= max(np.linalg.norm(d1), 1e-9)
    back = sm[0] - d0 * np.arange(back_m, 0, -PATH_STEP_M)[:, None]
    ahead = sm[-1] + d1 * np.arange(PATH_STEP_M, ahead_m + PATH_STEP_M, PATH_STEP_M)[:, None]
    full = np.vstack([back, sm, ahead])
    d = np.diff(full, axis=0)
    heading = np.unwrap(np.arctan2(d[:, 1], d[:, 0]))
    heading = np.concatenate([heading, heading[-1:]])
    s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(d, axis=1))])
    path = RoadPath(full, heading, s)
    # arc length of each track point: its nearest sample, searched near where the track's own length puts it
    track_s = np.empty(len(xy))
    guess = len(back) * PATH_STEP_M
    for i, p in enumerate(xy):
        guess = guess + (seg[i - 1] if i else 0.0)
        lo, hi = np.searchsorted(s, [guess - 20.0, guess + 20.0])
        j = lo + int(np.argmin(np.linalg.norm(full[lo:hi] - p, axis=1)))
        track_s[i] = s[j]
        guess = s[j]
    return path, track_s


def highway_path(rng: np.random.Generator, length_m: float, straight_m=(250.0, 700.0),
                 bend_radius_m=(1500.0, 4000.0), bend_deg=(2.0, 6.0), ramp_m: float = 40.0) -> RoadPath:
    """A highway of ``length_m``: long straights joined by gentle bends (radius ``bend_radius_m``, turning
    ``bend_deg`` each, left or right at random), so that the heading changes by a few degrees over a kilometre
    and a car at highway speed never slows for a bend (a 1500 m radius allows 55 m/s at 2 m/s^2)."""
    n = int(np.ceil(length_m / PATH_STEP_M)) + 1
    kappa = np.zeros(n)
    i = int(rng.uniform(*straight_m) / PATH_STEP_M)
    ramp = int(ramp_m / PATH_STEP_M)
    sign = 1.0 if rng.random() < 0.5 else -1.0
    while i < n:
        r = rng.uniform(*bend_radius_m)
        arc = max(int(np.radians(rng.uniform(*bend_deg)) * r / PATH_STEP_M) - ramp, 1)
        prof = sign * np.concatenate([np.linspace(0, 1, ramp), np.ones(arc), np.linspace(1, 0, ramp)]) / r
        seg = kappa[i: i + len(prof)]
        seg[:] = prof[: len(seg)]
        sign = -sign  # alternate: the road keeps its general direction
        i += len(prof) + int(rng.uniform(*straight_m) / PATH_STEP_M)
    return path_from_curvature(kappa)


def loop_shape(rng: np.random.Generator, long_m=(30.0, 38.0), short_m=(14.0, 20.0), radius_m=(9.0, 11.0)
               ) -> tuple[float, float, float, float]:
    """A block's lap drawn at random: straights ``long_m`` and ``short_m`` [m], corner radius [m], and the turning
    sense (+1 left, -1 right): :func:`loop_path`'s arguments."""
    a, b = rng.uniform(*long_m), rng.uniform(*short_m)
    r = rng.uniform(*radius_m)
    return a, b, r, (1.0 if rng.random() < 0.5 else -1.0)


def loop_path(long_m: float, short_m: float, radius_m: float, sign: float, ramp_m: float = 4.0) -> RoadPath:
    """One lap round a block: four equal corners of ``radius_m`` turning 90 degrees each (left for ``sign`` +1)
    between straights of ``long_m`` and ``short_m``, starting half-way along a long side; the last sample meets
    the first (the lap closes to rounding error: the corners are identical and each turns exactly 90 degrees)."""
    ramp = int(ramp_m / PATH_STEP_M)
    arc = max(int(np.pi / 2 * radius_m / PATH_STEP_M) - ramp, 1)
    corner = np.concatenate([np.linspace(0, 1, ramp), np.ones(arc), np.linspace(1, 0, ramp)])
    corner *= (np.pi / 2) / (np.sum((corner[1:] + corner[:-1]) / 2) * PATH_STEP_M)  # exactly 90 degrees
    n_half = max(int(long_m / 2 / PATH_STEP_M), 1)
    half, side_a, side_b = np.zeros(n_half), np.zeros(2 * n_half), np.zeros(max(int(short_m / PATH_STEP_M), 1))
    # every block stands for as many steps as it has samples; one sample more ends the lap on its start
    kappa = np.concatenate([half, corner, side_b, corner, side_a, corner, side_b, corner, half, [0.0]])
    return path_from_curvature(sign * kappa)


def travel_time(path: RoadPath, speeds: np.ndarray, s_start: float, s_stop: float) -> float:
    """Time [s] to drive from ``s_start`` to ``s_stop`` at ``speeds`` (N,) [m/s] (trapezoidal in 1 / v)."""
    ds = np.diff(path.s)
    v = np.maximum((speeds[1:] + speeds[:-1]) / 2, 0.1)
    t = np.concatenate([[0.0], np.cumsum(ds / v)])
    return float(np.diff(np.interp([s_start, s_stop], path.s, t))[0])


def sized_loop(shape: tuple[float, float, float, float], n_frames: int, cruise_mps: float, lateral_accel: float,
               s_start: float, end_gap_m: float) -> tuple[RoadPath, np.ndarray]:
    """The lap of ``shape`` (:func:`loop_shape`) with its straights scaled so that ``n_frames`` at 10 Hz take the
    ego from ``s_start`` to ``end_gap_m`` before the lap's end (bisection on the scale); the path and the ego's
    arc lengths (n_frames,)."""
    a, b, r, sign = shape
    need = (n_frames - 1) * FRAME_DT_S

    def lap(k: float) -> tuple[RoadPath, np.ndarray]:
        p = loop_path(a * k, b * k, r, sign)
        return p, speed_profile(p, cruise_mps, lateral_accel)

    lo, hi = 0.02, 50.0
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        p, v = lap(mid)
        lo, hi = (mid, hi) if travel_time(p, v, s_start, p.length - end_gap_m) < need else (lo, mid)
    p, v = lap(hi)
    return p, drive_along(p, v, s_start, n_frames)
