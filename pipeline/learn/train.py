"""Training the entropy model and the view classifier from shards (PyTorch).

One loop, :func:`fit`, trains either model: seeded, resumable (a checkpoint after every
epoch; a rerun with the same config continues), with the optimizer and schedule of the
config (:func:`make_optimizer`), mixed precision (``precision``: bf16 on a CPU with native bf16,
fp16 on a GPU; :func:`pipeline.learn.models.autocast_dtype`), and the weights of the best
validation epoch kept (:class:`BestModel`; what ``model.pt`` holds and what the test
figures are computed on). What differs between the two models is a :class:`Task`:
:class:`EntropyTask` streams voxel grids from the shards (:mod:`pipeline.learn.torchdata`);
:class:`ClassifierTask` indexes views from the splits' view caches
(:mod:`pipeline.learn.viewcache`). Objects are held out for validation by object, never
by view, from a seeded permutation. The classifier's training fraction keeps either that
fraction of the training views (``subsample: views``, the paper's Table 3: :func:`kept_views`)
or of the training objects (``objects``, :func:`choose_objects`).
"""

from __future__ import annotations

import hashlib
import json
import math
import time
from dataclasses import asdict
from pathlib import Path

import numpy as np
import torch
from torch import nn

from ..config import ClassifierConfig, EntropyConfig
from ..core.errors import DatasetError
from ..core.fileio import atomic_write, write_csv, write_json
from ..core.timing import Phases, phase
from ..data.shards import SplitReader
from .augment import Augment, augment_views
from . import rngstate
from .models import EntropyNet, ViewClassifier, autocast, autocast_dtype, classify_views, preprocess_views
from .torchdata import ShardStream, loader


# ---------------------------------------------------------------- data
def object_ids(reader: SplitReader) -> list[str]:
    return [o["object_id"] for o in reader.objects(columns=["object_id"])]


def choose_objects(ids: list[str], fraction: float, val_fraction: float, seed: int) -> tuple[set, set]:
    """``(train_ids, val_ids)``: a seeded permutation of the objects; the first
    ``val_fraction`` are validation, then ``fraction`` of the rest train."""
    if not 0 < fraction <= 1:
        raise ValueError(f"train fraction must be in (0, 1], not {fraction}")
    order = np.random.default_rng(seed).permutation(len(ids))
    n_val = int(round(val_fraction * len(ids))) if val_fraction > 0 else 0
    n_val = min(max(n_val, 1 if val_fraction > 0 and len(ids) > 1 else 0), len(ids) - 1)
    val = {ids[i] for i in order[:n_val]}
    rest = [ids[i] for i in order[n_val:]]
    n_train = max(1, int(math.ceil(fraction * len(rest))))
    return set(rest[:n_train]), val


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


# ---------------------------------------------------------------- the loop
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


class Splits:
    """The train and test splits of a run, checked against each other, and the held-out objects."""

    def __init__(self, train_dir, test_dir, fraction: float, val_fraction: float, seed: int,
                 exclude: set | None = None):
        """``exclude``: objects neither trained nor validated on (another fold's, for cross-fitting)."""
        self.train_dir, self.test_dir = Path(train_dir), Path(test_dir)
        self.train, self.test = SplitReader(train_dir), SplitReader(test_dir)
        for r in (self.train, self.test):
            r.require_grid("training MORE's models (the entropy map's 3D CNN, the viewpoint head and the pose)")
        if self.train.classes != self.test.classes:
            raise DatasetError(f"train and test splits have different class lists "
                               f"({self.train.classes} vs {self.test.classes})")
        self.train_ids, self.val_ids = choose_objects(object_ids(self.train), fraction, val_fraction, seed)
        self.train_ids -= set(exclude or ())
        self.data = data_hash(train_dir, test_dir)

    def card(self) -> dict:
        return {"data": self.data, "data_params": self.train.manifest["params"], "classes": self.train.classes,
                "n_views": self.train.n_views, "train_objects": len(self.train_ids), "val_objects": len(self.val_ids),
                "train_ids_sha256": ids_digest(self.train_ids)}


def ids_digest(ids) -> str:
    """SHA-256 of the sorted object ids, one per line: which objects a model trained on."""
    return hashlib.sha256("\n".join(sorted(ids)).encode()).hexdigest()


# ---------------------------------------------------------------- entropy model
OBJECT_COLUMNS = ["object_id", "voxels", "entropy"]


class EntropyTask(Task):
    """The entropy model; with ``targets`` ({object_id: (n_views,) utilities}, made with
    ``yaw_weight``) the utility model: the same network and loss on another per-view target,
    tested on the validation objects (the test split has no utility labels)."""

    name, metric = "entropy", "mae"

    def __init__(self, splits: Splits, cfg: EntropyConfig, dev, targets: dict | None = None,
                 yaw_weight: float | None = None):
        self.splits, self.cfg, self.dev, self.targets, self.yaw_weight = splits, cfg, dev, targets, yaw_weight
        if targets is not None:
            self.name = "utility"
        tr = splits.train
        self.model = EntropyNet(tr.grid_size, tr.n_views, cfg.filters, cfg.hidden, cfg.conv_dropout,
                                cfg.fc_dropout, cfg.pool).to(dev)
        self.steps_per_epoch = math.ceil(len(splits.train_ids) / cfg.batch)
        self.train_ds = ShardStream(splits.train_dir, "objects", keep=splits.train_ids, shuffle=256, seed=cfg.seed,
                                    columns=OBJECT_COLUMNS, targets=targets)
        self.val_ds = ShardStream(splits.train_dir, "objects", keep=splits.val_ids, columns=OBJECT_COLUMNS,
                                  targets=targets)
        self.mean = _mean_target(self.train_ds)

    def start(self):
        self.model.start_at(self.mean)

    def batches(self, epoch):
        self.train_ds.set_epoch(epoch)
        for x, y in loader(self.train_ds, self.cfg.batch, self.cfg.workers):
            yield x.to(self.dev, non_blocking=True), y.to(self.dev, non_blocking=True)

    def loss(self, output, y):
        return nn.functional.l1_loss(output.float(), y)

    def validate(self):
        if not self.splits.val_ids:
            return None
        return {"score": _eval_entropy(self.model, self.val_ds, self.cfg, self.dev)["mae"]}

    def test(self):
        if self.targets is not None:
            m = _eval_entropy(self.model, self.val_ds, self.cfg, self.dev, baseline=self.mean)
            return {"val_mae": m["mae"], "val_rank_corr": m["rank_corr"], "baseline_mae": m["base_mae"],
                    "baseline_rank_corr": m["base_rank_corr"], "val_objects": m["n"]}
        test_ds = ShardStream(self.splits.test_dir, "objects", columns=OBJECT_COLUMNS)
        m = _eval_entropy(self.model, test_ds, self.cfg, self.dev, baseline=self.mean)
        return {"test_mae": m["mae"], "test_mse": m["mse"], "test_rank_corr": m["rank_corr"],
                "baseline_mae": m["base_mae"], "baseline_mse": m["base_mse"], "baseline_rank_corr": m["base_rank_corr"],
                "test_objects": m["n"]}

    def card(self):
        if self.targets is not None:
            return {"model": "EntropyNet", "target": "utility", "grid": self.splits.train.grid_size,
                    **self.splits.card(), "train_mean_utility": self.mean.tolist(), "yaw_weight": self.yaw_weight}
        return {"model": "EntropyNet", "grid": self.splits.train.grid_size, **self.splits.card(),
                "train_mean_entropy": self.mean.tolist()}


def train_entropy(train_dir: str | Path, test_dir: str | Path, out: str | Path, cfg: EntropyConfig,
                  checkpoint: str | Path | None = None, log=print) -> dict:
    """Train :class:`EntropyNet`; write ``out/model.pt``, ``card.json``, ``metrics.json``, ``history.csv``.

    ``model.pt`` and the test figures are those of the epoch with the lowest validation MAE.
    """
    torch.manual_seed(cfg.seed)
    out = Path(out)
    splits = Splits(train_dir, test_dir, 1.0, cfg.val_fraction, cfg.seed)
    with phase("entropy setup", log):
        task = EntropyTask(splits, cfg, device())
    h = _hash({"cfg": _resumable(cfg), "data": splits.data, "model": "entropy"})
    return fit(task, cfg, out, Path(checkpoint) if checkpoint else out / "checkpoint.pt", h, log)


def _mean_target(ds: ShardStream) -> np.ndarray:
    ds = ShardStream(ds.path, ds.kind, keep=ds.keep, columns=["object_id", "entropy", "voxels"], targets=ds.targets)
    ys = [y.numpy() for _, y in ds]
    return np.mean(ys, axis=0).astype(np.float32)


@torch.no_grad()
def _eval_entropy(model, ds, cfg, dev, baseline=None) -> dict:
    """MAE, MSE and mean per-object rank correlation of the model (and of the constant
    ``baseline`` map) against the stream's targets."""
    from .utility import rank_correlation

    model.eval()
    ae = se = bae = bse = rc = brc = 0.0
    n = 0
    for x, y in loader(ds, cfg.batch, 0):
        with autocast(dev.type, cfg.precision):
            p = model(x.to(dev)).float().cpu()
        ae += (p - y).abs().mean(1).sum().item()
        se += ((p - y) ** 2).mean(1).sum().item()
        rc += sum(rank_correlation(a, b) for a, b in zip(p.numpy(), y.numpy()))
        if baseline is not None:
            b = torch.from_numpy(baseline).float()
            bae += (b - y).abs().mean(1).sum().item()
            bse += ((b - y) ** 2).mean(1).sum().item()
            brc += sum(rank_correlation(baseline, t) for t in y.numpy())
        n += len(y)
    n = max(n, 1)
    return {"mae": ae / n, "mse": se / n, "base_mae": bae / n, "base_mse": bse / n, "rank_corr": rc / n,
            "base_rank_corr": brc / n, "n": n}


# ---------------------------------------------------------------- classifier
def kept_count(n_objects: int, n_views: int, fraction: float) -> int:
    """How many of the ``n_objects * n_views`` training views a view fraction keeps:
    ``round(fraction * n_objects * n_views)``, and at least one per object."""
    return min(n_objects * n_views, max(n_objects, int(round(fraction * n_objects * n_views))))


def kept_views(n_objects: int, n_views: int, fraction: float, seed: list[int]) -> np.ndarray:
    """(n_objects, n_views) bool: the training views a view fraction keeps (Table 3 as the
    paper measures it: a seeded random ``fraction`` of all the training views), drawn once.
    Every object keeps one view drawn uniformly from its own, then the rest of
    :func:`kept_count` are drawn uniformly from all the others, so every object is represented."""
    rng = np.random.default_rng(seed)
    keep = np.zeros((n_objects, n_views), bool)
    keep[np.arange(n_objects), rng.integers(0, n_views, n_objects)] = True
    rest = np.flatnonzero(~keep.ravel())
    more = kept_count(n_objects, n_views, fraction) - n_objects
    keep.ravel()[rng.choice(rest, size=more, replace=False)] = True
    return keep


def epoch_views(n_objects: int, n_views: int, k: int, rng: np.random.Generator,
                kept: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """One epoch's training views, shuffled: ``(object_index, view)`` arrays; ``k`` distinct
    views drawn per object (``k`` = 0 or >= ``n_views``: every view of every object). With
    ``kept`` ((n_objects, n_views) bool, :func:`kept_views`), the draw is among each object's
    kept views, all of them where it keeps ``k`` or fewer."""
    if kept is not None:
        keys = rng.random((n_objects, n_views)) + ~kept        # kept views first, in random order
        k = n_views if k <= 0 else min(k, n_views)
        pick = np.argsort(keys, axis=1)[:, :k]
        ok = np.take_along_axis(kept, pick, axis=1)
        obj, view = np.nonzero(ok)[0], pick[ok]
    elif k <= 0 or k >= n_views:
        obj, view = np.repeat(np.arange(n_objects), n_views), np.tile(np.arange(n_views), n_objects)
    else:
        obj = np.repeat(np.arange(n_objects), k)
        view = np.argsort(rng.random((n_objects, n_views)), axis=1)[:, :k].ravel()
    order = rng.permutation(len(obj))
    return obj[order], view[order]


class ClassifierTask(Task):
    name, metric, rate = "classifier", "loss", "views_per_s"

    def __init__(self, splits: Splits, cfg: ClassifierConfig, dev, cache_dir: Path, out: Path, log=print,
                 run_test: bool = True):
        from .viewcache import load_view_caches

        self.splits, self.cfg, self.dev, self.cache_dir, self.out, self.log = splits, cfg, dev, cache_dir, out, log
        self.run_test = run_test
        tr = splits.train
        self.n_views = tr.n_views
        self.model = ViewClassifier(len(tr.classes), tr.n_views, cfg.backbone, width=cfg.width)
        if cfg.weights:
            k = self.model.load_backbone_weights(cfg.weights)
            log(f"classifier: loaded {k} backbone tensors from {cfg.weights}")
        self.model.to(dev).to(memory_format=torch.channels_last)
        sizes = [cfg.input_size] + ([cfg.coarse_size] if cfg.coarse_epochs else [])
        caches = load_view_caches(splits.train_dir, sizes, cache_dir, log=log)   # one decoding for both
        cache = caches[cfg.input_size]
        index = {o: i for i, o in enumerate(cache.object_ids)}
        self.train_idx = np.array(sorted(index[o] for o in splits.train_ids), np.int64)
        val_idx = np.array(sorted(index[o] for o in splits.val_ids), np.int64)
        k = cfg.views_per_object if 0 < cfg.views_per_object < tr.n_views else tr.n_views
        self.kept = None        # the view fraction's training views (subsample: views), drawn once
        if cfg.subsample == "views" and cfg.train_fraction < 1:
            self.kept = kept_views(len(self.train_idx), tr.n_views, cfg.train_fraction, [cfg.seed, 3])
            log(f"classifier: {int(self.kept.sum())} of {self.kept.size} training views kept "
                f"(train_fraction {cfg.train_fraction:g} of the views), every object keeping 1 to "
                f"{int(self.kept.sum(1).max())}")
        per_epoch = len(self.train_idx) * k if self.kept is None else int(np.minimum(self.kept.sum(1), k).sum())
        self.steps_per_epoch = math.ceil(per_epoch / cfg.batch)
        self.images, self.labels = cache.images, torch.from_numpy(cache.labels)
        self.val_labels = cache.labels[val_idx]
        self.val_views = view_subset(len(val_idx), self.n_views, cfg.val_views, [cfg.seed, 1])
        self.val_images = cache.images[val_idx[:, None], self.val_views]   # gathered once
        self.coarse_images = None
        if cfg.coarse_epochs:   # the same split, so the same object order
            self.coarse_images = caches[cfg.coarse_size].images

    def batches(self, epoch):
        cfg = self.cfg
        obj, view = epoch_views(len(self.train_idx), self.n_views, cfg.views_per_object,
                                np.random.default_rng([cfg.seed, epoch]), self.kept)
        obj = self.train_idx[obj]
        aug, gen = Augment.from_config(cfg), torch.Generator().manual_seed(cfg.seed * 100_003 + epoch)
        images = self.coarse_images if self.coarse(epoch) else self.images
        for b in range(0, len(obj), cfg.batch):
            o, v = obj[b:b + cfg.batch], view[b:b + cfg.batch]
            x = preprocess_views(images[o, v])
            if aug:
                x = augment_views(x, aug, gen)
            yield x.to(self.dev, non_blocking=True), (self.labels[o].to(self.dev), torch.from_numpy(v).to(self.dev))

    def loss(self, output, targets):
        (lc, lv), (label, view) = output, targets
        ls = self.cfg.label_smoothing
        return (nn.functional.cross_entropy(lc.float(), label, label_smoothing=ls) +
                nn.functional.cross_entropy(lv.float(), view, label_smoothing=ls))

    def validate(self):
        if not len(self.val_labels):
            return None
        v = _eval_classifier(self.model, self.val_images, self.val_labels, self.dev, self.cfg.precision,
                             self.val_views)
        return {"score": v["loss"], "val_class_acc": v["class_acc"], "val_view_acc": v["view_acc"]}

    def coarse(self, epoch) -> bool:
        """Whether ``epoch`` (0-based) trains on views of ``coarse_size`` (progressive resizing)."""
        return epoch < self.cfg.coarse_epochs

    def validates(self, epoch):
        """The last ``val_epochs`` (0: all) but never a coarse one: the model is validated
        and tested at ``input_size`` only."""
        cfg = self.cfg
        return not self.coarse(epoch) and (cfg.val_epochs <= 0 or epoch >= cfg.epochs - cfg.val_epochs)

    def columns(self, epoch):
        return {"input_size": self.cfg.coarse_size if self.coarse(epoch) else self.cfg.input_size}

    def test(self):
        from .viewcache import load_view_cache

        fraction = {"train_fraction": self.cfg.train_fraction, "subsample": self.cfg.subsample}
        if not self.run_test:
            return fraction
        cache = load_view_cache(self.splits.test_dir, self.cfg.input_size, self.cache_dir, log=self.log)
        views = view_subset(len(cache.labels), self.n_views, self.cfg.test_views, [self.cfg.seed, 2])
        t = _eval_classifier(self.model, cache.images[np.arange(len(views))[:, None], views], cache.labels,
                             self.dev, self.cfg.precision, views)
        classes = self.splits.train.classes
        self.out.mkdir(parents=True, exist_ok=True)
        write_csv(self.out / "confusion.csv", ["actual", "predicted"],
                  [(classes[a], classes[p]) for a, p in t["pairs"]])
        return {"test_class_acc": t["class_acc"], "test_view_acc": t["view_acc"], "test_views": t["n"],
                "chance_class_acc": 1 / len(classes), "chance_view_acc": 1 / self.n_views,
                **fraction, "train_views": (int(self.kept.sum()) if self.kept is not None
                                            else len(self.train_idx) * self.n_views)}

    def card(self):
        return {"model": "ViewClassifier", "backbone": self.cfg.backbone, "input_size": self.cfg.input_size,
                **self.splits.card()}


def train_classifier(train_dir: str | Path, test_dir: str | Path, out: str | Path, cfg: ClassifierConfig,
                     checkpoint: str | Path | None = None, cache_dir: str | Path | None = None, log=print,
                     exclude: set | None = None) -> dict:
    """Train :class:`ViewClassifier`; write ``out/model.pt``, ``card.json``, ``metrics.json``,
    ``history.csv`` and ``confusion.csv`` (test views: actual, predicted class).

    The views come from the splits' view caches at ``cfg.input_size`` (:mod:`pipeline.learn.viewcache`,
    in ``cache_dir``, default ``out/cache``; built on first use). Each epoch draws
    ``cfg.views_per_object`` views of every training object (with ``cfg.train_fraction`` < 1 and
    ``subsample: views``, among the views :func:`kept_views` keeps; with ``objects``, of
    that fraction of the objects); validation and test classify
    ``cfg.val_views`` and ``cfg.test_views`` seeded views per object (0: all of them).
    The first ``cfg.coarse_epochs`` train on views of ``cfg.coarse_size`` (a second view cache)
    and are not validated, so the kept epoch is one at ``cfg.input_size``; ``cfg.val_epochs``
    > 0 validates only the last that many epochs.
    ``model.pt`` and the test figures are those of the epoch with the lowest validation loss.
    ``exclude``: objects left out of training (cross-fitting); ``test_dir`` None: no test pass.
    """
    torch.manual_seed(cfg.seed)
    if cfg.threads:
        torch.set_num_threads(cfg.threads)
    out = Path(out)
    by_object = cfg.train_fraction if cfg.subsample == "objects" else 1.0
    splits = Splits(train_dir, test_dir or train_dir, by_object, cfg.val_fraction, cfg.seed, exclude)
    cache_dir = Path(cache_dir) if cache_dir is not None else out / "cache"
    with phase("classifier setup (view caches)", log):
        task = ClassifierTask(splits, cfg, device(), cache_dir, out, log, run_test=test_dir is not None)
    h = _hash({"cfg": _resumable(cfg), "data": splits.data, "model": "classifier",
               "exclude": ids_digest(exclude or ())})
    return fit(task, cfg, out, Path(checkpoint) if checkpoint else out / "checkpoint.pt", h, log)


def view_subset(n_objects: int, n_views: int, k: int, seed: list[int]) -> np.ndarray:
    """(n_objects, k) view indices per object (validated or tested): ``k`` distinct views
    drawn once (seeded by ``seed``, sorted), or every view when ``k`` is 0 or >= ``n_views``."""
    if k <= 0 or k >= n_views:
        return np.tile(np.arange(n_views), (n_objects, 1))
    rng = np.random.default_rng(seed)
    return np.sort(np.argsort(rng.random((n_objects, n_views)), axis=1)[:, :k], axis=1)


def _eval_classifier(model, images: np.ndarray, labels: np.ndarray, dev, precision: str = "auto",
                     views: np.ndarray | None = None) -> dict:
    """Every view of (n_objects, k, S, S) ``images`` -> loss (class + viewpoint
    cross-entropy, mean per view), accuracies and (actual, predicted) class pairs.
    ``views`` (n_objects, k): which viewpoint each image is (default: all, in order)."""
    n_obj, n_views = images.shape[:2]
    lc, lv = classify_views(model, images.reshape(n_obj * n_views, *images.shape[2:]), precision=precision)
    label = torch.from_numpy(np.repeat(np.asarray(labels, np.int64), n_views))
    view = (torch.arange(n_views).repeat(n_obj) if views is None
            else torch.from_numpy(np.asarray(views, np.int64).ravel()))
    n = max(len(label), 1)
    loss = (nn.functional.cross_entropy(lc, label, reduction="sum") +
            nn.functional.cross_entropy(lv, view, reduction="sum")).item()
    pc = lc.argmax(1)
    return {"loss": loss / n, "class_acc": (pc == label).sum().item() / n,
            "view_acc": (lv.argmax(1) == view).sum().item() / n, "n": len(label),
            "pairs": list(zip(label.tolist(), pc.tolist()))}
