"""The evaluation's records: each object in its canonical pose with the predictions on all its
views (:class:`ObjectRecord`), made once and read by every table (:mod:`pipeline.learn.view_tables`)
and by the end-to-end experiments (:mod:`pipeline.learn.end_to_end`)."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..config import SelectConfig
from ..data.shards import SplitReader
from .adaptive import ShapePrior, shape_prior
from .infer import NetworkPredictor, Predictor
from .pose import half_turn_iou, symmetry_steps
from .utility import view_utility


@dataclass
class ObjectRecord:
    """One test object in its canonical pose, with the predictions on all its views."""

    object_id: str
    class_name: str
    label: int
    source: str                 # mesh path relative to the dataset root
    entropy: np.ndarray         # (n_views,) true entropies
    emap: np.ndarray            # (rings, azimuths) predicted entropy map
    class_probs: np.ndarray     # (n_views, n_classes)
    view_probs: np.ndarray      # (n_views, n_views)
    symmetric: set              # azimuth turns (steps) under which the object matches itself
    umap: np.ndarray | None = None      # (rings, azimuths) predicted utility map (None: no utility model)
    utility: np.ndarray | None = None   # (n_views,) true utilities under this classifier (pipeline.learn.utility)
    shape: dict | None = None   # the shape network's heads on the grid (class, yaw softmaxes; entropy, utility maps)


def record_prior(rec: ObjectRecord, sel: SelectConfig) -> ShapePrior | None:
    """The shape prior of a record under ``sel``'s weights (None: no shape network or no prior)."""
    return None if rec.shape is None else shape_prior(sel, rec.shape["class"], rec.shape["yaw"],
                                                      rec.shape.get("half_turn_iou", 0.0))


def object_records(reader: SplitReader, pred: Predictor, sources: dict[str, str], limit: int | None = None,
                   keep: set | None = None, log=print, batch: int = 32) -> list[ObjectRecord]:
    """Classify all views of each object (``keep``: only these ids) and predict its entropy map;
    the networks run on ``batch`` objects at a time."""
    n_r, n_a, n_v = pred.rig.n_rings, pred.rig.n_azimuths, reader.n_views
    from ..geometry.depth import png_decode

    out: list[ObjectRecord] = []
    pending: list[tuple[dict, np.ndarray]] = []

    def flush():
        if not pending:
            return
        cp, vp = pred.classify(np.concatenate([d for _, d in pending]))
        vox = np.stack([np.asarray(o["voxels"]) for o, _ in pending])
        sh = pred.shape_outputs(vox)
        emaps = pred.grid_maps("entropy", vox, sh)
        try:
            umaps = pred.grid_maps("utility", vox, sh)
        except NotImplementedError:
            umaps = [None] * len(pending)
        for j, (o, depth) in enumerate(pending):
            views = slice(j * n_v, (j + 1) * n_v)
            sym = symmetry_steps(depth, n_r, n_a)
            out.append(ObjectRecord(o["object_id"], o["class_name"], int(o["label"]),
                                    sources.get(o["object_id"], ""), np.asarray(o["entropy"]), emaps[j],
                                    cp[views], vp[views], sym, umaps[j],
                                    view_utility(cp[views], vp[views], int(o["label"]), sym, n_a, pred.yaw_weight),
                                    None if sh is None else {**{h: a[j] for h, a in sh.items()},
                                                             "half_turn_iou": half_turn_iou(vox[j])}))
        pending.clear()
        log(f"evaluate: {len(out)} objects classified")

    views = reader.views(decode=False)   # PNGs decoded only for the objects kept
    for o in reader.objects():
        imgs = [next(views) for _ in range(n_v)]
        assert all(v["object_id"] == o["object_id"] for v in imgs), "views out of step with objects"
        if keep is not None and o["object_id"] not in keep:
            continue
        if limit is not None and len(out) + len(pending) >= limit:
            break
        pending.append((o, np.stack([png_decode(v["depth"]) if isinstance(v["depth"], bytes) else v["depth"]
                                     for v in imgs])))
        if len(pending) == batch:
            flush()
    flush()
    return out


def validation_records(train_dir: str | Path, pred: "NetworkPredictor", log=print) -> list[ObjectRecord]:
    """Records of the training objects that every model held out for validation (their cards'
    ``val_fraction`` and ``seed``): the data to choose a view selection on without the test split.
    (The fold classifiers of the utility labels never train on them either.)"""
    from .splits import choose_objects

    reader = SplitReader(train_dir)
    ids = [o["object_id"] for o in reader.objects(columns=["object_id"])]
    held_out = None
    for card in (pred.card, pred.entropy_card, pred.utility_card, getattr(pred, "shape_card", None)):
        if card is None:
            continue
        _, val = choose_objects(ids, 1.0, card["params"]["val_fraction"], card["params"]["seed"])
        held_out = val if held_out is None else held_out & val
    return object_records(reader, pred, {}, keep=held_out, log=log)
