"""Speed of the evaluators: KITTI object AP on 3769 synthetic frames, devkit depth metrics on 1000 frames.

Figures:
    eval_detection_s_3769_frames: seconds for :func:`pipeline.eval.detection.evaluate_detection` (all classes,
        difficulties and metrics, R40 and R11 together) on 3769 frames of synthetic ground truth and detections
        generated in memory with a fixed seed (generation not timed).
    eval_depth_s_1000_frames: seconds for :func:`pipeline.eval.depth.evaluate_depth` (hole filling + metrics)
        on 1000 frames of 1216 x 352 (predictions with 2 % holes, ground truth about 15 % dense), arrays in
        memory (PNG decoding not timed).
"""

from __future__ import annotations

import itertools
import time

import numpy as np

from pipeline.kitti.files import Labels
from pipeline.kitti.geometry import box_corners, box_to_image_bbox, observation_angle

# A typical KITTI P2 (2011_09_26 rectification) and image size.
P2 = np.array([[721.5377, 0.0, 609.5593, 44.85728], [0.0, 721.5377, 172.854, 0.2163791],
               [0.0, 0.0, 1.0, 0.002745884]])
IMAGE_WH = (1242, 375)

_CLASSES = ["Car", "Van", "Truck", "Pedestrian", "Person_sitting", "Cyclist", "Misc", "DontCare"]
_CLASS_P = np.array([0.58, 0.06, 0.02, 0.15, 0.02, 0.07, 0.02, 0.08])
_SIZE_HWL = {"Car": (1.53, 1.63, 3.88), "Van": (2.2, 1.9, 5.1), "Truck": (3.2, 2.6, 10.0),
             "Pedestrian": (1.76, 0.66, 0.84), "Person_sitting": (1.27, 0.59, 0.8), "Cyclist": (1.74, 0.6, 1.76),
             "Misc": (1.9, 1.5, 3.0)}


def _project(dims, loc, ry):
    """Clipped 2D boxes and truncation of 3D boxes (all in front of the camera)."""
    raw = box_to_image_bbox(box_corners(dims, loc, ry), P2)
    w, h = IMAGE_WH
    clip = np.column_stack([np.clip(raw[:, 0], 0, w - 1), np.clip(raw[:, 1], 0, h - 1),
                            np.clip(raw[:, 2], 0, w - 1), np.clip(raw[:, 3], 0, h - 1)])
    area = (raw[:, 2] - raw[:, 0]) * (raw[:, 3] - raw[:, 1])
    carea = np.maximum(clip[:, 2] - clip[:, 0], 0) * np.maximum(clip[:, 3] - clip[:, 1], 0)
    trunc = np.clip(1.0 - carea / np.maximum(area, 1e-9), 0.0, 1.0)
    return clip, trunc


def _labels(types, trunc, occ, alpha, bbox, dims, loc, ry, score=None) -> Labels:
    r2 = lambda a: np.round(np.asarray(a, float), 2)  # noqa: E731 (KITTI files carry 2 decimals)
    return Labels(type=np.asarray(types, "<U16"), truncated=r2(trunc), occluded=np.asarray(occ, np.int64),
                  alpha=r2(alpha), bbox=r2(bbox).reshape(-1, 4), dimensions=r2(dims).reshape(-1, 3),
                  location=r2(loc).reshape(-1, 3), rotation_y=r2(ry),
                  score=None if score is None else np.round(np.asarray(score, float), 4))


def synthetic_detection_frames(n_frames: int, seed: int = 0) -> tuple[list[Labels], list[Labels]]:
    """KITTI-like ground truth (with Van, Person_sitting, DontCare, occlusion, truncation) and noisy detections
    (misses, duplicates, false positives, scores), ``n_frames`` frames, deterministic for a seed."""
    rng = np.random.default_rng(seed)
    gts, dets = [], []
    for _ in range(n_frames):
        n = int(min(rng.poisson(7), 20))
        types = rng.choice(_CLASSES, size=n, p=_CLASS_P)
        obj = types != "DontCare"
        no = int(obj.sum())
        z = rng.uniform(4, 70, no)
        loc = np.column_stack([rng.uniform(-0.6, 0.6, no) * z, rng.normal(1.65, 0.1, no), z])
        dims = np.array([_SIZE_HWL[t] for t in types[obj]]).reshape(-1, 3) * rng.normal(1, 0.05, (no, 3))
        ry = rng.uniform(-np.pi, np.pi, no)
        bbox_o, trunc_o = _project(dims, loc, ry)
        occ_o = rng.choice(4, size=no, p=[0.5, 0.3, 0.15, 0.05])
        alpha_o = observation_angle(loc, ry)
        # DontCare regions: image boxes with the devkit's placeholder 3D fields
        nd = n - no
        x1 = rng.uniform(0, IMAGE_WH[0] - 60, nd)
        y1 = rng.uniform(140, 220, nd)
        dc_box = np.column_stack([x1, y1, x1 + rng.uniform(10, 60, nd), y1 + rng.uniform(8, 30, nd)])
        g = _labels(np.concatenate([types[obj], types[~obj]]),
                    np.concatenate([trunc_o, -np.ones(nd)]), np.concatenate([occ_o, -np.ones(nd, np.int64)]),
                    np.concatenate([alpha_o, -10 * np.ones(nd)]), np.concatenate([bbox_o, dc_box]),
                    np.concatenate([dims, -np.ones((nd, 3))]), np.concatenate([loc, -1000 * np.ones((nd, 3))]),
                    np.concatenate([ry, -10 * np.ones(nd)]))
        gts.append(g)
        # detections: hits with noise (plus duplicates), class confusions, false positives
        found = rng.random(no) < np.where(np.isin(types[obj], ["Car", "Van"]), 0.85, 0.6)
        k = np.nonzero(found)[0]
        k = np.concatenate([k, k[rng.random(k.size) < 0.1]])
        d_loc = loc[k] + rng.normal(0, 1, (k.size, 3)) * np.array([0.1, 0.03, 0.2]) * (loc[k, 2:3] / 30 + 0.1)
        d_dims = dims[k] * rng.normal(1, 0.03, (k.size, 3))
        d_ry = ry[k] + rng.normal(0, 0.08, k.size)
        d_types = types[obj][k].copy()
        d_types[d_types == "Van"] = "Car"
        d_types[d_types == "Person_sitting"] = "Pedestrian"
        swap = rng.random(k.size) < 0.05
        d_types[swap] = rng.choice(["Car", "Pedestrian", "Cyclist"], size=int(swap.sum()))
        nf = int(rng.poisson(2))
        fz = rng.uniform(5, 60, nf)
        f_loc = np.column_stack([rng.uniform(-0.5, 0.5, nf) * fz, rng.normal(1.65, 0.1, nf), fz])
        f_types = rng.choice(["Car", "Pedestrian", "Cyclist"], size=nf, p=[0.6, 0.25, 0.15])
        f_dims = np.array([_SIZE_HWL[t] for t in f_types]).reshape(-1, 3)
        all_loc = np.concatenate([d_loc, f_loc])
        all_dims = np.concatenate([d_dims, f_dims])
        all_ry = np.concatenate([d_ry, rng.uniform(-np.pi, np.pi, nf)])
        d_box, _ = _project(all_dims, all_loc, all_ry)
        d_box = d_box + rng.normal(0, 2.0, d_box.shape)
        score = np.concatenate([np.clip(rng.normal(0.75, 0.2, k.size), 0.01, 1.0), rng.uniform(0.0, 0.7, nf)])
        m = all_loc.shape[0]
        dets.append(_labels(np.concatenate([d_types, f_types]), np.zeros(m), np.zeros(m, np.int64),
                            observation_angle(all_loc, all_ry), d_box, all_dims, all_loc, all_ry, score))
    return gts, dets


def synthetic_depth_pool(n: int = 8, size_wh: tuple[int, int] = (1216, 352), seed: int = 0):
    """``n`` (pred_m, gt_m) pairs: smooth dense predictions with 2 % holes, ground truth ~15 % dense."""
    rng = np.random.default_rng(seed)
    w, h = size_wh
    v = np.linspace(0, 1, h)[:, None]
    pool = []
    for _ in range(n):
        base = (80.0 - 75.0 * v) * (1 + 0.1 * np.sin(np.linspace(0, 6, w))[None, :])
        gt = np.where(rng.random((h, w)) < 0.15, base * rng.normal(1, 0.01, (h, w)), 0.0).astype(np.float32)
        gt[: h // 3] = 0
        pred = (base * rng.normal(1, 0.03, (h, w))).astype(np.float32)
        pred[rng.random((h, w)) < 0.02] = 0
        pool.append((pred, gt))
    return pool


def measure() -> dict:
    from pipeline.eval.depth import evaluate_depth
    from pipeline.eval.detection import evaluate_detection

    gts, dets = synthetic_detection_frames(3769, seed=0)
    t0 = time.perf_counter()
    evaluate_detection(gts, dets)
    t_det = time.perf_counter() - t0

    pool = synthetic_depth_pool()
    frames = ((f"{i:06d}", *pool[i % len(pool)]) for i in itertools.count())
    t0 = time.perf_counter()
    evaluate_depth(itertools.islice(frames, 1000))
    t_depth = time.perf_counter() - t0
    return {"eval_detection_s_3769_frames": round(t_det, 3), "eval_depth_s_1000_frames": round(t_depth, 3)}
