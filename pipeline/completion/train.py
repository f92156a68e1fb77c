"""Training of the DenseLiDAR unit (paper section III-C), single process or under ``torchrun`` with DDP.

Per epoch every training frame gives one random crop (new crop and flip each epoch); Adam with the paper's
schedule (``lr`` for ``lr_hold_epochs`` epochs, then halved every ``lr_step_epochs``). After every epoch the
rank-0 process writes ``last.pt`` (model, optimiser, epoch: a killed run resumes from it) and appends to
``loss.csv``; at the end ``model.pt`` holds the weights and the settings needed to rebuild the unit.
"""

from __future__ import annotations

import csv
import math
import time
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Callable, Optional, Sequence

import torch
from torch.utils.data import DataLoader, DistributedSampler

from pipeline.completion.dataset import CompletionCrops
from pipeline.completion.losses import total_loss
from pipeline.completion.model import Switches, build_dcu, count_parameters
from pipeline.config.completion import CompletionConfig
from pipeline.fsutil import atomic_path
from pipeline.kitti.layouts import DepthFrame
from pipeline.torchutil import (
    all_reduce_mean,
    autocast,
    barrier,
    init_distributed,
    load_checkpoint,
    load_state_strict,
    save_checkpoint,
    seed_everything,
    unwrap,
)

LOSS_COLUMNS = ("epoch", "lr", "loss", "l_depth", "l_grad", "l_ssim", "seconds")


def lr_at_epoch(cfg: CompletionConfig, epoch: int) -> float:
    """Learning rate of 0-based ``epoch``: ``lr`` until ``lr_hold_epochs``, then halved every ``lr_step_epochs``."""
    if epoch < cfg.lr_hold_epochs:
        return cfg.lr
    return cfg.lr * 0.5 ** ((epoch - cfg.lr_hold_epochs) // cfg.lr_step_epochs + 1)


@dataclass(frozen=True)
class TrainResult:
    """Where the weights went and how training ended."""

    weights: Path
    epochs: int
    final_loss: float
    parameters: int
    seconds: float


def checkpoint_meta(cfg: CompletionConfig, model: torch.nn.Module, epoch: int, seed: int, data: str) -> dict:
    """Everything a checkpoint records besides tensors: the unit's hyper-parameters and how it was trained."""
    return {**unwrap(model).hparams, "rectification": cfg.rectification,
            "rectify_threshold_m": cfg.rectify_threshold_m, "structural_loss": cfg.structural_loss,
            "epoch": epoch, "seed": seed, "data": data, "config": asdict(cfg)}


def _write_loss_plot(csv_path: Path, png_path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = list(csv.DictReader(csv_path.open()))
    if not rows:
        return
    ep = [int(r["epoch"]) + 1 for r in rows]
    fig, ax = plt.subplots(figsize=(6, 3.5))
    for key in ("loss", "l_depth", "l_grad", "l_ssim"):
        ax.plot(ep, [float(r[key]) for r in rows], marker="o", ms=3, label=key)
    ax.set_yscale("log")
    ax.set_xlabel("epoch")
    ax.set_ylabel("training loss (m^2 for l_depth)")
    ax.grid(alpha=0.3)
    ax.legend()
    fig.tight_layout()
    with atomic_path(png_path) as tmp:
        fig.savefig(tmp, dpi=100)
    plt.close(fig)


def train_completion(frames: Sequence[DepthFrame], cfg: CompletionConfig, out_dir: Path, *, seed: int = 0,
                     data_label: str = "", progress: Optional[Callable[[str], None]] = None) -> TrainResult:
    """Train one unit on ``frames`` with ``cfg``; resumes from ``out_dir/last.pt`` when it exists."""
    out_dir = Path(out_dir)
    env, device = init_distributed(cfg.device)
    seed_everything(seed + env.rank)
    switches = Switches(cfg.rectification, cfg.structural_loss, cfg.residual)
    model = build_dcu(cfg.width, switches).to(device)
    opt = torch.optim.Adam(model.parameters(), lr=cfg.lr)
    start_epoch = 0
    last = out_dir / "last.pt"
    if last.is_file():
        state = load_checkpoint(last, map_location=device)
        load_state_strict(model, state, last)
        opt.load_state_dict(state["optimizer"])
        start_epoch = int(state["meta"]["epoch"]) + 1
    ddp = model
    if env.distributed:
        ddp = torch.nn.parallel.DistributedDataParallel(model, device_ids=[device.index] if device.type == "cuda" else None)
    frames = list(frames)[: cfg.max_train_frames] if cfg.max_train_frames else list(frames)
    data = CompletionCrops(frames, cfg.crop_h, cfg.crop_w, cfg.top_crop, rectification=cfg.rectification,
                           rectify_threshold_m=cfg.rectify_threshold_m, seed=seed)
    sampler = DistributedSampler(data, env.world_size, env.rank, shuffle=True, seed=seed) if env.distributed else None
    per_rank_batch = max(1, cfg.batch_size // env.world_size)
    generator = torch.Generator().manual_seed(seed)
    loader = DataLoader(data, batch_size=per_rank_batch, shuffle=sampler is None, sampler=sampler,
                        num_workers=cfg.loader_workers, drop_last=False, generator=generator,
                        persistent_workers=False)
    csv_path, png_path = out_dir / "loss.csv", out_dir / "loss.png"
    if env.is_main:
        out_dir.mkdir(parents=True, exist_ok=True)
        if start_epoch == 0 or not csv_path.is_file():
            with atomic_path(csv_path) as tmp:
                tmp.write_text(",".join(LOSS_COLUMNS) + "\n")
    t_start = time.perf_counter()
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
            b = {k: v.to(device, non_blocking=True) for k, v in batch.items()}
            with autocast(device):
                pred = ddp(b["rgb"], b["sparse"], b["pseudo"])
            terms = total_loss(pred.float(), b["gt"], b["pseudo_gt"], lam=cfg.loss_lambda,
                               structural=cfg.structural_loss)
            opt.zero_grad(set_to_none=True)
            terms.total.backward()
            opt.step()
            sums += torch.tensor([float(t.detach()) for t in terms], dtype=torch.float64)
            n += 1
        means = [all_reduce_mean(float(s) / max(n, 1), device) for s in sums]
        final = means[0]
        if env.is_main:
            row = [epoch, f"{lr:.6g}"] + [f"{m:.6g}" for m in means] + [f"{time.perf_counter() - t0:.2f}"]
            with csv_path.open("a") as f:
                f.write(",".join(map(str, row)) + "\n")
            save_checkpoint(last, model, checkpoint_meta(cfg, model, epoch, seed, data_label), opt)
            _write_loss_plot(csv_path, png_path)
            if progress is not None:
                progress(f"epoch {epoch + 1}/{cfg.epochs}: loss {means[0]:.4g} (depth {means[1]:.4g}, "
                         f"grad {means[2]:.4g}, ssim {means[3]:.4g}), lr {lr:.3g}, {time.perf_counter() - t0:.0f} s")
        barrier()
    weights = out_dir / "model.pt"
    if env.is_main:
        save_checkpoint(weights, model, checkpoint_meta(cfg, model, cfg.epochs - 1, seed, data_label))
    barrier()
    return TrainResult(weights, cfg.epochs, final, count_parameters(unwrap(model)), time.perf_counter() - t_start)
