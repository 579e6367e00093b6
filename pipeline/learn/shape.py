"""The shape network: class, yaw, entropy map and utility map from the voxel grid alone.

It trains on the training objects turned about +Z by every azimuth step of the rig
(:mod:`pipeline.learn.turns`, voxelized once and cached), from scratch. The targets of turn
``s`` of an object (:func:`turned_targets`): its class; the yaw ``s`` (counter-clockwise
steps, :mod:`pipeline.learn.pose`'s convention); its entropy and utility maps shifted by
``s`` azimuth steps, since the turned object's view from azimuth ``a`` is its canonical view
from azimuth ``a - s`` (exact for the rendering; the cube normalization of a turn that is
not a multiple of 90 degrees rescales the object a little, which the shifted maps ignore).

Loss: cross-entropy of the class and of the yaw, plus ``map_weight`` times the L1 error of
each map head in units of its targets' mean absolute deviation (so both maps weigh alike).
Validation: the same loss on the held-out objects, one seeded turn each; the kept model is
the epoch of lowest validation loss. :func:`train_shape` writes the metrics on the
validation objects at every turn and on the test split's canonical grids.
"""

from __future__ import annotations

import math
from dataclasses import asdict
from pathlib import Path

import numpy as np
import torch
from torch import nn

from ..config import DataSpec, ShapeConfig
from ..core.errors import DatasetError
from ..core.timing import phase
from .turns import unpack_grids
from .models import ShapeNet, autocast
from .checkpoints import _hash
from .loop import Task, device, fit
from .splits import Splits


def turned_targets(maps: np.ndarray, turns: np.ndarray, n_azimuths: int) -> np.ndarray:
    """(N, n_views) per-view maps of canonical objects -> the maps of those objects turned by
    ``turns`` (N,) azimuth steps: view ``(r, a)`` of the turned object is view ``(r, a - s)``."""
    maps = np.asarray(maps)
    n = len(maps)
    grid = maps.reshape(n, -1, n_azimuths)
    a = (np.arange(n_azimuths)[None, :] - np.asarray(turns, int)[:, None]) % n_azimuths   # (N, A)
    return np.take_along_axis(grid, np.broadcast_to(a[:, None, :], grid.shape), axis=2).reshape(n, -1)


class ObjectSet:
    """Objects for the shape network: packed turned grids (N, T, B) uint8, labels (N,),
    entropy and utility maps (N, n_views) in the canonical pose."""

    def __init__(self, ids, packed, labels, entropy, utility):
        self.ids = list(ids)
        self.packed, self.labels = packed, np.asarray(labels, np.int64)
        self.entropy, self.utility = np.asarray(entropy, np.float32), np.asarray(utility, np.float32)

    def __len__(self):
        return len(self.ids)

    def batch(self, idx, turns, grid: int, n_azimuths: int) -> tuple[torch.Tensor, dict]:
        """Inputs (B, 1, G, G, G) float and targets of objects ``idx`` at ``turns``."""
        idx, turns = np.asarray(idx), np.asarray(turns)
        x = torch.from_numpy(unpack_grids(self.packed[idx, turns], grid)).float().unsqueeze(1)
        y = {"class": torch.from_numpy(self.labels[idx]), "yaw": torch.from_numpy(turns.astype(np.int64)),
             "entropy": torch.from_numpy(turned_targets(self.entropy[idx], turns, n_azimuths)),
             "utility": torch.from_numpy(turned_targets(self.utility[idx], turns, n_azimuths))}
        return x, y


def mean_abs_dev(a: np.ndarray) -> float:
    a = np.asarray(a, np.float64)
    return float(max(np.abs(a - a.mean(0)).mean(), 1e-6))


class ShapeTask(Task):
    name, metric = "shape", "loss"

    def __init__(self, splits: Splits, cfg: ShapeConfig, dev, train: ObjectSet, val: ObjectSet, test: dict,
                 yaw_weight: float):
        self.splits, self.cfg, self.dev, self.yaw_weight = splits, cfg, dev, yaw_weight
        self.spec = DataSpec.from_params(splits.train.manifest["params"])
        self.n_az, self.grid = self.spec.rig.n_azimuths, splits.train.grid_size
        self.train, self.val, self.test_set = train, val, test
        self.model = ShapeNet(len(splits.train.classes), splits.train.n_views, self.n_az, cfg.trunks, cfg.width,
                              cfg.hidden, cfg.dropout, self.grid).to(dev)
        self.steps_per_epoch = math.ceil(len(train) * cfg.turns_per_object / cfg.batch)
        self.scale = {"entropy": mean_abs_dev(train.entropy), "utility": mean_abs_dev(train.utility)}
        self.mean = {"entropy": train.entropy.mean(0), "utility": train.utility.mean(0)}

    def start(self):
        self.model.start_at(self.mean["entropy"], self.mean["utility"])

    def draws(self, epoch: int) -> tuple[np.ndarray, np.ndarray]:
        """(objects, turns) of epoch ``epoch``: ``turns_per_object`` distinct turns of each
        training object, shuffled; seeded by ``(seed, epoch)``."""
        rng = np.random.default_rng([self.cfg.seed, epoch])
        k = min(self.cfg.turns_per_object, self.n_az)
        turns = np.argsort(rng.random((len(self.train), self.n_az)), axis=1)[:, :k]
        idx = np.repeat(np.arange(len(self.train)), k)
        order = rng.permutation(len(idx))
        return idx[order], turns.ravel()[order]

    def batches(self, epoch):
        idx, turns = self.draws(epoch)
        for b in range(0, len(idx), self.cfg.batch):
            x, y = self.train.batch(idx[b:b + self.cfg.batch], turns[b:b + self.cfg.batch], self.grid, self.n_az)
            yield x.to(self.dev), {k: v.to(self.dev) for k, v in y.items()}

    def loss(self, output, y):
        e, u, c, w = (o.float() for o in output)
        ce = nn.functional.cross_entropy
        l1 = nn.functional.l1_loss
        return (ce(c, y["class"]) + ce(w, y["yaw"]) + self.cfg.map_weight *
                (l1(e, y["entropy"]) / self.scale["entropy"] + l1(u, y["utility"]) / self.scale["utility"]))

    @torch.no_grad()
    def _outputs(self, objects: ObjectSet, turns: np.ndarray):
        self.model.eval()
        outs, ys, tot = [], [], 0.0
        for b in range(0, len(objects), 64):
            idx = np.arange(b, min(b + 64, len(objects)))
            x, y = objects.batch(idx, turns[idx], self.grid, self.n_az)
            with autocast(self.dev.type, self.cfg.precision):
                o = self.model(x.to(self.dev))
            o = tuple(t.float().cpu() for t in o)
            tot += self.loss(o, y).item() * len(idx)
            outs.append(o)
            ys.append(y)
        cat = lambda i: torch.cat([o[i] for o in outs]).numpy()  # noqa: E731
        return {h: cat(i) for i, h in enumerate(("entropy", "utility", "class", "yaw"))}, \
            {k: torch.cat([y[k] for y in ys]).numpy() for k in ys[0]}, tot / max(len(objects), 1)

    def validate(self):
        if not len(self.val):
            return None
        turns = np.random.default_rng([self.cfg.seed, 1]).integers(0, self.n_az, len(self.val))
        return {"score": self._outputs(self.val, turns)[2]}

    def test(self):
        from .utility import rank_correlation

        def figures(objects, turns_list, prefix, maps=("entropy", "utility")):
            got = {}
            rows = [self._outputs(objects, t)[:2] for t in turns_list]
            out = {h: np.concatenate([r[0][h] for r in rows]) for h in rows[0][0]}
            y = {k: np.concatenate([r[1][k] for r in rows]) for k in rows[0][1]}
            got[f"{prefix}class_acc"] = float((out["class"].argmax(1) == y["class"]).mean())
            got[f"{prefix}yaw_acc"] = float((out["yaw"].argmax(1) == y["yaw"]).mean())
            for m in maps:
                got[f"{prefix}{m}_mae"] = float(np.abs(out[m] - y[m]).mean())
                got[f"{prefix}{m}_rank_corr"] = float(np.mean([rank_correlation(a, b)
                                                                for a, b in zip(out[m], y[m])]))
            return got

        m = {}
        if len(self.val):
            m.update(figures(self.val, [np.full(len(self.val), s) for s in range(self.n_az)], "val_"))
            m["val_objects"] = len(self.val)
        t = self.test_set
        if len(t):
            m.update(figures(t, [np.zeros(len(t), int)], "test_", maps=("entropy",)))
            m["test_objects"] = len(t)
        return m

    def card(self):
        return {"model": "ShapeNet", "grid": self.grid, "n_azimuths": self.n_az, **self.splits.card(),
                "heads": ["entropy", "utility", "class", "yaw"], "yaw_weight": self.yaw_weight,
                "train_mean_entropy": self.mean["entropy"].tolist(),
                "train_mean_utility": self.mean["utility"].tolist()}


def _objects(reader, ids: set, packed: dict | None, utility: dict | None) -> ObjectSet:
    """The objects ``ids`` of a split in reader order (``packed`` None: their own grids, turn 0 only)."""
    from .turns import pack_grids

    keep, labels, ent, util, grids = [], [], [], [], []
    cols = ["object_id", "label", "entropy"] + ([] if packed is not None else ["voxels"])
    for o in reader.objects(columns=cols):
        if o["object_id"] not in ids:
            continue
        keep.append(o["object_id"])
        labels.append(int(o["label"]))
        ent.append(np.asarray(o["entropy"], np.float32))
        util.append(utility[o["object_id"]] if utility is not None else np.zeros_like(ent[-1]))
        grids.append(packed[o["object_id"]] if packed is not None else pack_grids(np.asarray(o["voxels"])[None]))
    b = grids[0].shape[-1] if grids else 0
    return ObjectSet(keep, np.stack(grids) if grids else np.zeros((0, 1, b), np.uint8), labels, ent, util)


def train_shape(train_dir: str | Path, test_dir: str | Path, manifest: str | Path, labels: str | Path,
                out: str | Path, cfg: ShapeConfig, turn_cache: str | Path, checkpoint: str | Path | None = None,
                progress: bool = True, log=print) -> dict:
    """Train :class:`ShapeNet`; write ``out/model.pt``, ``card.json``, ``metrics.json``, ``history.csv``.

    ``manifest``: the training split's input manifest (the meshes to turn, under its root);
    ``labels``: the utility labels (stage ``utility_labels``); ``turn_cache``: the folder of the
    turned grids (:class:`pipeline.learn.turns.TurnCache`)."""
    import hashlib

    from ..data.dataset import read_prepared
    from .turns import turn_grids
    from .crossfit import read_utility_labels

    torch.manual_seed(cfg.seed)
    out = Path(out)
    splits = Splits(train_dir, test_dir, 1.0, cfg.val_fraction, cfg.seed)
    targets, yaw_weight = read_utility_labels(labels)
    wanted = splits.train_ids | splits.val_ids
    missing = wanted - set(targets)
    if missing:
        raise DatasetError(f"{labels}: no utility labels for {len(missing)} objects, e.g. {sorted(missing)[0]}")
    prepared = read_prepared(manifest)
    entries = [{"object_id": e.object_id, "path": e.path, "sha256": e.sha256} for e in prepared.entries
               if e.object_id in wanted]
    absent = wanted - {e["object_id"] for e in entries}
    if absent:
        raise DatasetError(f"{manifest}: no mesh entry for {len(absent)} training objects, e.g. {sorted(absent)[0]}")
    spec = DataSpec.from_params(splits.train.manifest["params"])
    with phase("shape turned grids", log):
        packed = turn_grids(prepared.root, entries, spec, turn_cache, cfg.jobs, progress, log)
    with phase("shape setup", log):
        train = _objects(splits.train, splits.train_ids, packed, targets)
        val = _objects(splits.train, splits.val_ids, packed, targets)
        test = _objects(splits.test, {o["object_id"] for o in splits.test.objects(columns=["object_id"])}, None, None)
        task = ShapeTask(splits, cfg, device(), train, val, test, yaw_weight)
    digest = hashlib.sha256(Path(labels).read_bytes()).hexdigest()
    resumable = {k: v for k, v in asdict(cfg).items()
                 if k != "jobs" and not (k == "epochs" and cfg.schedule == "plateau")}
    h = _hash({"cfg": resumable, "data": splits.data, "model": "shape", "labels": digest})
    return fit(task, cfg, out, Path(checkpoint) if checkpoint else out / "checkpoint.pt", h, log)


@torch.no_grad()
def shape_outputs(model: ShapeNet, voxels: np.ndarray, precision: str = "auto", batch: int = 32) -> dict:
    """(N, G, G, G) bool grids -> {"entropy": (N, n_views), "utility": (N, n_views), "class": (N, C)
    softmax, "yaw": (N, n_azimuths) softmax}, float64 numpy."""
    model.eval()
    dev = next(model.parameters()).device
    parts = []
    for b in range(0, len(voxels), batch):
        x = torch.from_numpy(np.asarray(voxels[b:b + batch], np.float32)).unsqueeze(1).to(dev)
        with autocast(dev.type, precision):
            e, u, c, w = (t.float().cpu() for t in model(x))
        parts.append((e, u, torch.softmax(c, 1), torch.softmax(w, 1)))
    return {h: torch.cat([p[i] for p in parts]).double().numpy() for i, h in enumerate(("entropy", "utility", "class",
                                                                                          "yaw"))}
