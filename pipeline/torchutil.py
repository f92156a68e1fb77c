"""Torch plumbing shared by every model: devices, bf16 autocast, torchrun/DDP, safe checkpoints.

- ``device_for(name)``: ``"auto"`` picks CUDA when available, else CPU.
- ``autocast(device)``: bf16 autocast on CUDA, a no-op on CPU (CPU runs in float32).
- ``DistEnv`` / ``init_distributed()``: reads torchrun's ``RANK``, ``WORLD_SIZE``, ``LOCAL_RANK`` and starts
  the process group with NCCL on CUDA or Gloo on CPU; a plain ``python`` run is a world of one.
- ``save_checkpoint`` writes atomically; ``load_checkpoint`` uses ``torch.load(..., weights_only=True)`` and
  turns any failure into a :class:`~pipeline.errors.DataError` naming the file. Checkpoints hold tensors,
  numbers, strings, lists and dicts only (``meta``), never pickled objects.
"""

from __future__ import annotations

import contextlib
import os
import random
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Iterator, Optional

import numpy as np
import torch

from pipeline.errors import DataError
from pipeline.fsutil import atomic_path


def device_for(name: str = "auto") -> torch.device:
    """``auto`` -> CUDA if available else CPU; otherwise the named device (error if CUDA is asked but absent)."""
    if name == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    dev = torch.device(name)
    if dev.type == "cuda" and not torch.cuda.is_available():
        raise DataError("device 'cuda' requested but no CUDA device is available")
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


def init_distributed(device_name: str = "auto") -> tuple[DistEnv, torch.device]:
    """Start the process group when launched by torchrun (NCCL on CUDA, Gloo on CPU); return env and device."""
    env = dist_env()
    device = device_for(device_name)
    if device.type == "cuda":
        device = torch.device("cuda", env.local_rank % max(torch.cuda.device_count(), 1))
        torch.cuda.set_device(device)
    if env.distributed and not torch.distributed.is_initialized():
        torch.distributed.init_process_group(backend="nccl" if device.type == "cuda" else "gloo")
    return env, device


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
