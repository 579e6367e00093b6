"""The paper's experiments on the test split (Tables 3-5, Fig. 8), as metrics and plots.

Each experiment is one function returning its table:

* :func:`single_view`: class and viewpoint accuracy over every test view (Table 3, "Full");
* :func:`multi_view`: class and pose (yaw) accuracy voting over the chosen views, beside
  all 60 views, k random views and the k views of highest true entropy (k = the number
  of views the predictor chose for that object) (Table 4), with the pose of each yaw
  fusion beside the configured one (:func:`pose_fusions`) and per class (:func:`pose_per_class`);
* :func:`adaptive`: the chosen views taken in order until the stopping rule
  (:mod:`pipeline.learn.adaptive`) stops: class and pose accuracy and the mean number of
  views, overall and per class; :func:`adaptive_sweep` the same for a grid of thresholds;
* :func:`selection_curve`: the same votes against the number of views k for each view
  selection strategy (:mod:`pipeline.learn.selection`);
* :func:`turned`: every test mesh turned about +Z by each multiple of 30 degrees,
  re-normalized, re-voxelized, re-rendered and predicted end to end (discrete pose:
  the paper's vote);
* :func:`continuous`: every test mesh turned by random (seeded) angles: median yaw
  error and accuracy within 15 and 30 degrees, of the continuous yaw and of the vote;
* :func:`noisy`: Gaussian noise of sigma on the normalized mesh's vertices (Table 5);
* :func:`shape_tables`: the shape network alone (class and pose from the voxels), the views
  alone and the two fused (:class:`pipeline.learn.adaptive.ShapePrior`), over all views, the
  chosen views and the adaptive views, overall, per class and as confusions; and its entropy and
  utility maps against the truth, beside the entropy and utility models';
* views chosen per class (Fig. 8), the confusion matrix, the objects called symmetric.

Symmetric objects: an object is symmetric under a turn of d azimuth steps when its own
60 canonical views, shifted by d in azimuth, match themselves: silhouette IoU >= 0.98 on
average and >= 0.95 in every view, and mean 8-bit depth difference <= 3 where both hit.
A yaw counts as correct when it differs from the true turn by such a d (d = 0 always).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..config import STRATEGIES, VOTES, EvalConfig, SelectConfig
from ..core.fileio import write_csv, write_json
from ..core.timing import phase
from ..data.dataset import read_prepared, safe_join
from ..data.shards import SplitReader
from ..geometry.meshio import load_mesh
from .adaptive import ShapePrior, shape_prior, views_taken
from .infer import NetworkPredictor, Prediction, Predictor, class_step, pose_step, vote_class
from .plots import adaptive_png, confusion_png, selection_curve_png, views_per_class_png
from .pose import half_turn_iou, ring_agreement, rotate_z, step_of, symmetry_steps, yaw_error
from .selection import SCORE_MAP, choose_views, random_views, top_views
from .utility import map_agreement, view_utility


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


def _vote(rec: ObjectRecord, views: list[int], n_a: int, vote: str = "majority", fusion: str = "vote",
          prior: ShapePrior | None = None) -> tuple[int, int]:
    """(class right, yaw right) of one object's vote over ``views``, in its canonical pose
    (``prior``: the shape's, the posteriors' start)."""
    c = class_step(rec.class_probs[views], vote, prior)
    return int(c == rec.label), int(pose_step(views, rec.view_probs[views], n_a, fusion, prior) in rec.symmetric)


def single_view(records: list[ObjectRecord]) -> dict:
    """Table 3 "Full": per-view class and viewpoint accuracy."""
    cls = np.concatenate([r.class_probs.argmax(1) == r.label for r in records])
    vp = np.concatenate([r.view_probs.argmax(1) == np.arange(len(r.view_probs)) for r in records])
    return {"class_acc": float(cls.mean()), "view_acc": float(vp.mean())}


def record_scores(rec: ObjectRecord, strategy: str, mean_utility=None) -> np.ndarray:
    """The (rings, azimuths) map ``strategy`` ranks one record's views by (:data:`SCORE_MAP`)."""
    kind = SCORE_MAP[strategy]
    if kind == "entropy":
        return rec.emap
    if kind == "utility":
        if rec.umap is None:
            raise NotImplementedError("no utility model")
        return rec.umap
    if kind == "mean_utility":
        if mean_utility is None:
            raise NotImplementedError("no mean utility map")
        return np.reshape(mean_utility, np.shape(rec.emap))
    return np.zeros(np.shape(rec.emap))


def chosen_views(rec: ObjectRecord, pred: Predictor) -> list[int]:
    """The views the predictor's strategy chooses for one record, best first."""
    return pred.best_views(record_scores(rec, pred.selection.strategy, pred.mean_utility))


def multi_view(records: list[ObjectRecord], pred: Predictor, seed: int = 0) -> tuple[dict, list, dict]:
    """Table 4: votes over the chosen views and the baselines with as many views.

    Returns ``(table, confusion pairs of the chosen views' vote, views used per class)``.
    """
    n_a, n_v, vote = pred.rig.n_azimuths, pred.rig.n_views, pred.selection.vote
    rng = np.random.default_rng(seed)
    strategies = ("best", "all", "random_k", "true_top_k") + (("true_utility_k",) if records[0].utility is not None
                                                                else ())
    hits = {s: np.zeros(5) for s in strategies}
    confusion, per_class = [], {}
    for r in records:
        best = chosen_views(r, pred)
        k = len(best)
        choice = {"best": best, "all": list(range(n_v)), "random_k": random_views(n_v, k, rng),
                  "true_top_k": top_views(r.entropy, k)}
        if "true_utility_k" in hits:
            choice["true_utility_k"] = top_views(r.utility, k)
        for s, views in choice.items():
            by = [int(vote_class(r.class_probs[views], v)[0] == r.label) for v in VOTES]
            y_ok = int(pose_step(views, r.view_probs[views], n_a, pred.selection.yaw_fusion) in r.symmetric)
            hits[s] += (by[VOTES.index(vote)], y_ok, ring_agreement(views, r.view_probs[views], n_a), *by)
        confusion.append((r.class_name, pred.classes[vote_class(r.class_probs[best], vote)[0]]))
        per_class.setdefault(r.class_name, []).append(k)
    n = len(records)
    table = {s: {"class_acc": h[0] / n, "pose_acc": h[1] / n, "ring_agreement": h[2] / n,
                 **{f"class_acc_{v}": h[3 + i] / n for i, v in enumerate(VOTES)}} for s, h in hits.items()}
    return table, confusion, per_class


def pose_fusions(records: list[ObjectRecord], pred: Predictor) -> dict:
    """Pose accuracy of each yaw fusion over the chosen k views and over all views."""
    from ..config.evaluation import YAW_FUSIONS

    n_a, n_v = pred.rig.n_azimuths, pred.rig.n_views
    best = [chosen_views(r, pred) for r in records]
    out = {}
    for fusion in YAW_FUSIONS:
        out[fusion] = {
            "chosen": float(np.mean([pose_step(b, r.view_probs[b], n_a, fusion) in r.symmetric
                                     for r, b in zip(records, best)])),
            "all": float(np.mean([pose_step(list(range(n_v)), r.view_probs, n_a, fusion) in r.symmetric
                                  for r in records]))}
    return out


def pose_per_class(records: list[ObjectRecord], pred: Predictor) -> dict:
    """Per class: pose accuracy over the chosen k views and over all views (under
    ``select.yaw_fusion``), and how many of its objects are symmetric under some turn (their
    yaw counts as right at any of their symmetric turns: :func:`pipeline.learn.pose.symmetry_steps`)."""
    n_a, n_v, fusion = pred.rig.n_azimuths, pred.rig.n_views, pred.selection.yaw_fusion
    out = {}
    for c in sorted({r.class_name for r in records}):
        rs = [r for r in records if r.class_name == c]
        best = [chosen_views(r, pred) for r in rs]
        out[c] = {"chosen": float(np.mean([pose_step(b, r.view_probs[b], n_a, fusion) in r.symmetric
                                           for r, b in zip(rs, best)])),
                  "all": float(np.mean([pose_step(list(range(n_v)), r.view_probs, n_a, fusion) in r.symmetric
                                        for r in rs])),
                  "objects": len(rs), "symmetric_objects": sum(len(r.symmetric) > 1 for r in rs)}
    return out


def adaptive(records: list[ObjectRecord], pred: Predictor, sel: SelectConfig | None = None,
             chosen: list[list[int]] | None = None) -> dict:
    """The chosen views (``chosen``, one list per record; default :func:`chosen_views`) taken in
    order until ``sel``'s stopping rule (default the predictor's): class and pose accuracy and
    the mean number of views, overall and per class."""
    sel = sel or pred.selection
    n_a = pred.rig.n_azimuths
    rows = []
    for r, best in zip(records, chosen or [chosen_views(r, pred) for r in records]):
        prior = record_prior(r, sel)
        m, _ = views_taken(best, r.class_probs[best], r.view_probs[best], sel, n_a, prior=prior)
        views = best[:m]
        c_ok, y_ok = _vote(r, views, n_a, sel.vote, sel.yaw_fusion, prior)
        rows.append((r.class_name, c_ok, y_ok, m))

    def summary(rs):
        a = np.array([x[1:] for x in rs], float)
        return {"class_acc": float(a[:, 0].mean()), "pose_acc": float(a[:, 1].mean()),
                "mean_views": float(a[:, 2].mean()), "objects": len(rs)}

    return {"stop_class": sel.stop_class, "stop_yaw": sel.stop_yaw, "max_views": sel.k, **summary(rows),
            "per_class": {c: summary([x for x in rows if x[0] == c]) for c in sorted({x[0] for x in rows})}}


#: the thresholds :func:`adaptive_sweep` tries (class x yaw posterior)
SWEEP_CLASS = (0.5, 0.7, 0.8, 0.9, 0.95, 0.99, 0.999)
SWEEP_YAW = (0.0, 0.5, 0.7, 0.8, 0.9, 0.95, 0.99)


def adaptive_sweep(records: list[ObjectRecord], pred: Predictor) -> list[dict]:
    """:func:`adaptive` (overall figures) for every pair of :data:`SWEEP_CLASS` x :data:`SWEEP_YAW`."""
    from dataclasses import replace

    chosen = [chosen_views(r, pred) for r in records]   # the same for every pair of thresholds
    out = []
    for c in SWEEP_CLASS:
        for y in SWEEP_YAW:
            a = adaptive(records, pred, replace(pred.selection, stop_class=c, stop_yaw=y), chosen)
            out.append({k: a[k] for k in ("stop_class", "stop_yaw", "class_acc", "pose_acc", "mean_views")})
    return out


def choose_stop(sweep: list[dict], class_target: float, pose_target: float) -> dict | None:
    """The sweep row of fewest mean views whose class accuracy is at least ``class_target``
    and pose accuracy at least ``pose_target`` (None: no row reaches both); ties: the
    higher accuracies."""
    ok = [r for r in sweep if r["class_acc"] >= class_target and r["pose_acc"] >= pose_target]
    return min(ok, key=lambda r: (r["mean_views"], -r["class_acc"], -r["pose_acc"])) if ok else None


RANDOM_DRAWS = 10   # the random baseline of the curve: the mean over this many draws per object and k


def curve_views(strategy: str, rec: ObjectRecord, k: int, rng, sel: SelectConfig, rig, mean_utility=None
                ) -> list[int]:
    """The k views of one selection strategy (``peaks`` may give fewer: the map's peaks)."""
    if strategy in STRATEGIES:   # the predictor's own strategies, as predict runs them
        return choose_views(record_scores(rec, strategy, mean_utility),
                            SelectConfig(strategy, k, sel.min_distance, sel.vote), rig)
    if strategy == "random":
        return random_views(rig.n_views, k, rng)
    if strategy == "true_top":
        return top_views(rec.entropy, k)
    if strategy == "true_utility":
        return top_views(rec.utility, k)
    raise ValueError(f"unknown strategy {strategy!r}")


#: the curve's strategies: the predictor's own, random views, and two bounds predict cannot use
CURVE_STRATEGIES = (*STRATEGIES, "random", "true_top", "true_utility")


def curve_strategies(records: list[ObjectRecord], mean_utility=None) -> list[str]:
    """The strategies of :data:`CURVE_STRATEGIES` the records and models allow (the utility
    ones need a utility model)."""
    has_u = records[0].umap is not None
    skip = {"utility"} if not has_u else set()
    skip |= {"fixed"} if mean_utility is None else set()
    skip |= {"true_utility"} if records[0].utility is None else set()
    return [s for s in CURVE_STRATEGIES if s not in skip]


def selection_curve(records: list[ObjectRecord], rig, ks: list[int], sel: SelectConfig, seed: int = 0,
                    mean_utility=None) -> list[dict]:
    """Class and pose accuracy against the number of views, per strategy (``sel``: its
    ``min_distance`` and ``vote``); rows ``{k, <strategy>_class, <strategy>_pose, ...}`` and a
    last row ``k = n_views`` (all views). ``random``: the mean over :data:`RANDOM_DRAWS` draws."""
    n_v = len(records[0].entropy)
    rows = []
    for k in list(ks) + [n_v]:
        row = {"k": k}
        for s in curve_strategies(records, mean_utility):
            rng = np.random.default_rng([seed, k])
            draws = RANDOM_DRAWS if s == "random" and k < n_v else 1
            hits = np.array([_vote(r, curve_views(s, r, k, rng, sel, rig, mean_utility), rig.n_azimuths, sel.vote,
                                   sel.yaw_fusion) for _ in range(draws) for r in records])
            row[f"{s}_class"], row[f"{s}_pose"] = float(hits[:, 0].mean()), float(hits[:, 1].mean())
        rows.append(row)
    return rows


def curve_margins(curve: list[dict], strategy: str) -> dict:
    """Per k: ``strategy``'s class and pose accuracy minus those of the random views."""
    return {str(r["k"]): {"class": r[f"{strategy}_class"] - r["random_class"],
                          "pose": r[f"{strategy}_pose"] - r["random_pose"]} for r in curve[:-1]
            if f"{strategy}_class" in r}


def utility_model_fit(records: list[ObjectRecord], mean_utility=None) -> dict:
    """The utility model's predicted maps (and the mean map) against the true utilities under
    the evaluated classifier: MAE and mean per-object rank correlation."""
    if records[0].umap is None or records[0].utility is None:
        return {}
    true = np.stack([r.utility for r in records])
    out = {"model": map_agreement(np.stack([r.umap.ravel() for r in records]), true)}
    if mean_utility is not None:
        out["mean_map"] = map_agreement(np.asarray(mean_utility), true)
    return out


#: the tables of :func:`shape_tables` with one answer per object (their confusions: shape_confusion.csv)
SHAPE_TABLES = ("shape", "views_all", "fused_all", "views_chosen", "fused_chosen")


def shape_tables(records: list[ObjectRecord], pred: Predictor) -> tuple[dict, list[list[str]]]:
    """The shape network alone, the views alone and the two fused, for class and pose.

    ``shape``: the argmax of its class and yaw softmaxes; ``views_*``: the views' vote (under
    ``select.vote`` and ``select.yaw_fusion``) over all views and over the chosen ones; ``fused_*``:
    the posteriors that start from the shape's (:class:`ShapePrior`, the selection's weights, or 1
    and 1 where it has none); ``views_adaptive`` / ``fused_adaptive``: the stopping rule without
    and with the prior. Each: class and pose accuracy overall and per class. ``maps``: the shape
    network's entropy map against the true entropies and its utility map against the true
    utilities, beside the entropy and utility models'. Returns ``(table, confusion rows)``:
    one row per object, its class and the class of each of :data:`SHAPE_TABLES`."""
    from dataclasses import replace

    if not records or records[0].shape is None:
        return {}, []
    sel = pred.selection
    fused = sel if sel.shape_prior else replace(sel, shape_class=1.0, shape_yaw=1.0)
    alone = replace(sel, shape_class=0.0, shape_yaw=0.0)
    n_a, n_v = pred.rig.n_azimuths, pred.rig.n_views
    rows = {t: [] for t in SHAPE_TABLES}
    confusion = []
    chosen = [chosen_views(r, pred) for r in records]   # the same for every table below
    every = list(range(n_v))
    for r, best in zip(records, chosen):
        prior = record_prior(r, fused)
        c, y = int(np.argmax(r.shape["class"])), int(np.argmax(r.shape["yaw"]))
        got = {"shape": (c, y)}
        for name, views, p in (("views_all", every, None), ("fused_all", every, prior),
                               ("views_chosen", best, None), ("fused_chosen", best, prior)):
            got[name] = (class_step(r.class_probs[views], sel.vote, p),
                         pose_step(views, r.view_probs[views], n_a, sel.yaw_fusion, p))
        for name, (c, y) in got.items():
            rows[name].append((r.class_name, c == r.label, y in r.symmetric))
        confusion.append([r.class_name] + [pred.classes[got[t][0]] for t in SHAPE_TABLES])

    def summary(rs):
        a = np.array([x[1:] for x in rs], float)
        return {"class_acc": float(a[:, 0].mean()), "pose_acc": float(a[:, 1].mean()), "objects": len(rs)}

    table = {name: {**summary(rs), "per_class": {c: summary([x for x in rs if x[0] == c])
                                                 for c in sorted({x[0] for x in rs})}} for name, rs in rows.items()}
    table["views_adaptive"] = adaptive(records, pred, alone, chosen)
    table["fused_adaptive"] = adaptive(records, pred, fused, chosen)
    table["weights"] = {"class": fused.shape_class, "yaw": fused.shape_yaw}
    true_e = np.stack([r.entropy for r in records])
    table["maps"] = {"entropy": {"shape": map_agreement(np.stack([r.shape["entropy"] for r in records]), true_e),
                                 "entropy_model": map_agreement(np.stack([r.emap.ravel() for r in records]), true_e)}}
    if records[0].utility is not None:
        true_u = np.stack([r.utility for r in records])
        table["maps"]["utility"] = {"shape": map_agreement(np.stack([r.shape["utility"] for r in records]), true_u)}
        if records[0].umap is not None:
            table["maps"]["utility"]["utility_model"] = map_agreement(np.stack([r.umap.ravel() for r in records]),
                                                                      true_u)
    return table, confusion


# ------------------------------------------------------------ end to end from the mesh
def mesh_variants(index: int, cfg: EvalConfig, n_azimuths: int) -> list[tuple[str, float]]:
    """What to do to test mesh number ``index``: ``("turn", degrees)`` for each discrete and continuous turn,
    ``("noise", sigma)`` for each noise level; seeded by ``(cfg.seed, index)``."""
    step = 360.0 / n_azimuths
    rng = np.random.default_rng([cfg.seed, index])
    out = [("turn", step * s) for s in cfg.rotations]
    out += [("yaw", float(a)) for a in rng.uniform(0.0, 360.0, cfg.continuous_turns)]
    return out + [("noise", float(s)) for s in cfg.noise]


def predict_variants(records: list[ObjectRecord], root: Path, pred: Predictor, cfg: EvalConfig,
                     log=print, batch: int = 16) -> list[list[tuple[str, float, dict]]]:
    """Per record, ``(kind, value, prediction)`` for each of :func:`mesh_variants`, the mesh
    normalized, changed and predicted end to end (the variants of ``batch`` objects in one
    :meth:`Predictor.predict_many`). A turn by 0 changes nothing: its prediction is read from
    the record (the object's stored views, as :func:`record_prediction`). With
    ``cfg.random_baseline`` each prediction holds, as ``"extra"``, the vote over as many
    random views of the same changed mesh (seeded).

    With a predictor that can be made again (:attr:`Predictor.made_with`: the trained models)
    and more than one core, the batches run in one worker process per core, each with its own
    copy of it (the same models and selection) computing on one core; another predictor: here,
    on every core. The answers are the same either way."""
    return collect_variants(start_variants(records, root, pred, cfg, batch), batch, log)


def start_variants(records: list[ObjectRecord], root: Path, pred: Predictor, cfg: EvalConfig, batch: int = 16):
    """:func:`predict_variants`' batches, as an iterator of their answers: in worker processes
    they are under way from here on (what this process does meanwhile runs beside them); here,
    each is computed as it is taken."""
    import os

    starts = range(0, len(records), batch)
    jobs = min(os.cpu_count() or 1, len(starts))
    if jobs > 1 and pred.made_with is not None:
        from concurrent.futures import ProcessPoolExecutor
        from multiprocessing import get_context

        made = (*pred.made_with, pred.selection)
        # spawned, not forked: this process's thread pools (PyTorch's, numba's) do not survive a fork
        pool = ProcessPoolExecutor(max_workers=jobs, mp_context=get_context("spawn"))
        return _until_done(pool, pool.map(_worker_variants, *zip(*(
            (made, records[b0:b0 + batch], b0, root, cfg) for b0 in starts))))
    return (_batch_variants(records[b0:b0 + batch], b0, root, pred, cfg) for b0 in starts)


def _until_done(pool, results):
    """``results`` (every batch submitted already), then ``pool`` shut down."""
    try:
        yield from results
    finally:
        pool.shutdown(cancel_futures=True)


def collect_variants(parts, batch: int = 16, log=print) -> list[list[tuple[str, float, dict]]]:
    """The answers of :func:`start_variants`, one list per record, in the records' order."""
    out = []
    for part in parts:
        out += part
        if len(out) % 100 < batch:
            log(f"evaluate: {len(out)} objects turned and noised")
    return out


_WORKER: list = []   # a worker process's (how it was made, predictor), made at its first batch


def _worker_variants(made: tuple, records: list[ObjectRecord], first: int, root: Path,
                     cfg: EvalConfig) -> list[list[tuple[str, float, dict]]]:
    """In a worker process: :func:`_batch_variants` with the predictor ``made`` describes
    (``(class, models, renderer, selection)``; made once per process, on one core)."""
    if not _WORKER or _WORKER[0] != made:
        from ..core.heap import retain_freed_memory
        from .infer import single_core

        retain_freed_memory()
        single_core()
        cls, models, renderer, selection = made
        _WORKER[:] = [made, cls(models, renderer=renderer, selection=selection)]
    return _batch_variants(records, first, root, _WORKER[1], cfg)


def _batch_variants(records: list[ObjectRecord], first: int, root: Path, pred: Predictor,
                    cfg: EvalConfig) -> list[list[tuple[str, float, dict]]]:
    """:func:`predict_variants` of ``records``, the ones at ``first``, ``first + 1``, ... of the
    test objects (their index seeds their noise and random views)."""
    from ..geometry.normalize import normalize

    todo, meshes, extra, kept = [], [], [], []
    for i, rec in enumerate(records, first):
        v, f = None, None
        todo.append(mesh_variants(i, cfg, pred.rig.n_azimuths))
        best = chosen_views(rec, pred)
        for j, (kind, x) in enumerate(todo[-1]):
            rand = random_views(pred.rig.n_views, len(best), np.random.default_rng([cfg.seed, i, j, 1]))
            if kind == "turn" and x == 0:
                kept.append(record_prediction(rec, pred, rand if cfg.random_baseline else None, best))
                continue
            if v is None:
                v, f = load_mesh(safe_join(root, rec.source))
                v, _ = normalize(v, f, pred.spec.frame.normalize)
            kept.append(None)
            if kind == "noise":
                meshes.append((v + np.random.default_rng([cfg.seed, i, j]).normal(0.0, x, v.shape), f))
            else:
                meshes.append((rotate_z(v, x), f))
            extra.append(rand)
    results = iter(pred.predict_many(meshes, extra_views=extra if cfg.random_baseline else None))
    kept = iter(kept)
    return [[(kind, x, next(kept) or next(results)) for kind, x in t] for t in todo]


def record_prediction(rec: ObjectRecord, pred: Predictor, extra: list[int] | None = None,
                      chosen: list[int] | None = None) -> Prediction:
    """The prediction on a record's own (stored, canonical) views: its chosen views (``chosen``,
    default :func:`chosen_views`) taken as the stopping rule says; ``extra``: as many of these
    views voted over as :attr:`Prediction.extra`."""
    best = chosen_views(rec, pred) if chosen is None else chosen
    prior = record_prior(rec, pred.selection)
    r = pred.decide(best, rec.class_probs[best], rec.view_probs[best], prior=prior)
    if extra is not None:
        ex = list(extra[:len(r.views_used)])
        r.extra = pred.decide(ex, rec.class_probs[ex], rec.view_probs[ex], adaptive=False, prior=prior)
    return r


def _pick(r: Prediction, baseline: bool) -> Prediction | None:
    return r.extra if baseline else r


def turned(records, variants, n_azimuths: int, baseline: bool = False) -> dict:
    """Discrete turns (multiples of the rig step): class and vote accuracy, per turn
    (``baseline``: of the random views beside the chosen ones)."""
    per: dict[float, list] = {}
    for rec, vs in zip(records, variants):
        for kind, deg, r in vs:
            r = _pick(r, baseline)
            if kind == "turn" and r is not None:
                ok = (r.pose["step"] - step_of(deg, n_azimuths)) % n_azimuths in rec.symmetric
                per.setdefault(deg, []).append((r.label == rec.label, ok, len(r.views_used)))
    if not per:
        return {}
    allv = np.array([x for v in per.values() for x in v], float)
    return {"class_acc": float(allv[:, 0].mean()), "pose_acc": float(allv[:, 1].mean()),
            "mean_views": float(allv[:, 2].mean()),
            "per_rotation_pose_acc": {f"{d:g}": float(np.mean([x[1] for x in v])) for d, v in sorted(per.items())}}


def continuous(records, variants, n_azimuths: int, baseline: bool = False) -> dict:
    """Random continuous turns: yaw error of the continuous reading and of the vote."""
    err, verr, cls = [], [], []
    for rec, vs in zip(records, variants):
        for kind, deg, r in vs:
            r = _pick(r, baseline)
            if kind == "yaw" and r is not None:
                err.append(yaw_error(r.pose["yaw_deg"], deg, rec.symmetric, n_azimuths))
                verr.append(yaw_error(r.pose["vote_deg"], deg, rec.symmetric, n_azimuths))
                cls.append(r.label == rec.label)
    if not err:
        return {}
    err, verr = np.array(err), np.array(verr)
    return {"turns": len(err), "class_acc": float(np.mean(cls)),
            "median_yaw_error_deg": float(np.median(err)), "within_15": float((err <= 15).mean()),
            "within_30": float((err <= 30).mean()),
            "vote": {"median_yaw_error_deg": float(np.median(verr)), "within_15": float((verr <= 15).mean()),
                     "within_30": float((verr <= 30).mean())}}


def noisy(records, variants, baseline: bool = False) -> dict:
    """Table 5: class accuracy per noise sigma."""
    per: dict[float, list] = {}
    for rec, vs in zip(records, variants):
        for kind, sigma, r in vs:
            r = _pick(r, baseline)
            if kind == "noise" and r is not None:
                per.setdefault(sigma, []).append(r.label == rec.label)
    return {f"{s:g}": float(np.mean(v)) for s, v in per.items()}


def validation_records(train_dir: str | Path, pred: "NetworkPredictor", log=print) -> list[ObjectRecord]:
    """Records of the training objects that every model held out for validation (their cards'
    ``val_fraction`` and ``seed``): the data to choose a view selection on without the test split.
    (The fold classifiers of the utility labels never train on them either.)"""
    from .train import choose_objects

    reader = SplitReader(train_dir)
    ids = [o["object_id"] for o in reader.objects(columns=["object_id"])]
    held_out = None
    for card in (pred.card, pred.entropy_card, pred.utility_card, getattr(pred, "shape_card", None)):
        if card is None:
            continue
        _, val = choose_objects(ids, 1.0, card["params"]["val_fraction"], card["params"]["seed"])
        held_out = val if held_out is None else held_out & val
    return object_records(reader, pred, {}, keep=held_out, log=log)


def evaluate(test_dir: str | Path, manifest: str | Path, models: str | Path, out: str | Path, cfg: EvalConfig,
             predictor: Predictor | None = None, selection=None, log=print) -> dict:
    """Run every experiment; write ``out/metrics.json`` and the plots; return the metrics.

    ``predictor``: default the trained models under ``models``, rendering with the
    renderer recorded in the test shards' manifest; ``selection`` its view selection.
    Table 3 (the fraction classifiers) is not among them: :mod:`pipeline.learn.table3`.
    """
    reader = SplitReader(test_dir)
    reader.require_grid("the evaluation (view selection and the pose)")
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    if predictor is None:
        predictor = NetworkPredictor(models, renderer=reader.manifest["params"]["renderer"], selection=selection)
    pred = predictor
    from ..core.errors import DatasetError

    if pred.classes != reader.classes:
        raise DatasetError(f"models were trained on classes {pred.classes}, the test split has {reader.classes}")
    n_a = pred.rig.n_azimuths
    prepared = read_prepared(manifest)
    root, sources = prepared.root, prepared.sources()
    with phase("test objects classified (all views)", log):
        records = object_records(reader, pred, sources, cfg.max_objects, log=log)
    if not records:
        raise DatasetError(f"{test_dir}: no test objects")
    # in worker processes the turned and noisy meshes are under way while this one makes the tables
    pending = start_variants(records, root, pred, cfg)
    with phase("multi-view tables, adaptive sweep, selection curve", log):
        mv, confusion, per_class = multi_view(records, pred, cfg.seed)
        mv["adaptive"] = adaptive(records, pred)
        sweep = adaptive_sweep(records, pred)
        curve = selection_curve(records, pred.rig, cfg.curve_k, pred.selection, cfg.seed, pred.mean_utility)
    with phase("turned and noisy meshes (end to end)", log):
        variants = collect_variants(pending, log=log)
    with phase("shape network alone, views alone, fused", log):
        shape, shape_confusion = shape_tables(records, pred)
    symmetric = [(r.object_id, r.class_name, " ".join(str(s) for s in sorted(r.symmetric) if s))
                 for r in records if len(r.symmetric) > 1]
    metrics = {
        "objects": len(records), "symmetric_objects": len(symmetric),
        "selection": {"strategy": pred.selection.strategy, "k": pred.selection.k,
                      "min_distance": pred.selection.min_distance, "vote": pred.selection.vote,
                      "renderer": pred.renderer_name},
        "single_view": single_view(records),
        "multi_view": mv,
        "views_used": {"mean": float(np.mean([k for ks in per_class.values() for k in ks]))},
        "pose_fusions": pose_fusions(records, pred),
        "pose_per_class": pose_per_class(records, pred),
        "curve_margins": curve_margins(curve, pred.selection.strategy),
        "utility_model": utility_model_fit(records, pred.mean_utility),
        "rotated": turned(records, variants, n_a),
        "continuous_yaw": continuous(records, variants, n_a),
        "noise": noisy(records, variants),
        "end_to_end_random_views": ({"rotated": turned(records, variants, n_a, True),
                                     "continuous_yaw": continuous(records, variants, n_a, True),
                                     "noise": noisy(records, variants, True)} if cfg.random_baseline else {}),
        "shape": shape,
    }
    write_json(out / "metrics.json", metrics)
    write_csv(out / "confusion.csv", ["actual", "predicted"], confusion)
    if shape_confusion:
        write_csv(out / "shape_confusion.csv", ["actual", *SHAPE_TABLES], shape_confusion)
        confusion_png([(row[0], row[1]) for row in shape_confusion], reader.classes, out / "shape_confusion.png")
    write_csv(out / "symmetric.csv", ["object_id", "class", "steps"], symmetric)
    write_csv(out / "noise.csv", ["sigma", "class_acc"], sorted((float(s), a) for s, a in metrics["noise"].items()))
    write_csv(out / "rotation.csv", ["rotation_deg", "pose_acc"],
               [(d, a) for d, a in metrics["rotated"].get("per_rotation_pose_acc", {}).items()])
    write_csv(out / "selection_curve.csv", list(curve[0]), [list(r.values()) for r in curve])
    selection_curve_png(curve, out / "selection_curve.png", "test split")
    write_csv(out / "adaptive_sweep.csv", list(sweep[0]), [list(r.values()) for r in sweep])
    adaptive_png(sweep, out / "adaptive.png", "test split", chosen=mv["adaptive"], all_views=mv["all"])
    views_per_class_png(per_class, out / "views_per_class.png")
    confusion_png(confusion, reader.classes, out / "confusion.png")
    return metrics
