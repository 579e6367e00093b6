"""The per-model recipes: the entropy model (and the utility model, the same network on
another target) and the view classifier, each a :class:`pipeline.learn.loop.Task` trained by
:func:`pipeline.learn.loop.fit`. :class:`EntropyTask` streams voxel grids from the shards
(:mod:`pipeline.learn.torchdata`); :class:`ClassifierTask` indexes views from the splits' view
caches (:mod:`pipeline.learn.viewcache`). The classifier's training fraction keeps either that
fraction of the training views (``subsample: views``, the paper's Table 3: :func:`kept_views`)
or of the training objects (``objects``, :func:`pipeline.learn.splits.choose_objects`).
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import torch
from torch import nn

from ..config import ClassifierConfig, EntropyConfig
from ..core.fileio import write_csv
from ..core.timing import phase
from .augment import Augment, augment_views
from .checkpoints import _hash, _resumable
from .loop import Task, device, fit
from .models import EntropyNet, ViewClassifier, autocast, classify_views, preprocess_views
from .splits import Splits, ids_digest
from .torchdata import ShardStream, loader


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
