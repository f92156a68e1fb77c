"""Training F-PointNet v1 on in-memory frustum sets: augmentation, Adam with step decay, checkpoints, DDP.

Augmentation (per sample, per epoch; F-PointNet's two): *flip* with probability 0.5 mirrors the frustum frame in x
(points and box centre x -> -x, heading -> pi - heading); *shift* moves points and centre along the frustum axis by
``d * clip(N(0, shift_sigma), -shift_max, shift_max)``, d the centre's distance in x-z. (F-PointNet's code writes
the clip bounds as ``0.8 d .. 1.2 d``, which turns almost every shift into +0.8 d; this is the intended
zero-mean version.)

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

import hashlib
import logging
import os
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, Callable, Optional

import numpy as np
import torch
from torch.utils.data import DataLoader, Dataset
from torch.utils.data.distributed import DistributedSampler

from detection.boxes import DETECT_CLASSES, MEAN_SIZE_LWH, angle_to_class, class_to_angle, encode_boxes, one_hot
from detection.frustum import FrustumSet
from detection.losses import LossWeights, Targets, fpointnet_loss
from detection.model import FPointNetV1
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

    def lr_at(self, epoch: int) -> float:
        """Learning rate of (0-based) ``epoch``."""
        return max(self.min_lr, self.lr * self.lr_decay ** (epoch // max(1, self.decay_every)))


# The TrainConfig fields that shape the trained weights; last.pt is resumed only when they (and the frustums)
# match. Left out on purpose: ``epochs`` (more epochs on the same settings continue the run; the lr schedule does
# not depend on the total), ``device`` (where the same arithmetic runs) and ``num_workers`` (loader processes;
# augmentation is seeded per (seed, epoch, sample)).
TRAIN_KEYS = ("width", "n_points", "n_object_points", "batch_size", "lr", "lr_decay", "decay_every", "min_lr",
              "weight_decay", "flip", "shift", "shift_sigma", "shift_max", "dropout", "seed", "classes")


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


class FrustumDataset(Dataset):
    """Training samples of a labelled :class:`FrustumSet`: frustum-frame points, one-hot, seg label, box targets.

    ``augment`` applies flip / shift with a generator seeded by (seed, epoch, index), so an epoch is
    reproducible on any number of ranks; call :meth:`set_epoch` before each epoch.
    """

    def __init__(self, frustums: FrustumSet, classes: tuple[str, ...] = DETECT_CLASSES, augment: bool = False,
                 cfg: TrainConfig = TrainConfig()):
        if not frustums.has_labels:
            raise DataError("training needs frustums with ground truth (seg labels and 3D boxes)")
        if len(frustums) == 0:
            raise DataError("no training frustums")
        self.points = frustums.points_frustum()
        self.one_hot = one_hot(list(frustums.types), classes)
        self.seg = frustums.seg_label.astype(np.int64)
        b = frustums.box3d
        self.targets = encode_boxes(list(frustums.types), b[:, 0:3], b[:, 3:6], b[:, 6], frustums.rot_angle)
        self.heading = class_to_angle(self.targets.heading_class, self.targets.heading_residual, wrap=False)
        self.augment, self.cfg, self.epoch = augment, cfg, 0

    def set_epoch(self, epoch: int) -> None:
        self.epoch = int(epoch)

    def __len__(self) -> int:
        return int(self.points.shape[0])

    def __getitem__(self, i: int) -> dict[str, np.ndarray]:
        pts = self.points[i].copy()
        centre = self.targets.center[i].copy()
        heading = float(self.heading[i])
        if self.augment:
            rng = np.random.default_rng([self.cfg.seed, self.epoch, i])
            if self.cfg.flip and rng.random() < 0.5:
                pts[:, 0] *= -1
                centre[0] *= -1
                heading = np.pi - heading
            if self.cfg.shift:
                d = float(np.hypot(centre[0], centre[2]))
                s = d * float(np.clip(rng.normal(0, self.cfg.shift_sigma), -self.cfg.shift_max, self.cfg.shift_max))
                pts[:, 2] += s
                centre[2] += s
        hcls, hres = angle_to_class(np.array([heading]))
        return {
            "points": pts.astype(np.float32), "one_hot": self.one_hot[i], "mask_label": self.seg[i],
            "center": centre.astype(np.float32), "heading_class": hcls[0], "heading_residual": np.float32(hres[0]),
            "size_class": self.targets.size_class[i], "size_residual": self.targets.size_residual[i].astype(np.float32),
        }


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
    """What a training run did: epochs trained in this call, per-epoch mean losses, the last checkpoint.

    ``data`` is the digest of the training frustums (:func:`frustum_digest`): pass it as ``data=`` to
    :func:`save_checkpoint` so that exported weights carry the same ``train_hash`` as ``last.pt``.
    """

    model: FPointNetV1
    epochs_run: int
    history: list[dict] = field(default_factory=list)
    checkpoint: Optional[Path] = None
    data: Optional[str] = None


def make_loader(ds: Dataset, cfg: TrainConfig, env: torchutil.DistEnv) -> tuple[DataLoader, Optional[DistributedSampler]]:
    """The training loader of this rank: ``cfg.batch_size`` is the global batch, split over ``env.world_size``.

    Each rank loads :func:`pipeline.torchutil.per_rank_batch` frustums per step (at least 2: BatchNorm); the last
    partial batch is dropped when the rank has more samples than one batch.
    """
    batch = torchutil.per_rank_batch(cfg.batch_size, env.world_size, min_per_rank=2)
    sampler = DistributedSampler(ds, env.world_size, env.rank, shuffle=True, seed=cfg.seed, drop_last=False) \
        if env.distributed else None
    per_rank = len(sampler) if sampler is not None else len(ds)
    gen = torch.Generator().manual_seed(cfg.seed)
    loader = DataLoader(ds, batch_size=batch, shuffle=sampler is None, sampler=sampler, drop_last=per_rank > batch,
                        num_workers=cfg.num_workers, generator=gen)
    return loader, sampler


def train(train_set: FrustumSet, cfg: TrainConfig, out_dir: Optional[os.PathLike | str] = None, *,
          val_set: Optional[FrustumSet] = None, resume: bool = True,
          log: Optional[Callable[[str], None]] = None, loss_weights: LossWeights = LossWeights()) -> TrainResult:
    """Train F-PointNet v1 on ``train_set`` (labelled frustums) for ``cfg.epochs`` epochs.

    With ``out_dir``, writes ``out_dir/last.pt`` after each epoch and, when ``resume``, resumes from it if it was
    made with the same settings and frustums (module docstring; otherwise it starts over and logs why). With
    ``val_set`` (labelled), each epoch's history also holds the mean validation loss (eval mode, no augmentation).
    ``cfg.batch_size`` is the global batch over all ranks.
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
        loader, sampler = make_loader(ds, cfg, env)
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
        net = torch.nn.parallel.DistributedDataParallel(
            model, device_ids=[device.index] if device.type == "cuda" else None) if world > 1 else model
        mean_sizes = model.mean_sizes
        for epoch in range(start, cfg.epochs):
            t0 = time.perf_counter()
            for g in opt.param_groups:
                g["lr"] = cfg.lr_at(epoch)
            ds.set_epoch(epoch)
            if sampler is not None:
                sampler.set_epoch(epoch)
            net.train()
            sums: dict[str, float] = {}
            n_batches = 0
            for batch in loader:
                if batch["points"].shape[0] < 2:  # BatchNorm needs two samples
                    continue
                out = net(batch["points"].to(device), batch["one_hot"].to(device))
                terms = fpointnet_loss(out, batch_targets(batch, device), mean_sizes, loss_weights)
                opt.zero_grad(set_to_none=True)
                terms.total.backward()
                opt.step()
                for k, v in terms.as_floats().items():
                    sums[k] = sums.get(k, 0.0) + v
                n_batches += 1
            rec = {k: torchutil.all_reduce_mean(v / max(1, n_batches), device) for k, v in sums.items()}
            rec.update(epoch=epoch, lr=cfg.lr_at(epoch), seconds=time.perf_counter() - t0, batches=n_batches)
            if val_set is not None:
                rec["val_total"] = evaluate_loss(model, val_set, cfg, device, loss_weights)
            history.append(rec)
            if rank == 0:
                if ckpt is not None:
                    save_checkpoint(ckpt, model, opt, epoch, cfg, history, data=data)
                if log:
                    log(f"epoch {epoch}: loss {rec.get('total', float('nan')):.4f} lr {rec['lr']:.2e} "
                        f"({rec['seconds']:.1f} s)")
        return TrainResult(model.eval(), cfg.epochs - start, history, ckpt, data)
    finally:
        if started_pg:
            torchutil.shutdown_distributed()


@torch.no_grad()
def evaluate_loss(model: FPointNetV1, frustums: FrustumSet, cfg: TrainConfig, device: torch.device | str = "cpu",
                  loss_weights: LossWeights = LossWeights()) -> float:
    """Mean total loss of labelled frustums in eval mode (no augmentation), batches of ``cfg.batch_size``."""
    ds = FrustumDataset(frustums, cfg.classes, augment=False, cfg=cfg)
    was = model.training
    model.eval()
    total, n = 0.0, 0
    for batch in DataLoader(ds, batch_size=cfg.batch_size, shuffle=False):
        out = model(batch["points"].to(device), batch["one_hot"].to(device))
        b = batch["points"].shape[0]
        total += float(fpointnet_loss(out, batch_targets(batch, torch.device(device)), model.mean_sizes,
                                      loss_weights).total) * b
        n += b
    model.train(was)
    return total / max(1, n)
