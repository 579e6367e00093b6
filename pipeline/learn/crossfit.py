"""Cross-fitted view-utility labels and the utility model (stages ``utility_labels``, ``train_utility``).

:func:`utility_labels` trains one classifier per fold (:func:`pipeline.learn.train.train_classifier`
with the fold's objects excluded) and labels that fold's objects (:mod:`pipeline.learn.utility`);
:func:`train_utility` trains the entropy network (:class:`pipeline.learn.train.EntropyTask`) on
those labels.
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

import numpy as np
import torch

from ..config import ClassifierConfig, EntropyConfig, UtilityLabelConfig
from ..core.errors import DatasetError
from ..core.fileio import atomic_write, write_json
from ..core.timing import phase
from ..data.shards import SplitReader
from .checkpoints import _hash, _resumable
from .loop import device, fit
from .splits import Splits, object_ids
from .train import EntropyTask, train_classifier


def utility_labels(train_dir: str | Path, out: str | Path, cls_cfg: ClassifierConfig, cfg: UtilityLabelConfig,
                   checkpoints=None, cache_dir: str | Path | None = None, log=print) -> dict:
    """Out-of-sample view utilities of every object of the train split (cross-fitting).

    The objects are dealt into ``cfg.folds`` folds; the classifier of fold k
    (:meth:`UtilityLabelConfig.fold_config`: ``cls_cfg`` with ``cfg.epochs``, on views of
    ``cfg.input_size``) trains on the other folds' objects, never on the
    validation objects of ``cls_cfg`` (``val_fraction``, ``seed``), and labels the objects
    of fold k from all their views. Writes ``out/labels.parquet`` (object_id, fold, label,
    utility, class_prob, yaw_prob, symmetric), ``out/folds.json`` (per fold: the digest of
    the objects its model trained on and the objects it labelled), ``out/metrics.json``
    and the fold models under ``out/folds/<k>/``. Returns the metrics.
    """
    from .models import classify_views, load_model
    from .utility import assign_folds, object_utilities
    from .viewcache import load_view_cache

    reader = SplitReader(train_dir)
    reader.require_grid("the utility labels (view selection)")
    out = Path(out)
    ids = object_ids(reader)
    fold = dict(zip(ids, assign_folds(ids, cfg.folds, cfg.seed).tolist()))
    cache_dir = Path(cache_dir) if cache_dir is not None else out / "cache"
    fcfg = cfg.fold_config(cls_cfg)
    with phase("view cache", log):
        cache = load_view_cache(train_dir, fcfg.input_size, cache_dir, log=log)
    rig = reader.manifest["params"]
    labels, folds = {}, []
    for k in range(cfg.folds):
        mine = {o for o in ids if fold[o] == k}
        d = out / "folds" / str(k)
        ck = Path(checkpoints) / f"utility-fold{k}.pt" if checkpoints else None
        m = train_classifier(train_dir, None, d, fcfg, checkpoint=ck, cache_dir=cache_dir, log=log, exclude=mine)
        model, card = load_model(d / "model.pt")
        idx = np.array([i for i, o in enumerate(cache.object_ids) if o in mine], np.int64)

        def classify(views, model=model):
            lc, lv = classify_views(model, views, precision=fcfg.precision)
            return torch.softmax(lc, 1).numpy(), torch.softmax(lv, 1).numpy()

        with phase(f"labelling fold {k + 1}", log):
            u = object_utilities(classify, cache.images[idx], cache.labels[idx], rig["n_rings"], rig["n_azimuths"],
                                 cfg.yaw_weight)
        for j, i in enumerate(idx):
            labels[cache.object_ids[i]] = (k, int(cache.labels[i]), u["utility"][j], u["class_prob"][j],
                                           u["yaw_prob"][j], u["symmetric"][j])
        folds.append({"fold": k, "trained_on_sha256": card["train_ids_sha256"], "train_objects": card["train_objects"],
                      "labelled": sorted(mine), "best_val_loss": m["best_val_loss"]})
        log(f"utility labels: fold {k + 1}/{cfg.folds} labelled {len(idx)} objects")
    _write_labels(out / "labels.parquet", ids, labels, cfg.yaw_weight)
    write_json(out / "folds.json", folds)
    util = np.stack([labels[o][2] for o in ids])
    metrics = {"objects": len(ids), "folds": cfg.folds, "mean_utility": float(util.mean()),
               "mean_class_prob": float(np.mean([labels[o][3] for o in ids])),
               "mean_yaw_prob": float(np.mean([labels[o][4] for o in ids])),
               "fold_best_val_loss": [f["best_val_loss"] for f in folds]}
    write_json(out / "metrics.json", metrics)
    return metrics


def _write_labels(path: Path, ids: list[str], labels: dict, yaw_weight: float) -> None:
    import pyarrow as pa
    import pyarrow.parquet as pq

    cols = list(zip(*[labels[o] for o in ids]))
    table = pa.table({"object_id": ids, "fold": list(cols[0]), "label": list(cols[1]),
                      "utility": [c.tolist() for c in cols[2]], "class_prob": [c.tolist() for c in cols[3]],
                      "yaw_prob": [c.tolist() for c in cols[4]], "symmetric": list(cols[5])},
                     metadata={"yaw_weight": json.dumps(yaw_weight)})
    atomic_write(path, lambda f: pq.write_table(table, f))


def read_utility_labels(path: str | Path) -> tuple[dict[str, np.ndarray], float]:
    """``labels.parquet`` -> ({object_id: (n_views,) float32 utilities}, the labels' yaw_weight)."""
    import pyarrow.parquet as pq

    t = pq.read_table(path, columns=["object_id", "utility"])
    meta = t.schema.metadata or {}
    d = t.to_pydict()
    return ({o: np.asarray(u, np.float32) for o, u in zip(d["object_id"], d["utility"])},
            json.loads(meta.get(b"yaw_weight", b"0.5")))


def train_utility(train_dir: str | Path, labels: str | Path, out: str | Path, cfg: EntropyConfig,
                  checkpoint: str | Path | None = None, log=print) -> dict:
    """Train the utility model (:class:`EntropyNet` on the utility labels); write ``out/model.pt``,
    ``card.json`` (with the mean utility map of its training objects: the ``fixed`` rig),
    ``metrics.json`` (validation MAE and rank correlation, and those of the mean map)."""
    torch.manual_seed(cfg.seed)
    out = Path(out)
    targets, yaw_weight = read_utility_labels(labels)
    splits = Splits(train_dir, train_dir, 1.0, cfg.val_fraction, cfg.seed)
    missing = (splits.train_ids | splits.val_ids) - set(targets)
    if missing:
        raise DatasetError(f"{labels}: no utility labels for {len(missing)} objects, e.g. {sorted(missing)[0]}")
    with phase("utility setup", log):
        task = EntropyTask(splits, cfg, device(), targets=targets, yaw_weight=yaw_weight)
    digest = hashlib.sha256(Path(labels).read_bytes()).hexdigest()
    h = _hash({"cfg": _resumable(cfg), "data": splits.data, "model": "utility", "labels": digest})
    return fit(task, cfg, out, Path(checkpoint) if checkpoint else out / "checkpoint.pt", h, log)
