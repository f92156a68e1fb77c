"""Torch plumbing shared by every model: devices, bf16 autocast, torchrun/DDP, safe checkpoints.

- ``device_for(name)``: ``"auto"`` picks CUDA when available, else CPU.
- ``autocast(device)``: bf16 autocast on CUDA, a no-op on CPU (CPU runs in float32).
- ``DistEnv`` / ``init_distributed()``: reads torchrun's ``RANK``, ``WORLD_SIZE``, ``LOCAL_RANK`` and starts
  the process group with NCCL on CUDA or Gloo on CPU; a plain ``python`` run is a world of one. Device rule: a
  plain run keeps an explicit ``cuda:N``; under a multi-rank job ``cuda`` / ``auto`` become ``cuda:<LOCAL_RANK>``
  and an explicit index is an error (every rank would fight for one GPU).
- ``per_rank_batch(global_batch, world_size)``: every ``batch_size`` of this project is the *global* batch
  (summed over ranks, as the papers count it); each rank loads ``global_batch // world_size``.
- ``training_hash`` / ``resume_state``: one rule for resuming: a ``last.pt`` is resumed only when the
  ``train_hash`` in its meta equals the hash of the current training settings (``epochs`` is never one of them,
  so more epochs on the same settings continue a cut-off run).
- ``save_checkpoint`` writes atomically; ``load_checkpoint`` uses ``torch.load(..., weights_only=True)`` and
  turns any failure into a :class:`~pipeline.errors.DataError` naming the file. Checkpoints hold tensors,
  numbers, strings, lists and dicts only (``meta``), never pickled objects.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import logging
import os
import random
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Iterator, Mapping, Optional

import numpy as np
import torch

from pipeline.errors import DataError
from pipeline.fsutil import atomic_path

_log = logging.getLogger("pipeline")


class SetupError(DataError, ValueError):
    """A device or batch setting that cannot work here (a DataError for the CLI, a ValueError for callers)."""


def device_for(name: str = "auto") -> torch.device:
    """``auto`` -> CUDA if available else CPU; otherwise the named device, index kept (``cuda:1`` -> index 1).

    Raises SetupError when CUDA is asked but absent, or ``cuda:N`` names a GPU this machine lacks.
    """
    if name == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    try:
        dev = torch.device(name)
    except RuntimeError:
        raise SetupError(f"device must be auto, cpu, cuda or cuda:N, got {name!r}") from None
    if dev.type == "cuda":
        if not torch.cuda.is_available():
            raise SetupError(f"device {name!r} requested but no CUDA device is available")
        count = torch.cuda.device_count()
        if dev.index is not None and dev.index >= count:
            raise SetupError(f"device {name!r} requested but this machine has {count} CUDA device(s)")
    return dev


def autocast(device: torch.device, enabled: bool = True) -> contextlib.AbstractContextManager:
    """bf16 autocast on CUDA; a null context on CPU."""
    if enabled and device.type == "cuda":
        return torch.autocast(device_type="cuda", dtype=torch.bfloat16)
    return contextlib.nullcontext()


def seed_everything(seed: int) -> None:
    """Seed Python, NumPy and torch (all devices)."""
    random.seed(seed)
    np.random.seed(seed % (2**32))
    torch.manual_seed(seed)


@dataclass(frozen=True)
class DistEnv:
    """This process's place in a torchrun job (rank 0 of 1 for a plain run)."""

    rank: int = 0
    world_size: int = 1
    local_rank: int = 0

    @property
    def is_main(self) -> bool:
        return self.rank == 0

    @property
    def distributed(self) -> bool:
        return self.world_size > 1


def dist_env() -> DistEnv:
    """Read torchrun's environment variables."""
    return DistEnv(int(os.environ.get("RANK", 0)), int(os.environ.get("WORLD_SIZE", 1)),
                   int(os.environ.get("LOCAL_RANK", 0)))


def rank_device(device: torch.device, env: DistEnv, device_count: int) -> torch.device:
    """The device this rank trains on (pure rule; see the module docstring).

    Plain run: ``cuda`` -> ``cuda:0``, ``cuda:N`` kept. Multi-rank job: ``cuda`` -> ``cuda:<local_rank>``
    (SetupError when local_rank >= ``device_count``: two ranks cannot share one GPU under NCCL), an explicit
    ``cuda:N`` is a SetupError. CPU devices are returned as they are.
    """
    if device.type != "cuda":
        return device
    if not env.distributed:
        return torch.device("cuda", 0 if device.index is None else device.index)
    if device.index is not None:
        raise SetupError(f"device 'cuda:{device.index}' names one GPU, but this is a {env.world_size}-rank job: "
                         "use device 'cuda' or 'auto' (rank r then takes cuda:<LOCAL_RANK>) and choose the GPUs "
                         "with CUDA_VISIBLE_DEVICES")
    if env.local_rank >= device_count:
        raise SetupError(f"local rank {env.local_rank} has no GPU of its own ({device_count} visible): start at "
                         "most one process per GPU (torchrun --nproc_per_node)")
    return torch.device("cuda", env.local_rank)


def init_distributed(device_name: str = "auto") -> tuple[DistEnv, torch.device]:
    """Start the process group when launched by torchrun (NCCL on CUDA, Gloo on CPU); return env and device.

    The device follows :func:`rank_device`; a CUDA device is made the current one.
    """
    env = dist_env()
    device = device_for(device_name)
    if device.type == "cuda":
        device = rank_device(device, env, torch.cuda.device_count())
        torch.cuda.set_device(device)
    if env.distributed and not torch.distributed.is_initialized():
        torch.distributed.init_process_group(backend="nccl" if device.type == "cuda" else "gloo")
    return env, device


def per_rank_batch(global_batch: int, world_size: int, min_per_rank: int = 1) -> int:
    """Samples each rank loads per step for a *global* batch of ``global_batch`` over ``world_size`` ranks.

    Remainder rule: ``global_batch // world_size`` (12 over 5 -> 2 per rank, 10 samples per step in all: the
    remainder is dropped, never rounded up). Raises SetupError when that is below ``min_per_rank`` (e.g. a
    global batch smaller than the number of ranks).
    """
    if world_size < 1:
        raise SetupError(f"world size must be >= 1, got {world_size}")
    if global_batch < 1:
        raise SetupError(f"batch_size must be >= 1, got {global_batch}")
    per_rank = global_batch // world_size
    if per_rank < min_per_rank:
        raise SetupError(f"batch_size {global_batch} is the global batch: over {world_size} ranks that is "
                         f"{per_rank} per rank, below the {min_per_rank} needed; raise batch_size to at least "
                         f"{min_per_rank * world_size} or start fewer ranks")
    return per_rank


def shutdown_distributed() -> None:
    if torch.distributed.is_available() and torch.distributed.is_initialized():
        torch.distributed.destroy_process_group()


def barrier() -> None:
    if torch.distributed.is_available() and torch.distributed.is_initialized():
        torch.distributed.barrier()


def all_reduce_mean(value: float, device: torch.device) -> float:
    """Mean of a scalar over all ranks (the value itself in a world of one)."""
    if not (torch.distributed.is_available() and torch.distributed.is_initialized()):
        return float(value)
    t = torch.tensor([float(value)], device=device, dtype=torch.float64)
    torch.distributed.all_reduce(t)
    return float(t.item()) / torch.distributed.get_world_size()


def unwrap(model: torch.nn.Module) -> torch.nn.Module:
    """The module inside a DistributedDataParallel wrapper (or the module itself)."""
    return model.module if isinstance(model, torch.nn.parallel.DistributedDataParallel) else model


# ----------------------------------------------------------------------------------------- batch norm
@torch.no_grad()
def recompute_bn_statistics(model: torch.nn.Module, batches: Iterator[Any], forward: Callable[[Any], Any]) -> int:
    """Replace every BatchNorm's running mean / variance by their average over ``batches`` ("precise BN").

    During training the running statistics are an exponential average (momentum 0.1) over the last batches,
    taken while the weights move; at a high learning rate they lag the weights, and the eval-mode network (BN
    folded, as at inference) can score far worse than the same weights in train mode (measured on F-PointNet at
    epoch 3: eval loss 84 against 39 with batch statistics, 35 after this). Here only the BatchNorm layers run
    in train mode (dropout stays off), each batch enters with equal weight (cumulative average) and nothing
    else changes: weights, optimiser state and the training trajectory are untouched. ``forward(batch)`` runs
    the model on one batch. Returns the number of batches used (0: the statistics are left as they were).
    """
    bns = [m for m in model.modules() if isinstance(m, torch.nn.modules.batchnorm._BatchNorm)]
    was = {m: m.training for m in model.modules()}
    saved = [(m.running_mean.clone(), m.running_var.clone(), m.num_batches_tracked.clone(), m.momentum)
             for m in bns]
    model.eval()
    for m in bns:
        m.reset_running_stats()
        m.momentum = None  # cumulative moving average: every batch counts the same
        m.train()
    n = 0
    try:
        for batch in batches:
            forward(batch)
            n += 1
    finally:
        for m, (mean, var, count, momentum) in zip(bns, saved):
            m.momentum = momentum
            if n == 0:
                m.running_mean.copy_(mean)
                m.running_var.copy_(var)
                m.num_batches_tracked.copy_(count)
        for m, t in was.items():
            m.train(t)
    return n


# ----------------------------------------------------------------------------------------- resume rule
def training_hash(values: Mapping[str, Any]) -> str:
    """SHA-256 (64 hex digits) of the canonical JSON of a run's training settings (keys sorted, tuples as lists).

    ``values`` must hold JSON values only (numbers, strings, bools, None, lists, dicts); anything else is a
    TypeError, so a setting cannot slip in as an unstable ``repr``.
    """
    text = json.dumps(dict(values), sort_keys=True, separators=(",", ":"), allow_nan=False)
    return hashlib.sha256(text.encode()).hexdigest()


def _differing_keys(old: Any, new: Optional[Mapping[str, Any]]) -> str:
    """``lr 0.001 -> 0.002, seed 0 -> 1`` for the keys that differ, or a note when the old values are unknown."""
    if new is None:
        return "settings not compared key by key"
    if not isinstance(old, Mapping):
        return "the file records no training settings"
    plain_new = json.loads(json.dumps(dict(new)))
    keys = sorted(set(old) | set(plain_new))
    diff = [f"{k} {old.get(k, '<unset>')!r} -> {plain_new.get(k, '<unset>')!r}" for k in keys
            if old.get(k, "<unset>") != plain_new.get(k, "<unset>")]
    return ", ".join(diff) or "same values, other hash rule"


def resume_state(path: os.PathLike | str, train_hash: str, map_location: str | torch.device = "cpu",
                 log: Optional[Callable[[str], None]] = _log.info, *,
                 values: Optional[Mapping[str, Any]] = None, epochs: Optional[int] = None,
                 loader: Optional[Callable[..., dict[str, Any]]] = None) -> Optional[dict[str, Any]]:
    """The training state at ``path`` when it may be resumed, else None (the file is left to be overwritten).

    Resumable means: the file loads (with ``loader``, default :func:`load_checkpoint`), its
    ``meta["train_hash"]`` equals ``train_hash``, and, with ``epochs``, its ``meta["epoch"]`` (0-based) is below
    ``epochs`` (a state trained past the asked epochs is not the asked model). Otherwise ``log`` (None: silent)
    gets one line ending in ``starting over``; with ``values`` (the current settings) it names the keys that
    differ from the file's ``meta["train_settings"]``. A missing file is None without a line.
    """
    path = Path(path)
    if not path.is_file():
        return None
    say = log or (lambda _msg: None)
    try:
        state = (loader or load_checkpoint)(path, map_location)
    except DataError as e:
        say(f"training state {path} cannot be resumed ({e.message}): starting over")
        return None
    meta = state["meta"] if isinstance(state.get("meta"), dict) else {}
    if meta.get("train_hash") != train_hash:
        say(f"training state {path} was made with other training settings "
            f"({_differing_keys(meta.get('train_settings'), values)}): starting over")
        return None
    if epochs is not None and int(meta.get("epoch", -1)) >= epochs:
        say(f"training state {path} has trained {int(meta['epoch']) + 1} epochs, more than the {epochs} asked: "
            "starting over")
        return None
    return state


# ----------------------------------------------------------------------------------------- checkpoints
def save_checkpoint(path: Path, model: torch.nn.Module, meta: dict[str, Any],
                    optimizer: Optional[torch.optim.Optimizer] = None,
                    scheduler: Optional[Any] = None) -> Path:
    """Write ``{"model", "meta", "optimizer"?, "scheduler"?}`` atomically (tensors and plain values only)."""
    state: dict[str, Any] = {"model": unwrap(model).state_dict(), "meta": meta}
    if optimizer is not None:
        state["optimizer"] = optimizer.state_dict()
    if scheduler is not None:
        state["scheduler"] = scheduler.state_dict()
    with atomic_path(path) as tmp:
        torch.save(state, tmp)
    return Path(path)


def load_checkpoint(path: os.PathLike | str, map_location: str | torch.device = "cpu") -> dict[str, Any]:
    """Load a checkpoint with ``weights_only=True``; a missing, corrupt or foreign file is a DataError."""
    path = Path(path)
    if not path.is_file():
        raise DataError("checkpoint not found", path)
    try:
        state = torch.load(path, map_location=map_location, weights_only=True)
    except Exception as e:  # noqa: BLE001 - torch raises many types for a bad file
        raise DataError(f"cannot load checkpoint ({e.__class__.__name__}: {str(e).splitlines()[0][:120]})",
                        path) from None
    if not isinstance(state, dict) or "model" not in state or "meta" not in state:
        raise DataError("not a checkpoint of this project (no 'model' / 'meta' entries)", path)
    return state


def load_state_strict(model: torch.nn.Module, state: dict[str, Any], path: os.PathLike | str) -> None:
    """Load ``state["model"]`` into ``model``; a shape or key mismatch is a DataError naming the file."""
    try:
        unwrap(model).load_state_dict(state["model"], strict=True)
    except RuntimeError as e:
        first = str(e).splitlines()[0][:200]
        raise DataError(f"checkpoint does not fit this model ({first})", path) from None


@contextlib.contextmanager
def eval_mode(model: torch.nn.Module) -> Iterator[torch.nn.Module]:
    """Put ``model`` in eval mode under ``torch.inference_mode`` and restore its training flag after."""
    was = model.training
    model.eval()
    try:
        with torch.inference_mode():
            yield model
    finally:
        model.train(was)
