"""Every random stream a training draws from, as one checkpointable value.

A training resumed from a checkpoint retraces an uninterrupted one only when, besides the
weights, optimizer and schedule, the random streams are where they were after the last
finished epoch: torch's CPU generator (dropout, the DataLoader's worker seeds, anything a
model draws), each CUDA device's generator, numpy's global generator and Python's
``random``. The per-epoch streams of the tasks (the classifier's view draw and augmentation,
the entropy stream's shuffle) are seeded by ``(seed, epoch)`` and need no state.
"""

from __future__ import annotations

import random

import numpy as np
import torch


def capture() -> dict:
    """The state of every global random stream, as tensors and plain values (``torch.load``
    with ``weights_only=True`` reads it back)."""
    np_kind, np_keys, np_pos, np_gauss, np_cached = np.random.get_state()
    py_version, py_state, py_gauss = random.getstate()
    state = {
        "torch": torch.get_rng_state(),
        "numpy": {"kind": np_kind, "keys": torch.from_numpy(np_keys.astype(np.int64)), "pos": int(np_pos),
                  "has_gauss": int(np_gauss), "cached_gaussian": float(np_cached)},
        "python": {"version": py_version, "state": list(py_state), "gauss": py_gauss},
    }
    if torch.cuda.is_available():
        state["cuda"] = torch.cuda.get_rng_state_all()
    return state


def restore(state: dict) -> None:
    """Put every global random stream back where :func:`capture` found it."""
    torch.set_rng_state(state["torch"])
    n = state["numpy"]
    np.random.set_state((n["kind"], n["keys"].numpy().astype(np.uint32), n["pos"], n["has_gauss"],
                         n["cached_gaussian"]))
    p = state["python"]
    random.setstate((p["version"], tuple(p["state"]), p["gauss"]))
    if "cuda" in state and torch.cuda.is_available():
        torch.cuda.set_rng_state_all(state["cuda"])
