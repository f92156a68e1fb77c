"""Training of the DenseLiDAR unit (paper section III-C), single process or under ``torchrun`` with DDP.

Per epoch every training frame gives ``crops_per_frame`` random crops (new crops and flips each epoch); Adam with
the paper's schedule (``lr`` for ``lr_hold_epochs`` epochs, then halved every ``lr_step_epochs``). After every
epoch the BN running statistics are recomputed over a fixed subset of that epoch's crops (precise BN,
``bn_recompute_batches``) and, with ``holdout_drives``, the unit is scored on held-out train frames as at
inference (the learning curve in ``loss.csv``; the pseudo depth's score on them in ``holdout_pseudo.json``). After every epoch the
rank-0 process writes ``last.pt`` (model, optimiser, epoch) and appends to ``loss.csv``; at the end ``model.pt``
holds the weights and the settings needed to rebuild the unit.

Resume rule (:func:`pipeline.torchutil.resume_state`): both files record ``train_settings`` (the config's
:data:`~pipeline.config.completion.COMPLETION_TRAIN_KEYS`, the seed and a digest of the training frame names)
and their ``train_hash``; a ``last.pt`` is resumed only when its hash equals this run's and it has not trained
past ``epochs``, otherwise training starts over. ``batch_size`` is the global batch (each of ``world_size``
ranks loads ``batch_size // world_size``).

Frame sources: what the frames are, how they become training crops and how the held-out frames are scored is
the ``source`` of :func:`train_completion` (:class:`KittiFrames` by default: KITTI depth-completion frames, the
devkit's errors in mm). The indoor study passes its own (:mod:`pipeline.completion.indoor_train`); the loop
itself (model, optimiser, schedule, precise BN, checkpoints, resume rule) is the same for both.
"""

from __future__ import annotations

import csv
import hashlib
import logging
import math
import time
from dataclasses import asdict, dataclass, replace
from pathlib import Path
from typing import Any, Callable, Optional, Protocol, Sequence

import numpy as np
import torch
from torch.utils.data import DataLoader, DistributedSampler

from pipeline.completion.dataset import CompletionCrops, load_frame, prepare_inputs
from pipeline.completion.losses import total_loss
from pipeline.completion.model import Switches, build_dcu, count_parameters
from pipeline.config.completion import COMPLETION_TRAIN_KEYS, CompletionConfig
from pipeline.fsutil import atomic_path
from pipeline.kitti.layouts import DepthFrame
from pipeline.torchutil import (
    all_reduce_mean,
    autocast,
    barrier,
    init_distributed,
    load_state_strict,
    per_rank_batch,
    recompute_bn_statistics,
    resume_state,
    save_checkpoint,
    seed_everything,
    training_hash,
    unwrap,
)

_log = logging.getLogger("pipeline")
LOSS_BASE_COLUMNS = ("epoch", "lr", "loss", "l_depth", "l_grad", "l_ssim", "seconds", "wall_s")
LOSS_COLUMNS = LOSS_BASE_COLUMNS + ("holdout_rmse_mm", "holdout_mae_mm", "holdout_irmse_per_km")
"""``loss.csv``'s columns with the default (KITTI) source; another source puts its own held-out columns last."""


def lr_at_epoch(cfg: CompletionConfig, epoch: int) -> float:
    """Learning rate of 0-based ``epoch``: ``lr`` until ``lr_hold_epochs``, then halved every ``lr_step_epochs``."""
    if epoch < cfg.lr_hold_epochs:
        return cfg.lr
    return cfg.lr * 0.5 ** ((epoch - cfg.lr_hold_epochs) // cfg.lr_step_epochs + 1)


@dataclass(frozen=True)
class TrainResult:
    """Where the weights went and how training ended: the last epoch's mean loss and the training seconds of
    every epoch of the run (a resumed run counts the logged ones too; NaN loss when no epoch was ever logged).

    ``train_hash`` is the hash of the run's training settings, as recorded in ``model.pt``'s meta.
    """

    weights: Path
    epochs: int
    final_loss: float
    parameters: int
    seconds: float
    train_hash: str = ""


def training_settings(cfg: CompletionConfig, seed: int, frame_names: Sequence[str]) -> dict[str, Any]:
    """The values that shape the trained weights: the training keys, the seed and the training frames.

    ``frame_names`` are the frames actually trained on (after ``max_train_frames``); they enter as their count
    and a sha256 of the names in order (16 hex digits), so the meta stays small on KITTI's 86k frames.
    """
    names = "\n".join(frame_names).encode()
    return {**{k: getattr(cfg, k) for k in COMPLETION_TRAIN_KEYS}, "seed": int(seed),
            "frames": len(frame_names), "frames_sha256": hashlib.sha256(names).hexdigest()[:16]}


def checkpoint_meta(cfg: CompletionConfig, model: torch.nn.Module, epoch: int, seed: int, data: str,
                    settings: Optional[dict[str, Any]] = None) -> dict:
    """Everything a checkpoint records besides tensors: the unit's hyper-parameters and how it was trained.

    With ``settings`` (:func:`training_settings`), also ``train_settings`` and their ``train_hash``.
    """
    meta = {**unwrap(model).hparams, "rectification": cfg.rectification,
            "rectify_threshold_m": cfg.rectify_threshold_m, "structural_loss": cfg.structural_loss,
            "min_depth_m": cfg.min_depth_m,
            "epoch": epoch, "seed": seed, "data": data, "config": asdict(cfg)}
    if settings is not None:
        meta.update(train_settings=dict(settings), train_hash=training_hash(settings))
    return meta


def split_holdout(frames: Sequence[DepthFrame], drives: int) -> tuple[list[DepthFrame], list[DepthFrame]]:
    """(training frames, held-out frames): the frames of the last ``drives`` drives (sorted by name) are held out.

    A frame's drive is the part of its name before the first ``/`` (``<drive>/<frame>``). DataError when
    holding out would leave no drive to train on.
    """
    frames = list(frames)
    if drives <= 0:
        return frames, []
    names = sorted({f.name.split("/", 1)[0] for f in frames})
    if len(names) <= drives:
        from pipeline.errors import DataError

        raise DataError(f"holdout_drives {drives} leaves nothing to train on: the train split has {len(names)} drive(s)")
    held = set(names[-drives:])
    return ([f for f in frames if f.name.split("/", 1)[0] not in held],
            [f for f in frames if f.name.split("/", 1)[0] in held])


def evenly_spaced(items: Sequence, n: int) -> list:
    """``n`` items spread evenly over ``items`` (all of them when there are at most ``n``)."""
    if len(items) <= n:
        return list(items)
    return [items[int(round(i * (len(items) - 1) / (n - 1)))] for i in range(n)] if n > 1 else [items[0]]


def holdout_errors(frames: Sequence[DepthFrame], predict: Callable[[Any], Any], rectification: bool = True,
                   rectify_threshold_m: float = 1.0) -> dict[str, float]:
    """KITTI devkit RMSE / MAE [mm] and iRMSE [1/km] of ``predict`` (prepared inputs -> (H, W) depth [m]) on full
    held-out frames, per frame and averaged; NaN without frames."""
    from pipeline.eval.depth import depth_errors

    if not frames:
        return {"rmse_mm": math.nan, "mae_mm": math.nan, "irmse_per_km": math.nan}
    reps = []
    for f in frames:
        rgb, sparse, gt = load_frame(f)
        inputs = prepare_inputs(rgb, sparse, gt, rectification=rectification, rectify_threshold_m=rectify_threshold_m)
        reps.append(depth_errors(predict(inputs), gt, fill=True).as_report())
    return {k: float(sum(r[k] for r in reps) / len(reps)) for k in ("rmse_mm", "mae_mm", "irmse_per_km")}


def model_holdout_errors(model: torch.nn.Module, meta: dict, frames: Sequence[DepthFrame], device: torch.device
                         ) -> dict[str, float]:
    """:func:`holdout_errors` of the unit as at inference (BN folded, the floor of ``meta`` applied)."""
    from pipeline.completion.infer import Completer

    if not frames:
        return holdout_errors(frames, lambda i: i.pseudo)
    completer = Completer(unwrap(model), meta, device=str(device))
    return holdout_errors(frames, lambda i: completer.predict(i)[0], completer.rectification,
                          completer.rectify_threshold_m)


@dataclass(frozen=True)
class HoldoutCurve:
    """How ``loss.png`` draws the held-out learning curve: its ``loss.csv`` column, the key of the pseudo depth's
    value in ``holdout_pseudo.json``, the axis label, the curve's label (empty: the trained unit's name from its
    switches, :attr:`Switches.label`) and the pseudo line's label format."""

    column: str = "holdout_rmse_mm"
    baseline_key: str = "rmse_mm"
    ylabel: str = "RMSE on held-out train drives [mm]"
    label: str = ""
    baseline_format: str = "pseudo depth ({:.0f} mm)"


class FrameSource(Protocol):
    """What :func:`train_completion` asks of its frames (see :class:`KittiFrames`, the default).

    ``holdout_columns`` are the held-out columns of ``loss.csv`` (the keys of :meth:`model_errors`, in order, each
    with a ``holdout_`` prefix); ``curve`` how ``loss.png`` draws them. Frames need a ``name``.
    """

    holdout_columns: Sequence[str]
    curve: HoldoutCurve

    def split(self, frames: Sequence[Any], cfg: CompletionConfig) -> tuple[list, list]: ...

    def settings(self, cfg: CompletionConfig, seed: int, frames: Sequence[Any]) -> dict[str, Any]: ...

    def meta(self) -> dict[str, Any]: ...

    def crops(self, frames: Sequence[Any], cfg: CompletionConfig, seed: int,
              progress: bool) -> torch.utils.data.Dataset: ...

    def pseudo_errors(self, frames: Sequence[Any], cfg: CompletionConfig) -> dict[str, float]: ...

    def model_errors(self, model: torch.nn.Module, meta: dict, frames: Sequence[Any],
                     device: torch.device) -> dict[str, float]: ...

    def describe_pseudo(self, n: int, ref: dict[str, float]) -> str: ...

    def describe_model(self, held: dict[str, float]) -> str: ...


class KittiFrames:
    """The default frame source of :func:`train_completion`: KITTI depth-completion frames (``DepthFrame``).

    Held out: the frames of the last ``holdout_drives`` drives (``holdout_eval_frames`` of them scored), with the
    KITTI devkit's RMSE / MAE [mm] and iRMSE [1/km]; crops: :class:`CompletionCrops` (the paper's, below
    ``top_crop``); the training settings: :func:`training_settings`.
    """

    holdout_columns = LOSS_COLUMNS[len(LOSS_BASE_COLUMNS):]
    curve = HoldoutCurve()

    def split(self, frames: Sequence[DepthFrame], cfg: CompletionConfig) -> tuple[list, list]:
        """(frames to train on, held-out frames to score)."""
        frames, held_out = split_holdout(frames, cfg.holdout_drives)
        frames = frames[: cfg.max_train_frames] if cfg.max_train_frames else frames
        return frames, evenly_spaced(held_out, cfg.holdout_eval_frames)

    def settings(self, cfg: CompletionConfig, seed: int, frames: Sequence[DepthFrame]) -> dict[str, Any]:
        return training_settings(cfg, seed, [f.name for f in frames])

    def meta(self) -> dict[str, Any]:
        """What the checkpoints record besides :func:`checkpoint_meta` (nothing for KITTI)."""
        return {}

    def crops(self, frames: Sequence[DepthFrame], cfg: CompletionConfig, seed: int,
              progress: bool) -> torch.utils.data.Dataset:
        return CompletionCrops(frames, cfg.crop_h, cfg.crop_w, cfg.top_crop, rectification=cfg.rectification,
                               rectify_threshold_m=cfg.rectify_threshold_m, seed=seed,
                               crops_per_frame=cfg.crops_per_frame, cache_gib=cfg.input_cache_gib,
                               progress=progress)

    def pseudo_errors(self, frames: Sequence[DepthFrame], cfg: CompletionConfig) -> dict[str, float]:
        """The pseudo depth's errors on the held-out frames (the bar the curve is read against)."""
        return holdout_errors(frames, lambda i: i.pseudo, cfg.rectification, cfg.rectify_threshold_m)

    def model_errors(self, model: torch.nn.Module, meta: dict, frames: Sequence[DepthFrame],
                     device: torch.device) -> dict[str, float]:
        """The unit's errors on the held-out frames, keys in the order of :attr:`holdout_columns`."""
        return model_holdout_errors(model, meta, frames, device)

    def describe_pseudo(self, n: int, ref: dict[str, float]) -> str:
        return (f"pseudo depth on the {n} held-out frames: RMSE {ref['rmse_mm']:.0f} mm, "
                f"MAE {ref['mae_mm']:.0f} mm, iRMSE {ref['irmse_per_km']:.2f} 1/km")

    def describe_model(self, held: dict[str, float]) -> str:
        return f", held-out RMSE {held['rmse_mm']:.0f} mm MAE {held['mae_mm']:.0f} mm"


def _write_loss_plot(csv_path: Path, png_path: Path, spec: HoldoutCurve = HoldoutCurve()) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from pipeline.viz import save_figure

    rows = list(csv.DictReader(csv_path.open()))
    if not rows:
        return
    ep = [int(r["epoch"]) + 1 for r in rows]
    curve = [(float(r["wall_s"]) / 3600, float(r[spec.column])) for r in rows
             if r.get(spec.column) not in (None, "", "nan") and r.get("wall_s") not in (None, "")]
    fig, axes = plt.subplots(1, 2 if curve else 1, figsize=(11 if curve else 6, 3.5), squeeze=False)
    ax = axes[0, 0]
    for key in ("loss", "l_depth", "l_grad", "l_ssim"):
        ax.plot(ep, [float(r[key]) for r in rows], marker="o", ms=3, label=key)
    ax.set_yscale("log")
    ax.set_xlabel("epoch")
    ax.set_ylabel("training loss (m^2 for l_depth)")
    ax.grid(alpha=0.3)
    ax.legend()
    if curve:
        ax = axes[0, 1]
        ax.plot([c[0] for c in curve], [c[1] for c in curve], marker="o", ms=3, label=spec.label)
        baseline = csv_path.parent / "holdout_pseudo.json"
        if baseline.is_file():
            import json

            ref = json.loads(baseline.read_text())[spec.baseline_key]
            ax.axhline(ref, color="k", ls="--", lw=1, label=spec.baseline_format.format(ref))
        ax.set_xlabel("training time [h]")
        ax.set_ylabel(spec.ylabel)
        ax.grid(alpha=0.3)
        ax.legend()
    fig.tight_layout()
    save_figure(fig, png_path)


def _logged_epochs(csv_path: Path) -> list[dict]:
    """The epochs logged in ``loss.csv`` (none when it is absent)."""
    try:
        with csv_path.open() as f:
            return list(csv.DictReader(f))
    except OSError:
        return []


def _drop_logged_epochs_from(csv_path: Path, epoch: int) -> None:
    """Remove the rows of epochs >= ``epoch`` from ``loss.csv``: a run killed after logging an epoch but before
    its ``last.pt`` was saved resumes at that epoch again, and must not log (and count the seconds of) it twice."""
    lines = csv_path.read_text().splitlines(keepends=True)
    keep = lines[:1] + [ln for ln in lines[1:] if ln.strip() and int(ln.split(",", 1)[0]) < epoch]
    if len(keep) != len(lines):
        with atomic_path(csv_path) as tmp:
            tmp.write_text("".join(keep))


def _trained_seconds(csv_path: Path) -> float:
    """Training seconds already spent by the epochs logged in ``loss.csv`` (a resumed run adds to them)."""
    return float(sum(float(r.get("seconds") or 0.0) for r in _logged_epochs(csv_path)))


def _bn_batches(data: CompletionCrops, cfg: CompletionConfig, seed: int, batch: int, device: torch.device):
    """``cfg.bn_recompute_batches`` batches of ``batch`` crops (a fixed subset of the samples, this epoch's windows)
    on ``device``, channels-last, for :func:`pipeline.torchutil.recompute_bn_statistics`."""
    n = min(cfg.bn_recompute_batches * batch, len(data))
    idx = np.sort(np.random.default_rng([seed, 271828]).choice(len(data), n, replace=False))
    for s in range(0, n - batch + 1, batch):
        items = [data[int(i)] for i in idx[s : s + batch]]
        yield {k: torch.stack([it[k] for it in items]).to(device).contiguous(memory_format=torch.channels_last)
               for k in ("rgb", "sparse", "pseudo")}


def join_frames(frames: Sequence[Any], extra_frames: Sequence[Any]) -> list:
    """``frames`` then ``extra_frames`` (frames of further trees, trained on and never held out); DataError when
    two of them share a name (each tree's names are unique within it: prefix the extra ones by their tree)."""
    joined = list(frames) + list(extra_frames)
    names = [f.name for f in joined]
    if len(set(names)) != len(names):
        from collections import Counter

        from pipeline.errors import DataError

        dup = next(n for n, c in Counter(names).items() if c > 1)
        raise DataError(f"training frame name {dup!r} occurs twice: frames of several trees need distinct names")
    return joined


def train_completion(frames: Sequence[Any], cfg: CompletionConfig, out_dir: Path, *, seed: int = 0,
                     data_label: str = "", progress: Optional[Callable[[str], None]] = None,
                     source: Optional[FrameSource] = None, extra_frames: Sequence[Any] = (),
                     data_worlds: Sequence[dict] = ()) -> TrainResult:
    """Train one unit on ``frames`` with ``cfg``.

    ``source`` says what the frames are (default :class:`KittiFrames`: KITTI ``DepthFrame`` s; the indoor study
    passes :class:`pipeline.completion.indoor_train.IndoorFrames`). ``extra_frames`` (of the same kind, names
    distinct from ``frames``': :func:`join_frames`) are trained on beside the training frames of ``frames`` and
    never held out: the held-out frames and ``max_train_frames`` concern ``frames`` alone, and the frame names,
    hence the training settings, change with them. ``data_worlds`` (``{"preset", "seed"}`` of the synthetic
    worlds the frames come from) is recorded in the checkpoints' meta as ``train_worlds`` when given. Resumes
    from ``out_dir/last.pt`` only when it was made with the same training settings (module docstring);
    ``cfg.batch_size`` is the global batch over all ranks.
    """
    source = KittiFrames() if source is None else source
    out_dir = Path(out_dir)
    env, device = init_distributed(cfg.device)
    rank_batch = per_rank_batch(cfg.batch_size, env.world_size)
    if env.is_main and rank_batch * env.world_size != cfg.batch_size:
        _log.info("batch_size %d over %d ranks: %d per rank, %d per step", cfg.batch_size, env.world_size,
                  rank_batch, rank_batch * env.world_size)
    seed_everything(seed + env.rank)
    frames, held_out = source.split(frames, cfg)
    frames = join_frames(frames, extra_frames)
    settings = source.settings(cfg, seed, frames)
    worlds_meta = {"train_worlds": [dict(w) for w in data_worlds]} if data_worlds else {}
    switches = Switches(cfg.rectification, cfg.structural_loss, cfg.residual)
    curve_spec = source.curve if source.curve.label else replace(source.curve, label=switches.label)
    # channels-last: about 20 % faster steps on CPU (oneDNN) at the default width, and the layout CUDA prefers
    model = build_dcu(cfg.width, switches).to(device, memory_format=torch.channels_last)
    opt = torch.optim.Adam(model.parameters(), lr=cfg.lr)
    start_epoch = 0
    last = out_dir / "last.pt"
    state = resume_state(last, training_hash(settings), device, _log.info if env.is_main else None,
                         values=settings, epochs=cfg.epochs)
    if state is not None:
        load_state_strict(model, state, last)
        opt.load_state_dict(state["optimizer"])
        start_epoch = int(state["meta"]["epoch"]) + 1
    ddp = model
    if env.distributed:
        ddp = torch.nn.parallel.DistributedDataParallel(model, device_ids=[device.index] if device.type == "cuda" else None)
    data = source.crops(frames, cfg, seed, env.is_main and progress is not None)
    sampler = DistributedSampler(data, env.world_size, env.rank, shuffle=True, seed=seed) if env.distributed else None
    generator = torch.Generator().manual_seed(seed)
    loader = DataLoader(data, batch_size=rank_batch, shuffle=sampler is None, sampler=sampler,
                        num_workers=cfg.loader_workers, drop_last=False, generator=generator,
                        persistent_workers=False)
    csv_path, png_path = out_dir / "loss.csv", out_dir / "loss.png"
    if env.is_main:
        out_dir.mkdir(parents=True, exist_ok=True)
        if start_epoch == 0 or not csv_path.is_file():
            with atomic_path(csv_path) as tmp:
                tmp.write_text(",".join(LOSS_BASE_COLUMNS + tuple(source.holdout_columns)) + "\n")
        else:
            _drop_logged_epochs_from(csv_path, start_epoch)
    wall = _trained_seconds(csv_path) if start_epoch else 0.0
    baseline = out_dir / "holdout_pseudo.json"
    if env.is_main and held_out and not baseline.is_file():  # the pseudo depth on the same frames: the bar to beat
        import json

        from pipeline.fsutil import write_text_atomic

        ref = source.pseudo_errors(held_out, cfg)
        write_text_atomic(baseline, json.dumps({"frames": [f.name for f in held_out], **ref}, indent=2) + "\n")
        if progress is not None:
            progress(source.describe_pseudo(len(held_out), ref))
    final = math.nan
    for epoch in range(start_epoch, cfg.epochs):
        lr = lr_at_epoch(cfg, epoch)
        for g in opt.param_groups:
            g["lr"] = lr
        data.set_epoch(epoch)
        if sampler is not None:
            sampler.set_epoch(epoch)
        ddp.train()
        sums = torch.zeros(4, dtype=torch.float64)
        n = 0
        t0 = time.perf_counter()
        for batch in loader:
            b = {k: v.to(device, non_blocking=True).contiguous(memory_format=torch.channels_last)
                 for k, v in batch.items()}
            with autocast(device):
                pred = ddp(b["rgb"], b["sparse"], b["pseudo"])
            terms = total_loss(pred.float(), b["gt"], b["pseudo_gt"], lam=cfg.loss_lambda,
                               structural=cfg.structural_loss, l1_weight_m=cfg.depth_l1_weight_m)
            opt.zero_grad(set_to_none=True)
            terms.total.backward()
            opt.step()
            sums += torch.tensor([float(t.detach()) for t in terms], dtype=torch.float64)
            n += 1
        if cfg.bn_recompute_batches:  # precise BN over a fixed subset of this epoch's crops
            recompute_bn_statistics(unwrap(model), _bn_batches(data, cfg, seed, rank_batch, device),
                                    lambda b: unwrap(model)(b["rgb"], b["sparse"], b["pseudo"]))
        means = [all_reduce_mean(float(s) / max(n, 1), device) for s in sums]
        final = means[0]
        seconds = time.perf_counter() - t0
        wall += seconds
        if env.is_main:
            meta = {**checkpoint_meta(cfg, model, epoch, seed, data_label, settings), **source.meta(), **worlds_meta}
            held = source.model_errors(model, meta, held_out, device)
            row = ([epoch, f"{lr:.6g}"] + [f"{m:.6g}" for m in means]
                   + [f"{seconds:.2f}", f"{wall:.1f}"] + [f"{held[k]:.6g}" for k in held])
            with csv_path.open("a") as f:
                f.write(",".join(map(str, row)) + "\n")
            save_checkpoint(last, model, meta, opt)
            _write_loss_plot(csv_path, png_path, curve_spec)
            if progress is not None:
                curve = source.describe_model(held) if held_out else ""
                progress(f"epoch {epoch + 1}/{cfg.epochs}: loss {means[0]:.4g} (depth {means[1]:.4g}, "
                         f"grad {means[2]:.4g}, ssim {means[3]:.4g}), lr {lr:.3g}, {seconds:.0f} s{curve}")
        barrier()
    weights = out_dir / "model.pt"
    if env.is_main:
        save_checkpoint(weights, model, {**checkpoint_meta(cfg, model, cfg.epochs - 1, seed, data_label, settings),
                                         **source.meta(), **worlds_meta})
    barrier()
    if start_epoch >= cfg.epochs and env.is_main:  # nothing left to train: the logged run's last loss and time
        rows = _logged_epochs(csv_path)
        final, wall = (float(rows[-1]["loss"]) if rows else math.nan), _trained_seconds(csv_path)
    return TrainResult(weights, cfg.epochs, final, count_parameters(unwrap(model)), wall, training_hash(settings))
