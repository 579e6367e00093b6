"""What a training run writes to resume exactly and what it keeps: the config a checkpoint must match
(:func:`_resumable`), the data it was made from (:func:`data_hash`), the checkpoint file itself, and
the weights of the best validation epoch (:class:`BestModel`)."""

from __future__ import annotations

import hashlib
import json
import math
from dataclasses import asdict
from pathlib import Path

import torch
from torch import nn

from ..core.fileio import atomic_write


def _hash(obj) -> str:
    return hashlib.sha256(json.dumps(obj, sort_keys=True, default=str).encode()).hexdigest()[:16]


def _resumable(cfg) -> dict:
    """The config a checkpoint must match to resume: all but the knobs that never change
    the model (workers, threads) and, under the plateau schedule, epochs, so a stopped run
    resumes and a finished one continues when given more epochs (a one-cycle schedule
    depends on the number of epochs, so there it is part of the config)."""
    skip = {"workers", "threads"} | ({"epochs"} if cfg.schedule == "plateau" else set())
    return {k: v for k, v in asdict(cfg).items() if k not in skip}


def data_hash(*splits: str | Path) -> str:
    return _hash([json.loads((Path(s) / "manifest.json").read_text())["config"] for s in splits] +
                 [hashlib.sha256((Path(s) / "manifest.json").read_bytes()).hexdigest() for s in splits])


def save_checkpoint(path: Path, state: dict) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    atomic_write(path, lambda f: torch.save(state, f))


def load_checkpoint(path: Path, config_hash: str) -> dict | None:
    if not path.is_file():
        return None
    try:
        state = torch.load(path, map_location="cpu", weights_only=True)
    except Exception:
        return None
    # a checkpoint without every random stream (an older one) cannot resume exactly: start over
    return state if state.get("config_hash") == config_hash and CHECKPOINT_KEYS <= state.keys() else None


# what a checkpoint holds: everything the rest of a training depends on
CHECKPOINT_KEYS = {"config_hash", "model", "opt", "sched", "scaler", "random", "history", "timing", "epoch", "best"}


class BestModel:
    """The weights of the epoch with the lowest validation score seen so far (ties: the earlier)."""

    def __init__(self, state: dict | None = None):
        state = state or {}
        self.epoch, self.score, self.weights = state.get("epoch", 0), state.get("score", math.inf), state.get("model")

    def update(self, epoch: int, score: float, model: nn.Module) -> bool:
        if self.weights is not None and not score < self.score:
            return False
        self.epoch, self.score = epoch, float(score)
        self.weights = {k: v.detach().clone() for k, v in model.state_dict().items()}
        return True

    def state(self) -> dict:
        return {"epoch": self.epoch, "score": self.score, "model": self.weights}

    def restore(self, model: nn.Module) -> None:
        if self.weights is not None:
            model.load_state_dict(self.weights)
