"""The training loop that trains every model, :func:`fit`: seeded, resumable (a checkpoint after
every epoch; a rerun with the same config continues), with the optimizer and schedule of the
config (:func:`make_optimizer`), mixed precision (``precision``: bf16 on a CPU with native bf16,
fp16 on a GPU; :func:`pipeline.learn.models.autocast_dtype`), and the weights of the best
validation epoch kept (:class:`pipeline.learn.checkpoints.BestModel`; what ``model.pt`` holds and
what the test figures are computed on). What differs between models is a :class:`Task`.
"""

from __future__ import annotations

import math
import time
from dataclasses import asdict
from pathlib import Path

import torch
from torch import nn

from ..core.fileio import write_csv, write_json
from ..core.timing import Phases
from . import rngstate
from .checkpoints import BestModel, load_checkpoint, save_checkpoint
from .models import autocast, autocast_dtype


def device() -> torch.device:
    return torch.device("cuda" if torch.cuda.is_available() else "cpu")


def make_optimizer(model: nn.Module, cfg, steps_per_epoch: int):
    """Adam (AdamW when ``cfg.weight_decay``) and the learning-rate schedule of ``cfg.schedule``.

    ``plateau``: ReduceLROnPlateau on the validation loss, stepped once per epoch;
    ``onecycle``: OneCycleLR up to ``cfg.lr`` and down over all epochs, stepped per batch.
    Returns ``(optimizer, scheduler)``.
    """
    wd = getattr(cfg, "weight_decay", 0.0)
    # the fused kernel: one pass over the parameters instead of one per arithmetic step
    # (the entropy model's 18 M-weight dense layer made Adam a tenth of its step time)
    fused = {"fused": True} if next(model.parameters()).device.type in ("cpu", "cuda") else {}
    opt = (torch.optim.AdamW(model.parameters(), lr=cfg.lr, weight_decay=wd, **fused) if wd
           else torch.optim.Adam(model.parameters(), lr=cfg.lr, **fused))
    if cfg.schedule == "onecycle":
        sched = torch.optim.lr_scheduler.OneCycleLR(opt, max_lr=cfg.lr, total_steps=max(1, cfg.epochs *
                                                                                        steps_per_epoch))
    else:
        sched = torch.optim.lr_scheduler.ReduceLROnPlateau(opt, factor=cfg.lr_factor, patience=cfg.patience,
                                                           min_lr=cfg.lr_min)
    return opt, sched


class Task:
    """The model-specific part of a training run (see :class:`EntropyTask`, :class:`ClassifierTask`).

    ``name`` and ``metric`` name the log lines and history columns (``train_<metric>``,
    ``val_<metric>``); ``rate`` (or None) names a throughput column.
    """

    name: str
    metric: str
    rate: str | None = None
    model: nn.Module
    steps_per_epoch: int

    def start(self) -> None:
        """Called once before the first epoch of a run that does not resume."""

    def batches(self, epoch: int):
        """The epoch's training batches: ``(inputs, targets)`` on the device."""
        raise NotImplementedError

    def loss(self, output, targets) -> torch.Tensor:
        raise NotImplementedError

    def validate(self) -> dict | None:
        """``{"score": lower is better, **extra history columns}``, or None without validation objects."""
        raise NotImplementedError

    def validates(self, epoch: int) -> bool:
        """Whether epoch ``epoch`` (from 0) is validated and may be the kept one."""
        return True

    def columns(self, epoch: int) -> dict:
        """Extra history columns of epoch ``epoch`` (from 0)."""
        return {}

    def test(self) -> dict:
        """The test metrics of the (best) model; may write extra files."""
        raise NotImplementedError

    def card(self) -> dict:
        raise NotImplementedError


def fit(task: Task, cfg, out: Path, checkpoint: Path, config_hash: str, log=print) -> dict:
    """Train ``task.model`` for ``cfg.epochs``; write ``out/model.pt``, ``card.json``,
    ``metrics.json`` and ``history.csv``; return the metrics.

    A checkpoint after every epoch holds all the rest of the run depends on (weights,
    optimizer, schedule, gradient scaler, the best epoch's weights, every random stream:
    :mod:`pipeline.learn.rngstate`), so a run killed after any epoch and started again
    writes the same bytes as one never stopped. The outputs hold no wall times: each
    epoch's seconds (and rate) go to ``<checkpoint>.timing.csv``.
    """
    dev = device()
    model = task.model
    opt, sched = make_optimizer(model, cfg, task.steps_per_epoch)
    amp = autocast_dtype(dev.type, cfg.precision)
    if cfg.precision == "bf16" and amp is None:
        log(f"{task.name}: precision bf16, but this CPU has no native bf16: training in fp32")
    scaler = torch.amp.GradScaler("cuda", enabled=amp == torch.float16)
    history, timing, start = [], [], 0
    state = load_checkpoint(checkpoint, config_hash)
    best = BestModel(state and state.get("best"))
    if state:
        model.load_state_dict(state["model"])
        opt.load_state_dict(state["opt"])
        sched.load_state_dict(state["sched"])
        scaler.load_state_dict(state["scaler"])
        rngstate.restore(state["random"])   # before the next epoch draws anything
        history, timing, start = state["history"], state["timing"], state["epoch"]
        log(f"{task.name}: resuming after epoch {start}")
    else:
        task.start()
    phases = Phases()
    for epoch in range(start, cfg.epochs):
        t0 = time.time()
        model.train()
        tot, n = 0.0, 0
        with phases(f"{task.name} training epochs"):
            for x, y in task.batches(epoch):
                with autocast(dev.type, cfg.precision):
                    loss = task.loss(model(x), y)
                opt.zero_grad(set_to_none=True)
                scaler.scale(loss).backward()
                scaler.step(opt)
                scaler.update()
                if cfg.schedule == "onecycle":
                    sched.step()
                tot, n = tot + loss.item() * len(x), n + len(x)
        seconds = time.time() - t0
        train = tot / max(n, 1)
        validated = task.validates(epoch)
        with phases(f"{task.name} validation"):
            val = task.validate() if validated else None
        score = val.pop("score") if val else (train if validated else math.nan)
        if cfg.schedule == "plateau" and validated:
            sched.step(score)
        kept = validated and best.update(epoch + 1, score, model)
        columns = task.columns(epoch)
        row = {"epoch": epoch + 1, **columns, f"train_{task.metric}": train,
               f"val_{task.metric}": score, **(val or {}), "lr": opt.param_groups[0]["lr"]}
        history.append(row)
        timing.append({"epoch": epoch + 1, "seconds": round(seconds, 2),
                       **({task.rate: round(n / max(seconds, 1e-9), 1)} if task.rate else {})})
        save_checkpoint(checkpoint, {"config_hash": config_hash, "model": model.state_dict(), "opt": opt.state_dict(),
                                     "sched": sched.state_dict(), "scaler": scaler.state_dict(),
                                     "random": rngstate.capture(), "history": history, "timing": timing,
                                     "epoch": epoch + 1, "best": best.state()})
        extra = "".join(f", {k.replace('_', ' ')} {v:.3f}" for k, v in (val or {}).items())
        shown = f"val {task.metric} {score:.4f}{extra}" if validated else "not validated"
        log(f"{task.name} epoch {epoch + 1}/{cfg.epochs}: train {task.metric} {train:.4f}, {shown}, "
            f"lr {row['lr']:.2e}" + (f", {timing[-1][task.rate]:.0f} {task.rate}" if task.rate else "")
            + "".join(f", {k.replace('_', ' ')} {v}" for k, v in columns.items())
            + (" (best so far)" if kept else ""))
    best.restore(model)
    with phases(f"{task.name} test"):
        test = task.test()
    phases.report(log)
    metrics = {**test, "epochs": len(history), "best_epoch": best.epoch, f"best_val_{task.metric}": best.score}
    out.mkdir(parents=True, exist_ok=True)
    card = {**task.card(), "params": asdict(cfg), "best_epoch": best.epoch}
    save_checkpoint(out / "model.pt", {"state_dict": model.state_dict(), "card": card})
    write_json(out / "card.json", {**card, "metrics": metrics})
    write_json(out / "metrics.json", metrics)
    if history:
        header = history_columns(history)
        write_csv(out / "history.csv", header, [[h.get(k, math.nan) for k in header] for h in history])
        # wall times vary from run to run: beside the checkpoint, never in the versioned outputs
        write_csv(checkpoint.with_suffix(".timing.csv"), list(timing[0]), [list(t.values()) for t in timing])
    return metrics


def history_columns(rows: list[dict]) -> list[str]:
    """Every key of ``rows``, each new one placed after the key it follows in its row (an
    epoch not validated has no validation columns; ``nan`` stands for them in the file)."""
    cols: list[str] = []
    for row in rows:
        prev = None
        for k in row:
            if k not in cols:
                cols.insert(cols.index(prev) + 1 if prev is not None else 0, k)
            prev = k
    return cols
