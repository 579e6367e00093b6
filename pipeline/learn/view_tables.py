"""The evaluation's experiments on the rendered test views, each a function returning its table:
single view, multi-view votes over the chosen, random, all and true-best views, the yaw fusions,
adaptive views and their threshold sweep, the selection curve, the utility model's fit, the shape
network alone and fused (see :mod:`pipeline.learn.evaluate` for what each measures)."""

from __future__ import annotations


import numpy as np

from ..config import STRATEGIES, VOTES, SelectConfig
from .adaptive import ShapePrior, views_taken
from .infer import Predictor, class_step, pose_step, vote_class
from .pose import ring_agreement
from .selection import SCORE_MAP, choose_views, random_views, top_views
from .utility import map_agreement
from .records import ObjectRecord, record_prior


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
