"""Training F-PointNet v1 on in-memory frustum sets: augmentation, class-balanced epochs, Adam with step decay,
a held-out stopping rule, checkpoints, DDP.

Weight averaging: with ``ema_decay`` > 0 an exponential moving average of the weights (decay ``min(ema_decay,
(1 + t) / (10 + t))`` at step t, a horizon of about three epochs at 0.999) is what every epoch evaluates, keeps
and exports; the trained weights themselves (``last.pt``, with the optimiser) only resume training. Measured on the
held-out street: the live weights' box accuracy swung from epoch to epoch (pedestrians 0.75 -> 0.29 between
epochs 9 and 10 at lr 2.5e-4) with systematic centre biases; the average does not.

Batch norm: after every epoch the running statistics (of the evaluated weights) are recomputed over ``bn_recompute`` training frustums
(unaugmented, a fixed subset; :func:`pipeline.torchutil.recompute_bn_statistics`), so that the eval-mode network
of every checkpoint (held-out loss, exported weights) matches its weights.

Data: the frustums are tensors in memory; each step cuts its batch from them and augments it as a whole (no
loader processes, no per-sample collation). An epoch is :func:`detection.sampling.epoch_order` (``class_balance``
p: a class of n frustums drawn with weight n^-p; 0 = every frustum once). With a held-out set (frustums of
train-split frames kept out of training), every epoch records its class-balanced held-out loss (and each
class's), training stops on a plateau of it (:mod:`detection.stopping`; ``epochs`` is the cap) and the best
epoch's weights are kept (every epoch's are on disk, ``epochs/<k>.pt``).

Augmentation (per sample, per epoch; F-PointNet's two): *flip* with probability 0.5 mirrors the frustum frame in x
(points and box centre x -> -x, heading -> pi - heading); *shift* moves points and centre along the frustum axis by
``d * clip(N(0, shift_sigma), -shift_max, shift_max)``, d the centre's distance in x-z. (F-PointNet's code writes
the clip bounds as ``0.8 d .. 1.2 d``, which turns almost every shift into +0.8 d; this is the intended
zero-mean version.) A third, for depth inputs, *fill dropout*: with probability ``fill_dropout`` a frustum that
holds depth-map points and at least ``fill_dropout_min_points`` scan points is shown as the scan alone would give it
(its scan points, drawn up to N as :func:`detection.frustum.sample_indices` draws them, their seg labels with
them), so that a detector trained on filled frustums also reads the scan's own; frustums of the scan alone are
never changed.

Optimiser: Adam, learning rate ``lr`` halved (``lr_decay``) every ``decay_every`` epochs, floored at ``min_lr``.
Checkpoints (``last.pt``, atomically, every epoch; :mod:`pipeline.torchutil`'s format with this module's ``meta``)
hold plain tensors and numbers, so they load with ``torch.load(..., weights_only=True)``. They record
``train_settings`` (the :data:`TRAIN_KEYS` of the config, plus a digest of the training frustums when known) and
their ``train_hash``; training resumes from ``last.pt`` only when its hash equals this run's and it has not
trained past ``epochs`` (:func:`pipeline.torchutil.resume_state`), otherwise it starts over. Under ``torchrun``
(``WORLD_SIZE`` > 1) the model is wrapped in DistributedDataParallel (nccl on CUDA, gloo otherwise, via
:func:`pipeline.torchutil.init_distributed`), each rank sees its shard of every epoch and loads
``batch_size // world_size`` frustums per step (``batch_size`` is the global batch), epoch losses are averaged
over ranks, and rank 0 writes the checkpoints.
"""

from __future__ import annotations

import copy
import functools
import hashlib
import logging
import os
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, Callable, Optional

import numpy as np
import torch

from detection.boxes import DETECT_CLASSES, MEAN_SIZE_LWH, angle_to_class, class_to_angle, encode_boxes, one_hot
from detection.frustum import FrustumSet, sample_indices
from detection.losses import LossWeights, Targets, fpointnet_loss
from detection.model import FPointNetV1
from detection.sampling import batches, epoch_order, rank_slice
from detection.stopping import StopDecision, plateau_decision
from pipeline import torchutil
from pipeline.errors import DataError

CHECKPOINT_VERSION = 1
_log = logging.getLogger("pipeline")


@dataclass(frozen=True)
class TrainConfig:
    """Training settings (defaults: the paper's model; pass a light width / fewer points for CPUs)."""

    width: float = 1.0
    n_points: int = 1024
    n_object_points: int = 512
    epochs: int = 200
    batch_size: int = 32
    lr: float = 1e-3
    lr_decay: float = 0.5
    decay_every: int = 20
    min_lr: float = 1e-5
    weight_decay: float = 0.0
    flip: bool = True
    shift: bool = True
    shift_sigma: float = 0.05
    shift_max: float = 0.2
    dropout: float = 0.5
    seed: int = 0
    num_workers: int = 0
    device: str = "auto"
    classes: tuple[str, ...] = DETECT_CLASSES
    class_balance: float = 0.0
    bn_recompute: int = 2048
    ema_decay: float = 0.999
    patience: int = 0
    min_delta: float = 0.0
    min_epochs: int = 1
    smooth: int = 1
    stop_on: str = "box_error"
    fill_dropout: float = 0.0
    fill_dropout_min_points: int = 5

    def lr_at(self, epoch: int) -> float:
        """Learning rate of (0-based) ``epoch``."""
        return max(self.min_lr, self.lr * self.lr_decay ** (epoch // max(1, self.decay_every)))


# The TrainConfig fields that shape the trained weights; last.pt is resumed only when they (and the frustums)
# match. Left out on purpose: ``epochs`` (the cap: more epochs on the same settings continue the run; the lr
# schedule does not depend on the total), ``patience`` / ``min_delta`` / ``min_epochs`` / ``smooth`` (when to stop
# and which epoch to keep, and ``stop_on``, the held-out measure they read; the epochs themselves are the same, and
# every epoch's weights are kept on disk), ``device`` (where the same arithmetic runs) and
# ``num_workers`` (kept for the config's sake: batches are cut from memory).
TRAIN_KEYS = ("width", "n_points", "n_object_points", "batch_size", "lr", "lr_decay", "decay_every", "min_lr",
              "weight_decay", "flip", "shift", "shift_sigma", "shift_max", "dropout", "seed", "classes",
              "class_balance", "bn_recompute", "ema_decay", "fill_dropout", "fill_dropout_min_points")


def frustum_digest(frustums: FrustumSet) -> str:
    """sha256 (16 hex digits) of the training arrays of a frustum set: points, types, boxes, labels, angles."""
    h = hashlib.sha256()
    for a in (frustums.points_rect, frustums.types, frustums.box2d, frustums.rot_angle, frustums.seg_label,
              frustums.box3d):
        if a is not None:
            a = np.ascontiguousarray(a)
            h.update(f"{a.dtype.str}{a.shape}".encode())
            h.update(a.tobytes())
    return h.hexdigest()[:16]


def training_settings(cfg: TrainConfig, data: Optional[str] = None) -> dict[str, Any]:
    """The values that shape the weights: :data:`TRAIN_KEYS` of ``cfg`` and, when given, the frustum digest."""
    values: dict[str, Any] = {k: (list(v) if isinstance(v, tuple) else v)
                              for k, v in ((k, getattr(cfg, k)) for k in TRAIN_KEYS)}
    if data is not None:
        values["frustums_sha256"] = data
    return values


class FrustumDataset:
    """Training samples of a labelled :class:`FrustumSet` as tensors: frustum-frame points, one-hot, seg label and
    box targets, augmented a batch at a time.

    Augmentation (``augment``) of the sample at position q of an epoch's order uses the q-th entries of arrays
    drawn from (seed, epoch), so an epoch is the same on any number of ranks and a frustum drawn twice in a
    class-balanced epoch gets two augmentations; call :meth:`set_epoch` before each epoch. ``ds[i]`` is sample
    i at position i (numpy arrays), as a plain epoch in file order would give it.
    """

    def __init__(self, frustums: FrustumSet, classes: tuple[str, ...] = DETECT_CLASSES, augment: bool = False,
                 cfg: TrainConfig = TrainConfig()):
        if not frustums.has_labels:
            raise DataError("training needs frustums with ground truth (seg labels and 3D boxes)")
        if len(frustums) == 0:
            raise DataError("no training frustums")
        b = frustums.box3d
        targets = encode_boxes(list(frustums.types), b[:, 0:3], b[:, 3:6], b[:, 6], frustums.rot_angle)
        self.types = np.asarray(frustums.types)
        self.points = torch.from_numpy(np.ascontiguousarray(frustums.points_frustum(), dtype=np.float32))
        self.one_hot = torch.from_numpy(np.asarray(one_hot(list(frustums.types), classes), dtype=np.float32))
        self.seg = torch.from_numpy(frustums.seg_label.astype(np.int64))
        self.from_sparse = np.asarray(frustums.from_sparse, bool)
        self.center = torch.from_numpy(targets.center.astype(np.float32))
        self.heading = class_to_angle(targets.heading_class, targets.heading_residual, wrap=False)
        self.size_class = torch.from_numpy(targets.size_class.astype(np.int64))
        self.size_residual = torch.from_numpy(targets.size_residual.astype(np.float32))
        self.augment, self.cfg, self.epoch = augment, cfg, 0
        self._draws: Optional[tuple[int, np.ndarray, np.ndarray]] = None

    def set_epoch(self, epoch: int) -> None:
        self.epoch = int(epoch)

    def __len__(self) -> int:
        return int(self.points.shape[0])

    def _augmentation(self, positions: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(flip?, shift fraction) of the epoch's positions."""
        n = len(self)
        if self._draws is None or self._draws[0] != self.epoch:
            rng = np.random.default_rng([self.cfg.seed, self.epoch, 104729])
            self._draws = (self.epoch, rng.random(n) < 0.5,
                           np.clip(rng.normal(0.0, self.cfg.shift_sigma, n), -self.cfg.shift_max, self.cfg.shift_max))
        _, flip, shift = self._draws
        pos = np.asarray(positions) % n  # a draw with replacement has as many positions as samples
        return (flip[pos] if self.cfg.flip else np.zeros(pos.size, bool)), \
            (shift[pos] if self.cfg.shift else np.zeros(pos.size))

    def _scan_only(self, indices: np.ndarray, positions: np.ndarray) -> list[tuple[int, np.ndarray]]:
        """Fill dropout of a batch: (row in the batch, N point indices of that sample's scan points) for every
        sample shown scan-only this epoch. Drawn from (seed, epoch, position), so reproducible on any rank."""
        p, k = self.cfg.fill_dropout, self.cfg.fill_dropout_min_points
        out: list[tuple[int, np.ndarray]] = []
        if p <= 0:
            return out
        n = self.points.shape[1]
        for row, (i, q) in enumerate(zip(np.asarray(indices), np.asarray(positions))):
            scan = np.flatnonzero(self.from_sparse[i])
            if scan.size == n or scan.size < k:  # nothing filled, or too few scan points to stand alone
                continue
            rng = np.random.default_rng([self.cfg.seed, self.epoch, 15485863, int(q)])
            if rng.random() < p:
                out.append((row, scan[sample_indices(scan.size, n, rng)]))
        return out

    def batch(self, indices: np.ndarray, positions: Optional[np.ndarray] = None) -> dict[str, torch.Tensor]:
        """The samples ``indices`` (B,) at epoch ``positions`` (default: the indices) as batched tensors."""
        idx = torch.as_tensor(np.asarray(indices, dtype=np.int64))
        pts = self.points[idx].clone()
        seg = self.seg[idx]  # a copy (tensor indexing), like pts
        centre = self.center[idx].clone()
        heading = self.heading[idx.numpy()].copy()
        if self.augment:
            for row, keep in self._scan_only(idx.numpy(), indices if positions is None else positions):
                pts[row], seg[row] = pts[row][keep], seg[row][keep]
            flip, shift = self._augmentation(indices if positions is None else positions)
            f = torch.from_numpy(flip)
            sign = torch.where(f, -1.0, 1.0)
            pts[..., 0] *= sign[:, None]
            centre[:, 0] *= sign
            heading = np.where(flip, np.pi - heading, heading)
            d = torch.hypot(centre[:, 0], centre[:, 2])
            s = d * torch.from_numpy(shift.astype(np.float32))
            pts[..., 2] += s[:, None]
            centre[:, 2] += s
        hcls, hres = angle_to_class(heading)
        return {"points": pts, "one_hot": self.one_hot[idx], "mask_label": seg, "center": centre,
                "heading_class": torch.from_numpy(hcls), "heading_residual": torch.from_numpy(hres.astype(np.float32)),
                "size_class": self.size_class[idx], "size_residual": self.size_residual[idx]}

    def __getitem__(self, i: int) -> dict[str, np.ndarray]:
        return {k: v[0].numpy() for k, v in self.batch(np.array([i])).items()}


def batch_targets(batch: dict[str, torch.Tensor], device: torch.device) -> Targets:
    return Targets(batch["mask_label"].to(device).long(), batch["center"].to(device).float(),
                   batch["heading_class"].to(device).long(), batch["heading_residual"].to(device).float(),
                   batch["size_class"].to(device).long(), batch["size_residual"].to(device).float())


# ----------------------------------------------------------------------------------------- checkpoints
def save_checkpoint(path: os.PathLike | str, model: torch.nn.Module, optimizer: Optional[torch.optim.Optimizer],
                    epoch: int, cfg: TrainConfig, history: list[dict], extra: Optional[dict] = None, *,
                    data: Optional[str] = None) -> Path:
    """Write a checkpoint atomically with :func:`pipeline.torchutil.save_checkpoint` (plain values in ``meta``).

    ``meta`` holds ``train_settings`` (:func:`training_settings` of ``cfg`` and ``data``, the frustum digest)
    and their ``train_hash``.
    """
    net = torchutil.unwrap(model)
    settings = training_settings(cfg, data)
    meta = {
        "kind": "fpointnet_v1", "version": CHECKPOINT_VERSION, "model_config": net.config(),
        "classes": list(cfg.classes),
        "train_config": {k: (list(v) if isinstance(v, tuple) else v) for k, v in asdict(cfg).items()},
        "train_settings": settings, "train_hash": torchutil.training_hash(settings),
        "epoch": int(epoch), "history": history, "extra": dict(extra or {}),
    }
    return torchutil.save_checkpoint(Path(path), net, meta, optimizer)


def read_checkpoint(path: os.PathLike | str, map_location: str | torch.device = "cpu") -> dict:
    """Load an F-PointNet checkpoint (``weights_only=True``); ``DataError`` naming the file when missing or bad."""
    state = torchutil.load_checkpoint(path, map_location)
    meta = state["meta"]
    missing = [k for k in ("kind", "version", "model_config", "classes", "epoch") if not isinstance(meta, dict)
               or k not in meta]
    if missing or meta.get("kind") != "fpointnet_v1":
        raise DataError(f"not an F-PointNet checkpoint (meta lacks {missing or ['kind: fpointnet_v1']})", path)
    if meta["version"] != CHECKPOINT_VERSION:
        raise DataError(f"checkpoint version {meta['version']}, expected {CHECKPOINT_VERSION}", path)
    return state


def load_model(path: os.PathLike | str, classes: tuple[str, ...] = DETECT_CLASSES,
               map_location: str | torch.device = "cpu") -> tuple[FPointNetV1, dict]:
    """Model (eval mode) and checkpoint meta from ``path``; ``DataError`` when it does not cover ``classes``."""
    state = read_checkpoint(path, map_location)
    meta = state["meta"]
    have = list(meta["classes"])
    lacking = [c for c in classes if c not in have]
    if lacking:
        raise DataError(f"checkpoint was trained for {have}, not for {lacking}", path)
    if have[: len(classes)] != list(classes):
        raise DataError(f"checkpoint class order {have} differs from {list(classes)}", path)
    try:
        model = FPointNetV1(**dict(meta["model_config"]))
    except TypeError as e:
        raise DataError(f"checkpoint model config is not F-PointNet's ({e})", path) from None
    torchutil.load_state_strict(model, state, path)
    return model.to(map_location).eval(), meta


# ----------------------------------------------------------------------------------------- loop
@dataclass
class TrainResult:
    """What a training run did: epochs trained in this call, per-epoch records, the last checkpoint, the kept model.

    ``model`` holds the weights of ``best_epoch`` (the lowest held-out loss) when a held-out set was given, else
    of the last epoch. ``data`` is the digest of the training frustums (:func:`frustum_digest`): pass it as
    ``data=`` to :func:`save_checkpoint` so that exported weights carry the same ``train_hash`` as ``last.pt``.
    """

    model: FPointNetV1
    epochs_run: int
    history: list[dict] = field(default_factory=list)
    checkpoint: Optional[Path] = None
    data: Optional[str] = None
    best_epoch: Optional[int] = None
    stop_reason: str = ""


def epoch_batches(ds: FrustumDataset, cfg: TrainConfig, env: torchutil.DistEnv, epoch: int
                  ) -> list[tuple[np.ndarray, np.ndarray]]:
    """This rank's batches of an epoch as (sample indices, epoch positions); ``cfg.batch_size`` is the global batch.

    The epoch order is :func:`detection.sampling.epoch_order` (``cfg.class_balance``); each rank takes its slice
    and cuts it into :func:`pipeline.torchutil.per_rank_batch` samples (at least 2: BatchNorm), dropping the last
    partial batch when the rank has more samples than one batch.
    """
    per_rank = torchutil.per_rank_batch(cfg.batch_size, env.world_size, min_per_rank=2)
    order = epoch_order(ds.types, cfg.class_balance, cfg.seed, epoch)
    mine = rank_slice(np.arange(order.size), env.rank, env.world_size) if env.distributed else np.arange(order.size)
    return [(order[q], q) for q in batches(mine, per_rank, drop_last=mine.size > per_rank)]


def _stop(history: list[dict], cfg: TrainConfig, holdout: bool) -> StopDecision:
    if not holdout:
        done = len(history) >= cfg.epochs
        return StopDecision(done, len(history) - 1 if history else None, "reached the cap" if done else "")
    key = STOP_MEASURES[cfg.stop_on]
    return plateau_decision([h.get(key, float("nan")) for h in history], cfg.patience, cfg.min_delta,
                            cfg.epochs, cfg.min_epochs, cfg.smooth)


#: What the stopping rule can read in an epoch's record: ``box_error`` = 1 - the class-balanced share of held-out
#: frustums whose predicted 3D box reaches the class's KITTI IoU (0.7 Car, 0.5 others) with its ground-truth box;
#: ``loss`` = the class-balanced held-out loss.
STOP_MEASURES = {"box_error": "holdout_box_error", "loss": "holdout_loss"}
BOX_IOU = {"Car": 0.7, "Pedestrian": 0.5, "Cyclist": 0.5}
"""The 3D IoU a held-out box must reach to count as found (KITTI's AP_3D thresholds)."""


def box_accuracy(model: FPointNetV1, frustums: FrustumSet, cfg: TrainConfig, device: torch.device | str = "cpu"
                 ) -> dict[str, float]:
    """Per class, the share of labelled frustums whose predicted box (eval mode, as at inference) has a 3D IoU
    with the frustum's ground-truth box of at least :data:`BOX_IOU` of its class.

    Unlike the loss, which a few boxes with a flipped heading or a far-off centre dominate, this counts boxes
    the way AP_3D does (found or not), so its plateau is AP's. The object-point draw is seeded by ``cfg.seed``.
    """
    from detection.infer import predict
    from pipeline.eval.detection import iou_3d_pairs

    pred = predict(model, frustums, batch_size=cfg.batch_size, device=device, classes=cfg.classes, seed=cfg.seed)
    b = frustums.box3d  # (F, 7) h, w, l, x, y, z, ry
    gt7 = np.concatenate([b[:, 3:6], b[:, 0:3], b[:, 6:7]], axis=1)
    pr7 = np.concatenate([pred.location, pred.dimensions, pred.rotation_y[:, None]], axis=1)
    iou = iou_3d_pairs(gt7, pr7) if len(frustums) else np.zeros(0)
    out = {}
    for c in np.unique(frustums.types):
        sel = frustums.types == c
        out[str(c)] = float((iou[sel] >= BOX_IOU.get(str(c), 0.5)).mean())
    return out


def _holdout_record(model: FPointNetV1, holdout_set: FrustumSet, cfg: TrainConfig, device: torch.device,
                    loss_weights: LossWeights) -> dict[str, float]:
    """The held-out part of an epoch's record: class-balanced loss and box error, and each class's."""
    per_class = class_losses(model, holdout_set, cfg, device, loss_weights)
    acc = box_accuracy(model, holdout_set, cfg, device)
    return {"holdout_loss": float(np.mean(list(per_class.values()))),
            **{f"holdout_{c}": v for c, v in per_class.items()},
            "holdout_box_error": 1.0 - float(np.mean(list(acc.values()))),
            **{f"holdout_box_acc_{c}": v for c, v in acc.items()}}


def epoch_checkpoint(out_dir: Path, epoch: int) -> Path:
    """The weights of one epoch: ``<out_dir>/epochs/<epoch>.pt`` (model and meta, no optimiser)."""
    return Path(out_dir) / "epochs" / f"{int(epoch):03d}.pt"


def train(train_set: FrustumSet, cfg: TrainConfig, out_dir: Optional[os.PathLike | str] = None, *,
          holdout_set: Optional[FrustumSet] = None, resume: bool = True,
          log: Optional[Callable[[str], None]] = None, loss_weights: LossWeights = LossWeights()) -> TrainResult:
    """Train F-PointNet v1 on ``train_set`` (labelled frustums) for at most ``cfg.epochs`` epochs.

    With ``holdout_set`` (labelled frustums of train-split frames kept out of ``train_set``), each epoch records
    its class-balanced held-out loss (:func:`evaluate_loss`), training stops on a plateau of it
    (:mod:`detection.stopping`, ``cfg.patience`` / ``cfg.min_delta`` / ``cfg.smooth``) and the best epoch's weights
    are returned. With ``out_dir``, writes ``out_dir/last.pt`` (with the optimiser) and ``out_dir/epochs/<k>.pt``
    (the weights) after each epoch, so that the kept epoch can be loaded whatever the rule, and, when ``resume``, resumes
    from it if it was made with the same settings and frustums (module docstring; otherwise it starts over and
    logs why). ``cfg.batch_size`` is the global batch over all ranks.
    """
    if train_set.n_points != cfg.n_points:
        raise DataError(f"training frustums hold {train_set.n_points} points, the model is set for {cfg.n_points}: "
                        "extract the frustums with n_points equal to the model's (the fill policy decides which "
                        "points, so they are not resampled here)")
    started_pg = not torch.distributed.is_initialized()
    env, device = torchutil.init_distributed(cfg.device)
    started_pg = started_pg and torch.distributed.is_initialized()
    rank, world = env.rank, env.world_size
    torch.manual_seed(cfg.seed + rank)
    try:
        ds = FrustumDataset(train_set, cfg.classes, augment=True, cfg=cfg)
        epoch_batches(ds, cfg, env, 0)  # the batch split is checked before any work
        data = frustum_digest(train_set)
        settings = training_settings(cfg, data)
        model = FPointNetV1(cfg.width, cfg.n_points, cfg.n_object_points, n_classes=len(cfg.classes),
                            mean_sizes_lwh=MEAN_SIZE_LWH, dropout=cfg.dropout).to(device)
        opt = torch.optim.Adam(model.parameters(), lr=cfg.lr, weight_decay=cfg.weight_decay)
        history: list[dict] = []
        start = 0
        ckpt = Path(out_dir) / "last.pt" if out_dir is not None else None
        state = None
        if ckpt is not None and resume:
            state = torchutil.resume_state(ckpt, torchutil.training_hash(settings), device,
                                           _log.info if rank == 0 else None, values=settings, epochs=cfg.epochs,
                                           loader=read_checkpoint)
        if state is not None:
            torchutil.load_state_strict(model, state, ckpt)
            if "optimizer" in state:
                opt.load_state_dict(state["optimizer"])
            start, history = int(state["meta"]["epoch"]) + 1, list(state["meta"].get("history", []))
            if log and rank == 0:
                log(f"resumed from {ckpt} at epoch {start}")
        holdout = holdout_set is not None and len(holdout_set) > 0
        kept, ema_steps = _ema_start(model, cfg, ckpt, start, device)
        states: dict[int, dict] = {}  # the weights of the epochs trained in this call
        if start == 0 and ckpt is not None and rank == 0:  # starting over: no epoch of another run may be kept
            for stale in (ckpt.parent / "epochs").glob("*.pt"):
                stale.unlink()
        if holdout and ckpt is not None and cfg.stop_on in STOP_MEASURES:
            _backfill_holdout(history, ckpt.parent, holdout_set, cfg, device, loss_weights)
        plain = FrustumDataset(train_set, cfg.classes, augment=False, cfg=cfg)
        bn_rng = np.random.default_rng([cfg.seed, 271828])
        bn_idx = np.sort(bn_rng.choice(len(plain), min(cfg.bn_recompute, len(plain)), replace=False))
        net = torch.nn.parallel.DistributedDataParallel(
            model, device_ids=[device.index] if device.type == "cuda" else None) if world > 1 else model
        mean_sizes = model.mean_sizes
        decision = _stop(history, cfg, holdout)
        epochs_run = 0
        epoch = start
        while not decision.stop:
            t0 = time.perf_counter()
            for g in opt.param_groups:
                g["lr"] = cfg.lr_at(epoch)
            ds.set_epoch(epoch)
            net.train()
            sums: dict[str, float] = {}
            n_batches = 0
            for idx, pos in epoch_batches(ds, cfg, env, epoch):
                batch = ds.batch(idx, pos)
                out = net(batch["points"].to(device), batch["one_hot"].to(device))
                terms = fpointnet_loss(out, batch_targets(batch, device), mean_sizes, loss_weights)
                opt.zero_grad(set_to_none=True)
                terms.total.backward()
                opt.step()
                if kept is not model:
                    _ema_update(kept, model, min(cfg.ema_decay, (1 + ema_steps) / (10 + ema_steps)))
                    ema_steps += 1
                for k, v in terms.as_floats().items():
                    sums[k] = sums.get(k, 0.0) + v
                n_batches += 1
            if cfg.bn_recompute:  # precise BN: the eval-mode network matches these weights
                torchutil.recompute_bn_statistics(
                    kept, (plain.batch(c) for c in batches(bn_idx, per_rank_samples(cfg, env), drop_last=True)),
                    functools.partial(_forward_batch, kept, device,
                                      torch.Generator(device=device).manual_seed(cfg.seed)))
            rec = {k: torchutil.all_reduce_mean(v / max(1, n_batches), device) for k, v in sums.items()}
            rec.update(epoch=epoch, lr=cfg.lr_at(epoch), seconds=time.perf_counter() - t0, batches=n_batches,
                       frustums_per_s=n_batches * per_rank_samples(cfg, env) * world / max(time.perf_counter() - t0, 1e-9))
            if holdout:
                rec.update(_holdout_record(kept, holdout_set, cfg, device, loss_weights))
            history.append(rec)
            decision = _stop(history, cfg, holdout)
            states[epoch] = {k: v.detach().clone() for k, v in kept.state_dict().items()}
            if rank == 0:
                if ckpt is not None:
                    save_checkpoint(epoch_checkpoint(ckpt.parent, epoch), kept, None, epoch, cfg, history, data=data)
                    if kept is not model:
                        torchutil.save_checkpoint(ckpt.parent / "ema.pt", kept, {"epoch": epoch, "steps": ema_steps})
                    save_checkpoint(ckpt, model, opt, epoch, cfg, history, data=data)
                if log:
                    held = (f", held-out loss {rec['holdout_loss']:.4f}, box error {rec['holdout_box_error']:.4f}"
                            if holdout else "")
                    log(f"epoch {epoch}: loss {rec.get('total', float('nan')):.4f}{held} lr {rec['lr']:.2e} "
                        f"({rec['seconds']:.1f} s, {rec['frustums_per_s']:.0f} frustums/s)")
            epoch += 1
            epochs_run += 1
        if log and rank == 0 and decision.reason:
            log(f"stopped: {decision.reason}")
        best = decision.best_epoch
        if best is not None and (best != len(history) - 1 or best not in states):
            if best in states:
                kept.load_state_dict(states[best])
            elif ckpt is not None and epoch_checkpoint(ckpt.parent, best).is_file():
                kept.load_state_dict(read_checkpoint(epoch_checkpoint(ckpt.parent, best), device)["model"])
            elif holdout or kept is not model:
                raise DataError(f"the kept epoch {best}'s weights are gone (rerun the training from scratch)",
                                epoch_checkpoint(ckpt.parent, best) if ckpt is not None else None)
        return TrainResult(kept.eval(), epochs_run, history, ckpt, data, decision.best_epoch, decision.reason)
    finally:
        if started_pg:
            torchutil.shutdown_distributed()


def _ema_start(model: FPointNetV1, cfg: TrainConfig, ckpt: Optional[Path], start: int, device: torch.device
               ) -> tuple[FPointNetV1, int]:
    """The weights an epoch evaluates and keeps, and the averaging step count: ``model`` itself without
    averaging; else its moving average, resumed from ``ema.pt`` when that belongs to the epoch before ``start``."""
    if cfg.ema_decay <= 0:
        return model, 0
    ema = copy.deepcopy(model)
    for p in ema.parameters():
        p.requires_grad_(False)
    path = ckpt.parent / "ema.pt" if ckpt is not None else None
    if start > 0 and path is not None and path.is_file():
        state = torchutil.load_checkpoint(path, device)
        if int(state["meta"].get("epoch", -1)) == start - 1:
            torchutil.load_state_strict(ema, state, path)
            return ema, int(state["meta"].get("steps", 0))
        _log.info("%s belongs to another epoch: the average starts again from the resumed weights", path)
    return ema, 0


@torch.no_grad()
def _ema_update(ema: torch.nn.Module, model: torch.nn.Module, decay: float) -> None:
    """ema = decay * ema + (1 - decay) * model, parameter by parameter (BN statistics are recomputed per epoch)."""
    for pe, p in zip(ema.parameters(), model.parameters()):
        pe.mul_(decay).add_(p.detach(), alpha=1.0 - decay)


def _forward_batch(model: FPointNetV1, device: torch.device, gen: torch.Generator, batch: dict):
    return model(batch["points"].to(device), batch["one_hot"].to(device), generator=gen)


def _backfill_holdout(history: list[dict], out_dir: Path, holdout_set: FrustumSet, cfg: TrainConfig,
                      device: torch.device, loss_weights: LossWeights) -> None:
    """Give resumed epochs that lack the stopping rule's measure (trained before it existed) their held-out
    record, from their weights on disk (``epochs/<k>.pt``); epochs without weights keep NaN (never improve)."""
    key = STOP_MEASURES[cfg.stop_on]
    for rec in history:
        if key in rec:
            continue
        path = epoch_checkpoint(out_dir, int(rec["epoch"]))
        if path.is_file():
            model, _ = load_model(path, cfg.classes, map_location=device)
            rec.update(_holdout_record(model, holdout_set, cfg, device, loss_weights))


def per_rank_samples(cfg: TrainConfig, env: torchutil.DistEnv) -> int:
    """Frustums per step on one rank (:func:`pipeline.torchutil.per_rank_batch` of the global batch)."""
    return torchutil.per_rank_batch(cfg.batch_size, env.world_size, min_per_rank=2)


def evaluate_loss(model: FPointNetV1, frustums: FrustumSet, cfg: TrainConfig, device: torch.device | str = "cpu",
                  loss_weights: LossWeights = LossWeights()) -> float:
    """Class-balanced total loss of labelled frustums in eval mode: the mean of :func:`class_losses`."""
    return float(np.mean(list(class_losses(model, frustums, cfg, device, loss_weights).values())))


@torch.no_grad()
def class_losses(model: FPointNetV1, frustums: FrustumSet, cfg: TrainConfig, device: torch.device | str = "cpu",
                 loss_weights: LossWeights = LossWeights()) -> dict[str, float]:
    """Mean total loss of each class's labelled frustums in eval mode (no augmentation), in batches of
    ``cfg.batch_size``. The object-point draw of batch j of a class is seeded by (``cfg.seed``, j): the same
    frustums give the same losses on every call."""
    ds = FrustumDataset(frustums, cfg.classes, augment=False, cfg=cfg)
    was = model.training
    model.eval()
    device = torch.device(device)
    per_class = {}
    for c in np.unique(ds.types):
        idx = np.nonzero(ds.types == c)[0]
        total = 0.0
        for j, chunk in enumerate(batches(idx, cfg.batch_size, drop_last=False)):
            batch = ds.batch(chunk)
            gen = torch.Generator(device=device).manual_seed(cfg.seed * 100003 + j)
            out = model(batch["points"].to(device), batch["one_hot"].to(device), generator=gen)
            total += float(fpointnet_loss(out, batch_targets(batch, device), model.mean_sizes,
                                          loss_weights).total) * chunk.size
        per_class[str(c)] = total / idx.size
    model.train(was)
    return per_class
