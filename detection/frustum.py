"""Frustum point sets for F-PointNet: the points inside a 2D box, with labels, in the frustum frame.

Point sources (``source``):

- ``sparse``: the LiDAR scan, projected into image_2 with :func:`pipeline.kitti.geometry.project_velo`; a point
  belongs to a box when its rounded pixel (u, v) satisfies ``x1 <= u < x2`` and ``y1 <= v < y2`` (F-PointNet's
  half-open rule, on integer pixel centres). Intensity is the scan's reflectance.
- ``dense``, ``dense_pp``, ``pseudo``, ``dcu``: a depth map (H, W) float32 [m] for image_2 (DenseLiDAR output,
  with post-processing, the IP-Basic pseudo depth, or the single-DCU baseline's output); every pixel with depth > ``min_depth`` inside the box is
  back-projected through P2 with :func:`pipeline.kitti.geometry.image_to_rect`. These points carry
  intensity 0 (``DENSE_INTENSITY``): no reflectance exists for them, and 0 adds no made-up signal. Real returns
  can read 0 too, so intensity does not mark a point's origin; ``from_sparse`` does. The four names differ only
  in which map the caller passes.

Policies (``policy``): ``pure`` uses the source alone; ``sparse_fill`` is the paper's rule for a depth-map
source: take the box's LiDAR points first and, when there are fewer than N, fill up to N with depth-map points;
sparse points are never dropped when there are fewer than N (with N or more, N are drawn from the scan only).

Every frustum holds exactly N points (``n_points``, 1024 by default): drawn without replacement when the box
has N or more candidates, otherwise all candidates once plus random repeats (F-PointNet repeats points too).
Points are kept in rect (as F-PointNet's pickles keep them) with the frustum's ``rot_angle``;
:attr:`Frustum.points_frustum` gives them rotated into the frustum frame (see :mod:`detection.boxes`).

Training frustums come from ground-truth 2D boxes, jittered (centre shift up to 10% of the box size, width and
height scaled by 0.9-1.1), 5 per box, dropped when the jittered box is under 25 px high or holds no point of the
3D box; the segmentation label of a point is whether it lies in the 3D box (``points_in_boxes``).
Validation frustums come from 2D detections, kept when at least 25 px high with at least 5 candidate points.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Optional, Sequence

import numpy as np

from detection.boxes import DETECT_CLASSES, frustum_rotation_angle, rect_to_frustum
from pipeline.errors import DataError
from pipeline.kitti.calib import Calib
from pipeline.kitti.files import Labels, RgbDetections
from pipeline.kitti.geometry import image_to_rect, points_in_boxes, project_velo, velo_to_rect

SOURCES: tuple[str, ...] = ("sparse", "dense", "dense_pp", "pseudo", "dcu")
DEPTH_SOURCES: tuple[str, ...] = ("dense", "dense_pp", "pseudo", "dcu")
POLICIES: tuple[str, ...] = ("pure", "sparse_fill")
DENSE_INTENSITY = 0.0
"""Intensity given to points back-projected from a depth map."""

N_POINTS = 1024
MIN_BOX_HEIGHT_PX = 25.0
MIN_POINTS = 5
JITTER_RATIO = 0.1
AUGMENT_PER_BOX = 5


def check_source(source: str, policy: str) -> None:
    """``DataError`` unless ``source`` / ``policy`` is a known combination (``sparse_fill`` needs a depth source)."""
    if source not in SOURCES:
        raise DataError(f"unknown point source {source!r}; known: {list(SOURCES)}")
    if policy not in POLICIES:
        raise DataError(f"unknown point policy {policy!r}; known: {list(POLICIES)}")
    if policy == "sparse_fill" and source == "sparse":
        raise DataError("policy 'sparse_fill' fills the scan with depth-map points: use a depth source "
                        f"{list(DEPTH_SOURCES)}")


def source_name(source: str, policy: str) -> str:
    """Short name of a source/policy pair, e.g. ``dense_pp`` or ``dense_pp+fill``."""
    return source if policy == "pure" else f"{source}+fill"


# ----------------------------------------------------------------------------------------- sampling (pure)
def sample_indices(count: int, n: int, rng: np.random.Generator) -> np.ndarray:
    """``n`` indices into ``count`` items: without replacement when ``count >= n``, else every item once plus
    ``n - count`` random repeats. Empty when ``count`` is 0."""
    if count <= 0:
        return np.zeros((0,), np.int64)
    if count >= n:
        return np.sort(rng.choice(count, n, replace=False))
    return np.concatenate([np.arange(count), rng.choice(count, n - count, replace=True)])


def fill_points(sparse: np.ndarray, dense: np.ndarray, n: int, rng: np.random.Generator
                ) -> tuple[np.ndarray, np.ndarray]:
    """The paper's fill policy on candidate points (S, C) and (D, C): returns points (n, C) and from_sparse (n,).

    S >= n: n points drawn from the scan alone. S < n: all S scan points, then n - S depth-map points (drawn
    without replacement when D >= n - S; otherwise all of them plus repeats drawn from the union). Empty (0, C)
    when both sets are empty.
    """
    s, d = sparse.shape[0], dense.shape[0]
    if s >= n:
        idx = sample_indices(s, n, rng)
        return sparse[idx], np.ones(n, bool)
    if s + d == 0:
        return sparse[:0], np.zeros(0, bool)
    union = np.concatenate([sparse, dense], axis=0)
    need = n - s
    if d >= need:
        extra = s + np.sort(rng.choice(d, need, replace=False))
    else:
        extra = np.concatenate([s + np.arange(d), rng.choice(s + d, need - d, replace=True)])
    idx = np.concatenate([np.arange(s), extra])
    return union[idx], idx < s


def jitter_box2d(box2d: np.ndarray, ratio: float, rng: np.random.Generator) -> np.ndarray:
    """F-PointNet's 2D box perturbation: centre moved by up to ``ratio`` x (w, h), w and h scaled by 1 +- ratio."""
    x1, y1, x2, y2 = (float(v) for v in box2d)
    w, h = x2 - x1, y2 - y1
    cx = (x1 + x2) / 2 + w * ratio * rng.uniform(-1, 1)
    cy = (y1 + y2) / 2 + h * ratio * rng.uniform(-1, 1)
    h2 = h * (1 + rng.uniform(-ratio, ratio))
    w2 = w * (1 + rng.uniform(-ratio, ratio))
    return np.array([cx - w2 / 2, cy - h2 / 2, cx + w2 / 2, cy + h2 / 2])


# ----------------------------------------------------------------------------------------- one frame's candidates
@dataclass(frozen=True)
class FramePoints:
    """One frame's candidate points, ready to be cut by 2D boxes.

    Attributes:
        sparse_rect: (S, 4) float32 scan points in view (x, y, z in rect [m], reflectance), or (0, 4).
        sparse_vu: (S, 2) int64 their rounded pixels (row v, column u) in image ``cam``.
        depth_m: (H, W) float32 depth map [m] for image ``cam`` (0 = no value), or None.
        P: (3, 4) the projection matrix of image ``cam``.
        image_shape: (H, W).
        min_depth: depth-map pixels at or below this depth [m] are not points.
    """

    sparse_rect: np.ndarray
    sparse_vu: np.ndarray
    depth_m: Optional[np.ndarray]
    P: np.ndarray
    image_shape: tuple[int, int]
    min_depth: float = 0.1

    @staticmethod
    def build(calib: Calib, image_shape: tuple[int, int], scan_velo: Optional[np.ndarray] = None,
              depth_m: Optional[np.ndarray] = None, cam: int = 2, min_depth: float = 0.1) -> "FramePoints":
        """Project a scan (N, 4) velodyne and/or keep a depth map (H, W) [m] for image ``cam`` of ``image_shape``."""
        H, W = (int(v) for v in image_shape)
        if scan_velo is not None:
            scan = np.asarray(scan_velo)
            if scan.ndim != 2 or scan.shape[1] != 4:
                raise ValueError(f"a scan must be (N, 4), got {scan.shape}")
            vu, _, idx = project_velo(scan, calib, (H, W), cam, min_depth)
            pts = np.empty((idx.shape[0], 4), np.float32)
            pts[:, :3] = velo_to_rect(scan[idx], calib)
            pts[:, 3] = scan[idx, 3]
        else:
            pts, vu = np.zeros((0, 4), np.float32), np.zeros((0, 2), np.int64)
        if depth_m is not None:
            depth_m = np.asarray(depth_m, dtype=np.float32)
            if depth_m.shape != (H, W):
                raise ValueError(f"depth map must be {(H, W)} like the image, got {depth_m.shape}")
        return FramePoints(pts, vu, depth_m, np.asarray(calib.P[cam], dtype=np.float64), (H, W), min_depth)

    def sparse_in_box(self, box2d: np.ndarray) -> np.ndarray:
        """Scan points (K, 4) whose pixel lies in the box (``x1 <= u < x2``, ``y1 <= v < y2``)."""
        x1, y1, x2, y2 = box2d
        v, u = self.sparse_vu[:, 0], self.sparse_vu[:, 1]
        return self.sparse_rect[(u >= x1) & (u < x2) & (v >= y1) & (v < y2)]

    def dense_in_box(self, box2d: np.ndarray) -> np.ndarray:
        """Depth-map pixels in the box back-projected to rect, intensity ``DENSE_INTENSITY``: (K, 4) float32."""
        if self.depth_m is None:
            raise ValueError("this source needs a depth map, none was given")
        H, W = self.image_shape
        x1, y1, x2, y2 = box2d
        u0, u1 = int(np.clip(np.ceil(x1), 0, W)), int(np.clip(np.ceil(x2), 0, W))
        v0, v1 = int(np.clip(np.ceil(y1), 0, H)), int(np.clip(np.ceil(y2), 0, H))
        crop = self.depth_m[v0:v1, u0:u1]
        vv, uu = np.nonzero(crop > self.min_depth)
        out = np.empty((vv.shape[0], 4), np.float32)
        out[:, :3] = image_to_rect(uu + u0, vv + v0, crop[vv, uu], self.P)
        out[:, 3] = DENSE_INTENSITY
        return out

    def candidates(self, box2d: np.ndarray, source: str, policy: str) -> tuple[np.ndarray, np.ndarray]:
        """Candidate points of a box for a source/policy: sparse (S, 4) and depth-map (D, 4) (one may be empty)."""
        empty = np.zeros((0, 4), np.float32)
        if source == "sparse":
            return self.sparse_in_box(box2d), empty
        dense = self.dense_in_box(box2d)
        return (self.sparse_in_box(box2d), dense) if policy == "sparse_fill" else (empty, dense)


# ----------------------------------------------------------------------------------------- typed frustums
@dataclass(frozen=True)
class Frustum:
    """One frustum (a view into a :class:`FrustumSet`).

    Attributes:
        frame_id: frame number.
        type: object class name.
        box2d: (4,) the 2D box used, x1, y1, x2, y2 [px] in image_2.
        rot_angle: ``phi = pi/2 - atan2(z, x)`` of the box-centre ray [rad].
        points_rect: (N, 4) float32 x, y, z in rect [m] and intensity.
        from_sparse: (N,) bool, True for LiDAR points.
        seg_label: (N,) uint8 1 inside the 3D box, or None without ground truth.
        score: 2D detection score (1 for ground-truth boxes).
        box3d: (7,) ground truth h, w, l, x, y, z, ry (rect, bottom centre), or None.
        n_candidates: candidate points the box held before sampling (unique points in ``points_rect``).
    """

    frame_id: int
    type: str
    box2d: np.ndarray
    rot_angle: float
    points_rect: np.ndarray
    from_sparse: np.ndarray
    seg_label: Optional[np.ndarray]
    score: float
    box3d: Optional[np.ndarray]
    n_candidates: int

    @property
    def frustum_angle(self) -> float:
        """F-PointNet's stored angle ``-atan2(z, x) = rot_angle - pi/2``."""
        return self.rot_angle - np.pi / 2

    @property
    def points_frustum(self) -> np.ndarray:
        """(N, 4) float32 points rotated into the frustum frame (box-centre ray on +z), intensity kept."""
        out = self.points_rect.copy()
        out[:, :3] = rect_to_frustum(self.points_rect, self.rot_angle)
        return out


@dataclass(frozen=True)
class FrustumSet:
    """F frustums of N points each, as stacked arrays (see :class:`Frustum` for the fields).

    ``seg_label`` and ``box3d`` are None for frustums from 2D detections. ``source`` / ``policy`` say where the
    points came from.
    """

    frame_ids: np.ndarray  # (F,) int64
    types: np.ndarray  # (F,) <U16
    box2d: np.ndarray  # (F, 4) float64
    rot_angle: np.ndarray  # (F,) float64
    points_rect: np.ndarray  # (F, N, 4) float32
    from_sparse: np.ndarray  # (F, N) bool
    seg_label: Optional[np.ndarray]  # (F, N) uint8
    scores: np.ndarray  # (F,) float64
    box3d: Optional[np.ndarray]  # (F, 7) float64
    n_candidates: np.ndarray  # (F,) int64
    source: str = "sparse"
    policy: str = "pure"

    def __post_init__(self) -> None:
        # DataError, not ValueError: read_shard builds sets from a shard file's arrays and names the file
        f = self.frame_ids.shape[0]
        if self.points_rect.ndim != 3 or self.points_rect.shape[0] != f or self.points_rect.shape[2] != 4:
            raise DataError(f"points_rect must be ({f}, N, 4), got {self.points_rect.shape}")
        n = self.points_rect.shape[1]
        shapes = {"types": (self.types.shape, (f,)), "box2d": (self.box2d.shape, (f, 4)),
                  "rot_angle": (self.rot_angle.shape, (f,)), "from_sparse": (self.from_sparse.shape, (f, n)),
                  "scores": (self.scores.shape, (f,)), "n_candidates": (self.n_candidates.shape, (f,))}
        if self.seg_label is not None:
            shapes["seg_label"] = (self.seg_label.shape, (f, n))
        if self.box3d is not None:
            shapes["box3d"] = (self.box3d.shape, (f, 7))
        for name, (got, want) in shapes.items():
            if tuple(got) != want:
                raise DataError(f"frustum array {name} must be {want}, got {tuple(got)}")
        check_source(self.source, self.policy)

    def __len__(self) -> int:
        return int(self.frame_ids.shape[0])

    @property
    def n_points(self) -> int:
        return int(self.points_rect.shape[1])

    @property
    def has_labels(self) -> bool:
        return self.seg_label is not None and self.box3d is not None

    @property
    def frustum_angle(self) -> np.ndarray:
        """F-PointNet's stored angles (F,) ``-atan2(z, x) = rot_angle - pi/2``."""
        return self.rot_angle - np.pi / 2

    def depth_fill(self) -> dict[str, dict[str, Optional[float]]]:
        """Per type: how many frustums, the share of them holding depth-map points (any of the N points not from
        the scan) and, over those, the mean share of depth-map points among the N (None where undefined)."""
        out: dict[str, dict[str, Optional[float]]] = {}
        dense = ~self.from_sparse
        got = dense.any(axis=1)
        share = dense.mean(axis=1) if self.n_points else np.zeros(len(self))
        for t in np.unique(self.types):
            sel = self.types == t
            n = int(sel.sum())
            out[str(t)] = {"frustums": n, "received_share": float(got[sel].mean()) if n else None,
                           "mean_point_share": float(share[sel & got].mean()) if (sel & got).any() else None}
        return out

    def points_frustum(self) -> np.ndarray:
        """(F, N, 4) float32: points rotated into each frustum's frame, intensity kept."""
        out = self.points_rect.copy()
        if len(self):
            out[..., :3] = rect_to_frustum(self.points_rect, self.rot_angle)
        return out

    def __getitem__(self, i: int) -> Frustum:
        return Frustum(
            frame_id=int(self.frame_ids[i]), type=str(self.types[i]), box2d=self.box2d[i],
            rot_angle=float(self.rot_angle[i]), points_rect=self.points_rect[i], from_sparse=self.from_sparse[i],
            seg_label=None if self.seg_label is None else self.seg_label[i], score=float(self.scores[i]),
            box3d=None if self.box3d is None else self.box3d[i], n_candidates=int(self.n_candidates[i]),
        )

    def select(self, mask: np.ndarray) -> "FrustumSet":
        """The frustums where ``mask`` (bool (F,) or indices) holds."""
        return FrustumSet(
            self.frame_ids[mask], self.types[mask], self.box2d[mask], self.rot_angle[mask], self.points_rect[mask],
            self.from_sparse[mask], None if self.seg_label is None else self.seg_label[mask], self.scores[mask],
            None if self.box3d is None else self.box3d[mask], self.n_candidates[mask], self.source, self.policy,
        )

    @staticmethod
    def empty(n_points: int = N_POINTS, labelled: bool = True, source: str = "sparse",
              policy: str = "pure") -> "FrustumSet":
        return FrustumSet(
            np.zeros(0, np.int64), np.zeros(0, "<U16"), np.zeros((0, 4)), np.zeros(0),
            np.zeros((0, n_points, 4), np.float32), np.zeros((0, n_points), bool),
            np.zeros((0, n_points), np.uint8) if labelled else None, np.zeros(0),
            np.zeros((0, 7)) if labelled else None, np.zeros(0, np.int64), source, policy,
        )

    @staticmethod
    def from_frustums(items: Sequence[Frustum], n_points: int, labelled: bool, source: str,
                      policy: str) -> "FrustumSet":
        """Stack frustums (all with ``n_points`` points; labelled ones carry seg_label and box3d)."""
        if not items:
            return FrustumSet.empty(n_points, labelled, source, policy)
        return FrustumSet(
            frame_ids=np.array([f.frame_id for f in items], np.int64),
            types=np.array([f.type for f in items], "<U16"),
            box2d=np.stack([np.asarray(f.box2d, np.float64) for f in items]),
            rot_angle=np.array([f.rot_angle for f in items], np.float64),
            points_rect=np.stack([f.points_rect for f in items]).astype(np.float32, copy=False),
            from_sparse=np.stack([f.from_sparse for f in items]),
            seg_label=np.stack([f.seg_label for f in items]).astype(np.uint8) if labelled else None,
            scores=np.array([f.score for f in items], np.float64),
            box3d=np.stack([np.asarray(f.box3d, np.float64) for f in items]) if labelled else None,
            n_candidates=np.array([f.n_candidates for f in items], np.int64),
            source=source, policy=policy,
        )

    @staticmethod
    def concat(sets: Sequence["FrustumSet"]) -> "FrustumSet":
        """One set from several with the same N, source, policy and labelling."""
        if not sets:
            raise ValueError("nothing to concatenate")
        first = sets[0]
        for s in sets[1:]:  # sets come from shard files (read_shards): a mismatch is a DataError
            if (s.n_points, s.source, s.policy, s.has_labels) != (first.n_points, first.source, first.policy,
                                                                   first.has_labels):
                raise DataError(f"cannot concatenate frustum sets of N/source/policy/labels "
                                f"{(first.n_points, first.source, first.policy, first.has_labels)} and "
                                f"{(s.n_points, s.source, s.policy, s.has_labels)}")

        def cat(name: str) -> Optional[np.ndarray]:
            vals = [getattr(s, name) for s in sets]
            return None if vals[0] is None else np.concatenate(vals, axis=0)

        return FrustumSet(cat("frame_ids"), cat("types"), cat("box2d"), cat("rot_angle"), cat("points_rect"),
                          cat("from_sparse"), cat("seg_label"), cat("scores"), cat("box3d"), cat("n_candidates"),
                          first.source, first.policy)


# ----------------------------------------------------------------------------------------- extraction
def frustum_from_box(frame: FramePoints, box2d: np.ndarray, *, source: str, policy: str, n_points: int,
                     rng: np.random.Generator, box3d: Optional[np.ndarray] = None
                     ) -> Optional[tuple[np.ndarray, np.ndarray, Optional[np.ndarray], int, float]]:
    """Cut one box: (points_rect (N, 4), from_sparse (N,), seg_label (N,) or None, n_candidates, rot_angle).

    ``box3d`` (7,) h, w, l, x, y, z, ry labels the points inside that 3D box. None when the box holds no
    candidate point, or, with ``box3d``, no candidate inside the 3D box (F-PointNet's rule, before sampling).
    """
    sparse, dense = frame.candidates(box2d, source, policy)
    cand = np.concatenate([sparse, dense], axis=0)
    n_cand = cand.shape[0]
    if n_cand == 0:
        return None
    # Indices into ``cand`` (scan points first). With one set empty (policy "pure") the fill rule is plain
    # sampling of that set; with both (policy "sparse_fill") it is the paper's rule.
    s = sparse.shape[0]
    idx_pts, from_sparse = fill_points(np.arange(s)[:, None], s + np.arange(dense.shape[0])[:, None], n_points, rng)
    idx = idx_pts[:, 0]
    label = None
    if box3d is not None:
        b = np.asarray(box3d, dtype=np.float64)
        inside = points_in_boxes(cand[:, :3], b[None, 0:3], b[None, 3:6], b[None, 6])[0]
        if not inside.any():
            return None
        label = inside.astype(np.uint8)[idx]
    phi = float(frustum_rotation_angle(box2d, frame.P)[0])
    return cand[idx], from_sparse, label, n_cand, phi


def training_frustums(frame_id: int, frame: FramePoints, labels: Labels, *, source: str = "sparse",
                      policy: str = "pure", classes: Sequence[str] = DETECT_CLASSES, n_points: int = N_POINTS,
                      augment: int = AUGMENT_PER_BOX, jitter: float = JITTER_RATIO,
                      min_height: float = MIN_BOX_HEIGHT_PX, rng: Optional[np.random.Generator] = None
                      ) -> FrustumSet:
    """Frustums of one frame's ground-truth boxes of ``classes``: ``augment`` jittered copies per box.

    A copy is dropped when the jittered box is lower than ``min_height`` px or holds no point of its 3D box
    (among all its candidates; with more than N candidates the drawn N may, rarely, miss them all).
    With ``jitter`` 0 the copies differ only in the point sampling.
    """
    check_source(source, policy)
    rng = np.random.default_rng(0) if rng is None else rng
    items = []
    for i in range(len(labels)):
        t = str(labels.type[i])
        if t not in classes:
            continue
        box3d = np.concatenate([labels.dimensions[i], labels.location[i], [labels.rotation_y[i]]])
        for _ in range(augment):
            box = jitter_box2d(labels.bbox[i], jitter, rng) if jitter > 0 else np.asarray(labels.bbox[i], float)
            if box[3] - box[1] < min_height:
                continue
            cut = frustum_from_box(frame, box, source=source, policy=policy, n_points=n_points, rng=rng, box3d=box3d)
            if cut is None:
                continue
            pts, from_sparse, label, n_cand, phi = cut
            items.append(Frustum(int(frame_id), t, box, phi, pts, from_sparse, label, 1.0, box3d, n_cand))
    return FrustumSet.from_frustums(items, n_points, True, source, policy)


def detection_frustums(frame_id: int, frame: FramePoints, detections: RgbDetections, *, source: str = "sparse",
                       policy: str = "pure", classes: Sequence[str] = DETECT_CLASSES, n_points: int = N_POINTS,
                       min_height: float = MIN_BOX_HEIGHT_PX, min_points: int = MIN_POINTS,
                       rng: Optional[np.random.Generator] = None) -> FrustumSet:
    """Frustums of one frame's 2D detections (rows of ``detections`` for ``frame_id``; others are ignored).

    Kept: class in ``classes``, box at least ``min_height`` px high, at least ``min_points`` candidate points.
    """
    check_source(source, policy)
    rng = np.random.default_rng(0) if rng is None else rng
    items = []
    for i in np.nonzero(detections.frame_ids == int(frame_id))[0]:
        t = str(detections.classes[i])
        box = np.asarray(detections.boxes[i], dtype=np.float64)
        if t not in classes or box[3] - box[1] < min_height:
            continue
        cut = frustum_from_box(frame, box, source=source, policy=policy, n_points=n_points, rng=rng)
        if cut is None or cut[3] < min_points:
            continue
        pts, from_sparse, _, n_cand, phi = cut
        items.append(Frustum(int(frame_id), t, box, phi, pts, from_sparse, None, float(detections.scores[i]), None,
                             n_cand))
    return FrustumSet.from_frustums(items, n_points, False, source, policy)
