"""Training the entropy model and the view classifier from shards (PyTorch).

Data streams from the shards: each DataLoader worker reads its share of the
Parquet row groups (or NPZ shards), shuffles within a buffer, and yields
tensors, so a split never has to fit in memory. Objects are held out for
validation (ReduceLROnPlateau watches the validation loss) and chosen for the
training fraction by object, never by view, from a seeded permutation.
Checkpoints after every epoch; a rerun with the same config resumes.
"""

from __future__ import annotations

import csv
import hashlib
import json
import math
import os
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np
import torch
from torch import nn
from torch.utils.data import DataLoader, IterableDataset, get_worker_info

from .errors import DatasetError
from .models import EntropyNet, ViewClassifier, preprocess_views
from .shards import SplitReader, write_json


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


class ShardStream(IterableDataset):
    """Rows of one split's ``objects`` or ``views`` shards, streamed and shuffled.

    ``keep``: object ids to yield (None: all). ``shuffle``: buffer size (0: file order).
    Each DataLoader worker reads a disjoint set of row groups; ``set_epoch`` reseeds.
    """

    def __init__(self, path: str | Path, kind: str, keep: set | None = None, shuffle: int = 0, seed: int = 0,
                 columns: list[str] | None = None):
        self.path, self.kind, self.keep, self.shuffle, self.seed = Path(path), kind, keep, shuffle, seed
        self.columns = columns
        self.epoch = 0
        self.reader = SplitReader(path)
        self.units = self._units()

    def set_epoch(self, epoch: int) -> None:
        self.epoch = epoch

    def _units(self):
        units = []
        for f in self.reader._files(self.kind):
            if self.reader.format == "parquet":
                import pyarrow.parquet as pq

                units += [(f, rg) for rg in range(pq.ParquetFile(f).num_row_groups)]
            else:
                units.append((f, None))
        return units

    def _read(self, f, rg):
        if rg is None:
            yield from self.reader._batches(f, self.columns)
            return
        import pyarrow.parquet as pq

        from .shards import _column

        t = pq.ParquetFile(f).read_row_group(rg, columns=self.columns)
        yield {n: _column(t.column(n)) for n in t.column_names}

    def __iter__(self):
        info = get_worker_info()
        wid, nw = (info.id, info.num_workers) if info else (0, 1)
        # one unit order for all workers (disjoint shares), one buffer rng per worker
        order = np.random.default_rng([self.seed, self.epoch]).permutation(len(self.units)) if self.shuffle \
            else np.arange(len(self.units))
        units = [self.units[j] for k, j in enumerate(order) if k % nw == wid]
        rng = np.random.default_rng([self.seed, self.epoch, wid])
        buf = []
        for f, rg in units:
            for batch in self._read(f, rg):
                for i in range(len(batch["object_id"])):
                    if self.keep is not None and batch["object_id"][i] not in self.keep:
                        continue
                    buf.append(self._row({k: batch[k][i] for k in batch}))
                    if self.shuffle and len(buf) >= self.shuffle:
                        yield buf.pop(int(rng.integers(len(buf))))
                    elif not self.shuffle:
                        yield buf.pop()
        if self.shuffle:
            for i in rng.permutation(len(buf)):
                yield buf[i]

    def _row(self, r):
        if self.kind == "objects":
            vox = self.reader.unpack_voxels(r["voxels"]).astype(np.float32)[None]
            return torch.from_numpy(vox), torch.from_numpy(np.array(r["entropy"], np.float32))
        from .depth import png_decode

        d = r["depth"]
        img = png_decode(d) if isinstance(d, bytes) else np.asarray(d)
        return torch.from_numpy(img.copy()), int(r["label"]), int(r["view"])


def loader(ds: ShardStream, batch: int, workers: int) -> DataLoader:
    return DataLoader(ds, batch_size=batch, num_workers=workers, persistent_workers=False,
                      pin_memory=torch.cuda.is_available())


# ---------------------------------------------------------------- config
SCHEDULES = ("plateau", "onecycle")


@dataclass
class EntropyConfig:
    epochs: int = 30
    batch: int = 16
    lr: float = 5e-5
    schedule: str = "plateau"   # plateau: ReduceLROnPlateau on the validation MAE (the paper); onecycle
    lr_factor: float = 0.3
    lr_min: float = 3e-7
    patience: int = 3
    filters: int = 8
    hidden: int = 512
    conv_dropout: float = 0.25
    fc_dropout: float = 0.5
    pool: int = 4
    val_fraction: float = 0.1
    seed: int = 0
    workers: int = 2


@dataclass
class ClassifierConfig:
    backbone: str = "mobilenet_v2"   # mobilenet_v2, vgg16 (the paper's) or convnet (small, for CPUs)
    width: int = 32                  # convnet: channels of its first stage
    weights: str | None = None
    image_size: int = 224            # the classifier's input size (views are resized once, viewcache)
    epochs: int = 10
    batch: int = 32
    views_per_object: int = 0        # views drawn per training object each epoch (0: all of them)
    lr: float = 1e-4
    schedule: str = "plateau"        # plateau: ReduceLROnPlateau on the validation loss (the paper); onecycle
    weight_decay: float = 0.0
    lr_factor: float = 0.5
    lr_min: float = 1e-8
    patience: int = 2
    train_fraction: float = 1.0
    val_fraction: float = 0.1
    seed: int = 0
    threads: int = 0                 # torch CPU threads (0: torch's default, one per core)


def from_params(cls, section: dict | None):
    names = {f.name for f in cls.__dataclass_fields__.values()}
    section = dict(section or {})
    unknown = set(section) - names
    if unknown:
        raise DatasetError(f"unknown {cls.__name__} params: {', '.join(sorted(unknown))}")
    cfg = cls(**section)
    if getattr(cfg, "schedule", "plateau") not in SCHEDULES:
        raise DatasetError(f"{cls.__name__}.schedule must be one of {', '.join(SCHEDULES)}, not {cfg.schedule!r}")
    return cfg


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
    opt = (torch.optim.AdamW(model.parameters(), lr=cfg.lr, weight_decay=wd) if wd
           else torch.optim.Adam(model.parameters(), lr=cfg.lr))
    if cfg.schedule == "onecycle":
        sched = torch.optim.lr_scheduler.OneCycleLR(opt, max_lr=cfg.lr, total_steps=max(1, cfg.epochs *
                                                                                        steps_per_epoch))
    else:
        sched = torch.optim.lr_scheduler.ReduceLROnPlateau(opt, factor=cfg.lr_factor, patience=cfg.patience,
                                                           min_lr=cfg.lr_min)
    return opt, sched


# ---------------------------------------------------------------- checkpoints
def save_checkpoint(path: Path, state: dict) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.tmp")
    torch.save(state, tmp)
    os.replace(tmp, path)


def load_checkpoint(path: Path, config_hash: str) -> dict | None:
    if not path.is_file():
        return None
    try:
        state = torch.load(path, map_location="cpu", weights_only=True)
    except Exception:
        return None
    return state if state.get("config_hash") == config_hash else None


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


def _write_history(path: Path, history: list[dict]) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.tmp")
    with open(tmp, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(history[0]))
        w.writeheader()
        w.writerows(history)
    os.replace(tmp, path)


# ---------------------------------------------------------------- entropy model
def train_entropy(train_dir: str | Path, test_dir: str | Path, out: str | Path, cfg: EntropyConfig,
                  checkpoint: str | Path | None = None, log=print) -> dict:
    """Train :class:`EntropyNet`; write ``out/model.pt``, ``card.json``, ``metrics.json``, ``history.csv``.

    ``model.pt`` and the test figures are those of the epoch with the lowest validation MAE.
    """
    torch.manual_seed(cfg.seed)
    out = Path(out)
    tr, te = SplitReader(train_dir), SplitReader(test_dir)
    if tr.classes != te.classes:
        raise DatasetError(f"train and test splits have different class lists ({len(tr.classes)} vs {len(te.classes)})")
    ids = object_ids(tr)
    train_ids, val_ids = choose_objects(ids, 1.0, cfg.val_fraction, cfg.seed)
    grid, n_views = tr.grid_size, tr.n_views
    cfg_hash = _hash({"cfg": _resumable(cfg), "data": data_hash(train_dir, test_dir), "model": "entropy"})
    dev = device()
    model = EntropyNet(grid, n_views, cfg.filters, cfg.hidden, cfg.conv_dropout, cfg.fc_dropout, cfg.pool).to(dev)
    opt, sched = make_optimizer(model, cfg, math.ceil(len(train_ids) / cfg.batch))
    scaler = torch.amp.GradScaler("cuda", enabled=dev.type == "cuda")
    ckpt_path = Path(checkpoint) if checkpoint else out / "checkpoint.pt"
    history, start = [], 0
    state = load_checkpoint(ckpt_path, cfg_hash)
    best = BestModel(state and state.get("best"))
    if state:
        model.load_state_dict(state["model"])
        opt.load_state_dict(state["opt"])
        sched.load_state_dict(state["sched"])
        history, start = state["history"], state["epoch"]
        log(f"entropy: resuming after epoch {start}")
    train_ds = ShardStream(train_dir, "objects", keep=train_ids, shuffle=256, seed=cfg.seed,
                           columns=["object_id", "voxels", "entropy"])
    val_ds = ShardStream(train_dir, "objects", keep=val_ids, columns=["object_id", "voxels", "entropy"])
    mean = _mean_target(train_ds)
    if not state:
        model.start_at(mean)
    for epoch in range(start, cfg.epochs):
        t0 = time.time()
        train_ds.set_epoch(epoch)
        model.train()
        tot, n = 0.0, 0
        for x, y in loader(train_ds, cfg.batch, cfg.workers):
            x, y = x.to(dev, non_blocking=True), y.to(dev, non_blocking=True)
            with torch.autocast(dev.type, dtype=torch.float16, enabled=dev.type == "cuda"):
                loss = nn.functional.l1_loss(model(x).float(), y)
            opt.zero_grad(set_to_none=True)
            scaler.scale(loss).backward()
            scaler.step(opt)
            scaler.update()
            if cfg.schedule == "onecycle":
                sched.step()
            tot, n = tot + loss.item() * len(x), n + len(x)
        val = _eval_entropy(model, val_ds, cfg, dev)["mae"] if val_ids else tot / max(n, 1)
        if cfg.schedule == "plateau":
            sched.step(val)
        kept = best.update(epoch + 1, val, model)
        history.append({"epoch": epoch + 1, "train_mae": tot / max(n, 1), "val_mae": val,
                        "lr": opt.param_groups[0]["lr"], "seconds": round(time.time() - t0, 2)})
        save_checkpoint(ckpt_path, {"config_hash": cfg_hash, "model": model.state_dict(), "opt": opt.state_dict(),
                                    "sched": sched.state_dict(), "history": history, "epoch": epoch + 1,
                                    "best": best.state()})
        log(f"entropy epoch {epoch + 1}/{cfg.epochs}: train MAE {tot / max(n, 1):.4f}, val MAE {val:.4f}, "
            f"lr {opt.param_groups[0]['lr']:.2e}" + (" (best so far)" if kept else ""))
    best.restore(model)
    test_ds = ShardStream(test_dir, "objects", columns=["object_id", "voxels", "entropy"])
    m = _eval_entropy(model, test_ds, cfg, dev, baseline=mean)
    metrics = {"test_mae": m["mae"], "test_mse": m["mse"], "baseline_mae": m["base_mae"],
               "baseline_mse": m["base_mse"], "test_objects": m["n"], "epochs": len(history),
               "best_epoch": best.epoch, "best_val_mae": best.score}
    _finish(out, model, metrics, history, {
        "model": "EntropyNet", "params": asdict(cfg), "data": data_hash(train_dir, test_dir), "grid": grid,
        "data_params": tr.manifest["params"], "best_epoch": best.epoch,
        "n_views": n_views, "classes": tr.classes, "train_objects": len(train_ids), "val_objects": len(val_ids),
        "train_mean_entropy": mean.tolist()})
    return metrics


def _mean_target(ds: ShardStream) -> np.ndarray:
    ds = ShardStream(ds.path, ds.kind, keep=ds.keep, columns=["object_id", "entropy", "voxels"])
    ys = [y.numpy() for _, y in ds]
    return np.mean(ys, axis=0).astype(np.float32)


@torch.no_grad()
def _eval_entropy(model, ds, cfg, dev, baseline=None) -> dict:
    model.eval()
    ae = se = bae = bse = 0.0
    n = 0
    for x, y in loader(ds, cfg.batch, 0):
        p = model(x.to(dev)).float().cpu()
        ae += (p - y).abs().mean(1).sum().item()
        se += ((p - y) ** 2).mean(1).sum().item()
        if baseline is not None:
            b = torch.from_numpy(baseline).float()
            bae += (b - y).abs().mean(1).sum().item()
            bse += ((b - y) ** 2).mean(1).sum().item()
        n += len(y)
    n = max(n, 1)
    return {"mae": ae / n, "mse": se / n, "base_mae": bae / n, "base_mse": bse / n, "n": n}


# ---------------------------------------------------------------- classifier
def epoch_views(n_objects: int, n_views: int, k: int, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """One epoch's training views, shuffled: ``(object_index, view)`` arrays; ``k`` distinct
    views drawn per object (``k`` = 0 or >= ``n_views``: every view of every object)."""
    if k <= 0 or k >= n_views:
        obj, view = np.repeat(np.arange(n_objects), n_views), np.tile(np.arange(n_views), n_objects)
    else:
        obj = np.repeat(np.arange(n_objects), k)
        view = np.argsort(rng.random((n_objects, n_views)), axis=1)[:, :k].ravel()
    order = rng.permutation(len(obj))
    return obj[order], view[order]


def train_classifier(train_dir: str | Path, test_dir: str | Path, out: str | Path, cfg: ClassifierConfig,
                     checkpoint: str | Path | None = None, cache_dir: str | Path | None = None, log=print) -> dict:
    """Train :class:`ViewClassifier`; write ``out/model.pt``, ``card.json``, ``metrics.json``,
    ``history.csv`` and ``confusion.csv`` (test views: actual, predicted class).

    The views come from the splits' view caches at ``cfg.image_size`` (:mod:`pipeline.viewcache`,
    in ``cache_dir``, default ``out/cache``; built on first use). Each epoch draws
    ``cfg.views_per_object`` views of every training object; validation and test use all views.
    ``model.pt`` and the test figures are those of the epoch with the lowest validation loss.
    """
    from .viewcache import load_view_cache

    torch.manual_seed(cfg.seed)
    if cfg.threads:
        torch.set_num_threads(cfg.threads)
    out = Path(out)
    tr, te = SplitReader(train_dir), SplitReader(test_dir)
    if tr.classes != te.classes:
        raise DatasetError(f"train and test splits have different class lists ({tr.classes} vs {te.classes})")
    n_views = tr.n_views
    ids = object_ids(tr)
    train_ids, val_ids = choose_objects(ids, cfg.train_fraction, cfg.val_fraction, cfg.seed)
    cfg_hash = _hash({"cfg": _resumable(cfg), "data": data_hash(train_dir, test_dir), "model": "classifier"})
    dev = device()
    model = ViewClassifier(len(tr.classes), n_views, cfg.backbone, width=cfg.width)
    if cfg.weights:
        k = model.load_backbone_weights(cfg.weights)
        log(f"classifier: loaded {k} backbone tensors from {cfg.weights}")
    model.to(dev).to(memory_format=torch.channels_last)
    cache_dir = Path(cache_dir) if cache_dir is not None else out / "cache"
    train_cache = load_view_cache(train_dir, cfg.image_size, cache_dir, log=log)
    index = {o: i for i, o in enumerate(train_cache.object_ids)}
    train_idx = np.array(sorted(index[o] for o in train_ids), np.int64)
    val_idx = np.array(sorted(index[o] for o in val_ids), np.int64)
    per_epoch = len(train_idx) * (cfg.views_per_object if 0 < cfg.views_per_object < n_views else n_views)
    opt, sched = make_optimizer(model, cfg, math.ceil(per_epoch / cfg.batch))
    scaler = torch.amp.GradScaler("cuda", enabled=dev.type == "cuda")
    ckpt_path = Path(checkpoint) if checkpoint else out / "checkpoint.pt"
    history, start = [], 0
    state = load_checkpoint(ckpt_path, cfg_hash)
    best = BestModel(state and state.get("best"))
    if state:
        model.load_state_dict(state["model"])
        opt.load_state_dict(state["opt"])
        sched.load_state_dict(state["sched"])
        history, start = state["history"], state["epoch"]
        log(f"classifier: resuming after epoch {start}")
    images, labels = train_cache.images, torch.from_numpy(train_cache.labels)
    val_images, val_labels = images[val_idx], train_cache.labels[val_idx]   # gathered once, not per epoch
    for epoch in range(start, cfg.epochs):
        t0 = time.time()
        model.train()
        obj, view = epoch_views(len(train_idx), n_views, cfg.views_per_object, np.random.default_rng([cfg.seed, epoch]))
        obj = train_idx[obj]
        tot, n = 0.0, 0
        for b in range(0, len(obj), cfg.batch):
            o, v = obj[b:b + cfg.batch], view[b:b + cfg.batch]
            x = preprocess_views(images[o, v]).to(dev, non_blocking=True)
            label, vt = labels[o].to(dev), torch.from_numpy(v).to(dev)
            with torch.autocast(dev.type, dtype=torch.float16, enabled=dev.type == "cuda"):
                lc, lv = model(x)
                loss = nn.functional.cross_entropy(lc.float(), label) + nn.functional.cross_entropy(lv.float(), vt)
            opt.zero_grad(set_to_none=True)
            scaler.scale(loss).backward()
            scaler.step(opt)
            scaler.update()
            if cfg.schedule == "onecycle":
                sched.step()
            tot, n = tot + loss.item() * len(o), n + len(o)
        seconds = time.time() - t0
        v = _eval_classifier(model, val_images, val_labels, dev) if len(val_idx) else None
        val_loss = v["loss"] if v else tot / max(n, 1)
        if cfg.schedule == "plateau":
            sched.step(val_loss)
        kept = best.update(epoch + 1, val_loss, model)
        history.append({"epoch": epoch + 1, "train_loss": tot / max(n, 1), "val_loss": val_loss,
                        "val_class_acc": v["class_acc"] if v else float("nan"),
                        "val_view_acc": v["view_acc"] if v else float("nan"),
                        "lr": opt.param_groups[0]["lr"], "seconds": round(seconds, 2),
                        "views_per_s": round(n / max(seconds, 1e-9), 1)})
        save_checkpoint(ckpt_path, {"config_hash": cfg_hash, "model": model.state_dict(), "opt": opt.state_dict(),
                                    "sched": sched.state_dict(), "history": history, "epoch": epoch + 1,
                                    "best": best.state()})
        log(f"classifier epoch {epoch + 1}/{cfg.epochs}: train loss {tot / max(n, 1):.4f}, val loss {val_loss:.4f}"
            + (f", val class acc {v['class_acc']:.3f}, val view acc {v['view_acc']:.3f}" if v else "")
            + f", {n / max(seconds, 1e-9):.0f} views/s" + (" (best so far)" if kept else ""))
    best.restore(model)
    test_cache = load_view_cache(test_dir, cfg.image_size, cache_dir, log=log)
    test = _eval_classifier(model, test_cache.images, test_cache.labels, dev)
    metrics = {"test_class_acc": test["class_acc"], "test_view_acc": test["view_acc"], "test_views": test["n"],
               "chance_class_acc": 1 / len(tr.classes), "chance_view_acc": 1 / n_views, "epochs": len(history),
               "best_epoch": best.epoch, "train_fraction": cfg.train_fraction}
    out.mkdir(parents=True, exist_ok=True)
    tmp = out / ".confusion.csv.tmp"
    with open(tmp, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["actual", "predicted"])
        w.writerows((tr.classes[a], tr.classes[p]) for a, p in test["pairs"])
    os.replace(tmp, out / "confusion.csv")
    _finish(out, model, metrics, history, {
        "model": "ViewClassifier", "backbone": cfg.backbone, "params": asdict(cfg),
        "data_params": tr.manifest["params"], "best_epoch": best.epoch,
        "data": data_hash(train_dir, test_dir), "classes": tr.classes, "n_views": n_views,
        "image_size": cfg.image_size, "train_objects": len(train_ids), "val_objects": len(val_ids)})
    return metrics


@torch.no_grad()
def classify_views(model: nn.Module, views_u8: np.ndarray, batch: int = 256) -> tuple[torch.Tensor, torch.Tensor]:
    """(N, S, S) uint8 views at the model's input size -> (class logits, viewpoint logits), float32 on the CPU."""
    model.eval()
    dev = next(model.parameters()).device
    cs, vs = [], []
    for b in range(0, len(views_u8), batch):
        lc, lv = model(preprocess_views(np.ascontiguousarray(views_u8[b:b + batch])).to(dev))
        cs.append(lc.float().cpu())
        vs.append(lv.float().cpu())
    if not cs:
        return torch.zeros(0), torch.zeros(0)
    return torch.cat(cs), torch.cat(vs)


def _eval_classifier(model, images: np.ndarray, labels: np.ndarray, dev) -> dict:
    """Every view of (n_objects, n_views, S, S) ``images`` -> loss (class + viewpoint
    cross-entropy, mean per view), accuracies and (actual, predicted) class pairs."""
    n_obj, n_views = images.shape[:2]
    lc, lv = classify_views(model, images.reshape(n_obj * n_views, *images.shape[2:]))
    label = torch.from_numpy(np.repeat(np.asarray(labels, np.int64), n_views))
    view = torch.arange(n_views).repeat(n_obj)
    n = max(len(label), 1)
    loss = (nn.functional.cross_entropy(lc, label, reduction="sum") +
            nn.functional.cross_entropy(lv, view, reduction="sum")).item()
    pc = lc.argmax(1)
    return {"loss": loss / n, "class_acc": (pc == label).sum().item() / n,
            "view_acc": (lv.argmax(1) == view).sum().item() / n, "n": len(label),
            "pairs": list(zip(label.tolist(), pc.tolist()))}


def _finish(out: Path, model, metrics: dict, history: list, card: dict) -> None:
    out.mkdir(parents=True, exist_ok=True)
    save_checkpoint(out / "model.pt", {"state_dict": model.state_dict(), "card": card})
    write_json(out / "card.json", {**card, "metrics": metrics})
    write_json(out / "metrics.json", metrics)
    if history:
        _write_history(out / "history.csv", history)


def load_model(path: str | Path, expect_classes: list[str] | None = None):
    """Load a trained model file (``model.pt``) -> ``(model, card)``, on the CPU, eval mode."""
    path = Path(path)
    if not path.is_file():
        raise DatasetError(f"{path}: model file not found (run `dvc repro` to train)")
    blob = torch.load(path, map_location="cpu", weights_only=True)
    card = blob["card"]
    if expect_classes is not None and card["classes"] != list(expect_classes):
        raise DatasetError(f"{path}: trained on classes {card['classes']}, the data has {list(expect_classes)}")
    p = card["params"]
    if card["model"] == "EntropyNet":
        model = EntropyNet(card["grid"], card["n_views"], p["filters"], p["hidden"], p["conv_dropout"],
                           p["fc_dropout"], p["pool"])
    else:
        model = ViewClassifier(len(card["classes"]), card["n_views"], card["backbone"], width=p.get("width", 32))
    model.load_state_dict(blob["state_dict"])
    return model.eval(), card
