"""View utility: how much one view helps the classifier recognize an object and its pose.

Definition (also in the README, "View selection"): for view ``v`` of an object of class
``c`` whose 60 canonical views match themselves under the azimuth turns ``S`` (steps,
0 always in S; :func:`pipeline.learn.pose.symmetry_steps`),

    utility[v] = (1 - yaw_weight) * P_v(class c) + yaw_weight * P_v(yaw in S)

where ``P_v(class c)`` is the classifier's class softmax on that view and ``P_v(yaw in S)``
the mass its viewpoint softmax puts on viewpoints whose azimuth offset from ``v`` is a
turn in ``S`` (:func:`pipeline.learn.pose.yaw_distribution` of the one view): the probability
that the view reads the right yaw. Both parts lie in [0, 1], so does the utility.

Labels of training objects are *out of sample*: the objects are split into ``folds``
(:func:`assign_folds`); the classifier of fold ``k`` trains on the objects of the other
folds (never on the validation objects), and labels only the objects of fold ``k``.
"""

from __future__ import annotations

import numpy as np

from .pose import yaw_distribution


def yaw_right_prob(view_probs: np.ndarray, symmetric, n_azimuths: int) -> np.ndarray:
    """(n_views, n_views) viewpoint softmax of an object's views, in view order -> (n_views,)
    probability that each view, alone, reads a yaw in ``symmetric`` (steps) from canonical."""
    p = np.asarray(view_probs, np.float64)
    steps = sorted(set(symmetric) | {0})
    return np.array([yaw_distribution([v], p[v:v + 1], n_azimuths)[steps].sum() for v in range(len(p))])


def view_utility(class_probs: np.ndarray, view_probs: np.ndarray, label: int, symmetric, n_azimuths: int,
                 yaw_weight: float = 0.5) -> np.ndarray:
    """(n_views, C) class and (n_views, n_views) viewpoint softmax of one object's canonical views,
    in view order -> (n_views,) utilities in [0, 1] (module docstring)."""
    pc = np.asarray(class_probs, np.float64)[:, int(label)]
    return combine(pc, yaw_right_prob(view_probs, symmetric, n_azimuths), yaw_weight)


def combine(class_prob: np.ndarray, yaw_prob: np.ndarray, yaw_weight: float = 0.5) -> np.ndarray:
    """The utility of its two parts: ``(1 - yaw_weight) * class_prob + yaw_weight * yaw_prob``."""
    return (1.0 - yaw_weight) * np.asarray(class_prob) + yaw_weight * np.asarray(yaw_prob)


def assign_folds(object_ids: list[str], folds: int, seed: int) -> np.ndarray:
    """(n,) fold of each object, 0..folds-1: a seeded permutation dealt round-robin
    (fold sizes differ by at most one)."""
    if folds < 2:
        raise ValueError(f"cross-fitting needs at least 2 folds, not {folds}")
    order = np.random.default_rng([seed, 7]).permutation(len(object_ids))
    out = np.empty(len(object_ids), np.int64)
    out[order] = np.arange(len(object_ids)) % folds
    return out


def rank_correlation(a: np.ndarray, b: np.ndarray) -> float:
    """Spearman rank correlation of two (n,) vectors (average ranks for ties; 0 if either is constant)."""
    from scipy.stats import rankdata

    ra, rb = rankdata(np.ravel(a)), rankdata(np.ravel(b))
    ra, rb = ra - ra.mean(), rb - rb.mean()
    den = np.sqrt((ra ** 2).sum() * (rb ** 2).sum())
    return float((ra * rb).sum() / den) if den > 0 else 0.0


def map_agreement(pred: np.ndarray, true: np.ndarray) -> dict:
    """(N, n_views) predicted and true maps -> MAE and mean per-object rank correlation."""
    pred, true = np.asarray(pred, np.float64), np.asarray(true, np.float64)
    pred = np.broadcast_to(pred.reshape(-1, true.shape[-1]), true.shape)
    return {"mae": float(np.abs(pred - true).mean()),
            "rank_corr": float(np.mean([rank_correlation(p, t) for p, t in zip(pred, true)]))}


def object_utilities(classify, views_u8: np.ndarray, labels: np.ndarray, n_rings: int, n_azimuths: int,
                     yaw_weight: float = 0.5, batch: int = 32) -> dict:
    """Utilities of objects from all their views.

    ``classify``: (N, H, W) uint8 views -> (class softmax (N, C), viewpoint softmax (N, n_views));
    ``views_u8`` (n_objects, n_views, H, W) in view order; ``labels`` (n_objects,).
    Returns ``utility``, ``class_prob``, ``yaw_prob`` (n_objects, n_views) float32 and
    ``symmetric`` (a list of sorted turn steps per object, :func:`pipeline.learn.pose.symmetry_steps`).
    """
    from .pose import symmetry_steps

    n_v = views_u8.shape[1]
    cp, yp, sym = [], [], []
    for b in range(0, len(views_u8), batch):   # the views of ``batch`` objects per classifier call
        part = np.ascontiguousarray(views_u8[b:b + batch])
        cps, vps = (np.asarray(a) for a in classify(part.reshape(-1, *part.shape[2:])))
        for j, views in enumerate(part):
            s = symmetry_steps(views, n_rings, n_azimuths)
            cp.append(cps[j * n_v:(j + 1) * n_v, int(labels[b + j])])
            yp.append(yaw_right_prob(vps[j * n_v:(j + 1) * n_v], s, n_azimuths))
            sym.append(sorted(s))
    cp, yp = np.array(cp, np.float32).reshape(-1, n_v), np.array(yp, np.float32).reshape(-1, n_v)
    return {"utility": combine(cp, yp, yaw_weight).astype(np.float32), "class_prob": cp, "yaw_prob": yp,
            "symmetric": sym}
