"""Which views to classify: the strategies of ``select.strategy``
(:data:`pipeline.config.STRATEGIES`), each picking view indices from a map of view scores
(:func:`choose_views`):

* ``peaks`` (the paper): the local maxima of the predicted entropy map (:mod:`pipeline.geometry.peaks`),
  highest first, at most ``k`` (``k = 0``: every peak).
* ``spread``: greedy over the predicted entropy map, highest first, taking a view only if it
  is at least ``min_distance`` rig steps (Chebyshev distance in ring and azimuth, azimuth
  wrapping) from every view already taken; when no view is that far, the distance is
  relaxed by one step. Exactly ``k`` views (``k = 0``: as many as the map has peaks).
* ``utility``: the same greedy rule over the predicted *utility* map of the object
  (:mod:`pipeline.learn.utility`; the utility model's prediction).
* ``fixed``: the same greedy rule over the mean utility map of the training objects: one
  learned rig for every object (needs no per-object model).
* ``coverage``: ``k`` views spread as evenly over the sphere as the rig allows (greedy
  farthest point: each next view maximizes its smallest angle to those taken; the first
  is ring ``n_rings // 2``, azimuth 0); the same for every object.
The evaluation's baselines are not strategies of :func:`choose_views`: :func:`random_views`
(``k`` distinct views drawn uniformly) and :func:`top_views` (the ``k`` views of highest
*true* score, entropy or utility: a bound that ``predict`` cannot use).

:data:`SCORE_MAP` names the map each strategy ranks by. All return view indices
``n_azimuths * ring + azimuth``.
"""

from __future__ import annotations

import numpy as np

from ..config import SelectConfig
from ..geometry.peaks import find_peaks
from ..geometry.rig import Rig

# the map each strategy of ``select.strategy`` ranks views by (None: no map)
SCORE_MAP = {"peaks": "entropy", "spread": "entropy", "utility": "utility", "fixed": "mean_utility",
             "coverage": None}


def choose_views(scores: np.ndarray, cfg: SelectConfig, rig: Rig | None = None) -> list[int]:
    """(rings, azimuths) map of the strategy's scores (:data:`SCORE_MAP`; ignored by
    ``coverage``) -> view indices chosen by ``cfg``, best first."""
    if cfg.strategy not in SCORE_MAP:
        raise ValueError(f"unknown view selection strategy {cfg.strategy!r}; choose from {', '.join(SCORE_MAP)}")
    n_r, n_a = np.shape(scores)
    if cfg.strategy == "peaks":
        return peak_views(scores, cfg.k or None)
    k = cfg.k or len(find_peaks(scores))
    if cfg.strategy == "coverage":
        return coverage_views(rig or Rig(n_rings=n_r, n_azimuths=n_a), k)
    return spread_views(scores, k, cfg.min_distance)


def peak_views(emap: np.ndarray, k: int | None = None) -> list[int]:
    """View indices of the peaks of a (rings, azimuths) map, highest first, at most ``k``."""
    n_a = np.shape(emap)[1]
    return [r * n_a + a for r, a in find_peaks(emap, top_k=k)]


def view_distance(u: int, v: int, n_azimuths: int = 12) -> int:
    """Chebyshev distance of two views in rig steps: ring difference, azimuth difference around the circle."""
    (ru, au), (rv, av) = divmod(int(u), n_azimuths), divmod(int(v), n_azimuths)
    da = abs(au - av) % n_azimuths
    return max(abs(ru - rv), min(da, n_azimuths - da))


def spread_views(emap: np.ndarray, k: int, min_distance: int) -> list[int]:
    """``k`` views, highest predicted entropy first, each ``min_distance`` steps from the others
    while such a view exists (then the distance is relaxed step by step)."""
    m = np.asarray(emap, np.float64)
    n_a = m.shape[1]
    order = np.argsort(-m.ravel(), kind="stable").tolist()
    k = min(k, len(order))
    chosen: list[int] = []
    d = min_distance
    while len(chosen) < k:
        for v in order:
            if len(chosen) == k:
                break
            if v not in chosen and all(view_distance(v, c, n_a) >= d for c in chosen):
                chosen.append(v)
        d -= 1
    return chosen


def random_views(n_views: int, k: int, rng: np.random.Generator) -> list[int]:
    """``k`` distinct views drawn uniformly, in the order drawn (so any first m of them are a
    uniform draw of m, as the baseline beside adaptive views takes them)."""
    return rng.choice(n_views, size=min(k, n_views), replace=False).tolist()


def top_views(scores: np.ndarray, k: int) -> list[int]:
    """The ``k`` views of highest score (ties: lower index first)."""
    return np.argsort(-np.asarray(scores, np.float64).ravel(), kind="stable")[:k].tolist()


def coverage_views(rig: Rig, k: int) -> list[int]:
    """``k`` views of the rig spread over the sphere: greedy farthest point on the view
    directions, starting at ring ``n_rings // 2``, azimuth 0 (ties: lower index)."""
    pos = rig.positions()
    d = pos / np.linalg.norm(pos, axis=1, keepdims=True)
    chosen = [rig.n_azimuths * (rig.n_rings // 2)]
    nearest = d @ d[chosen[0]]                      # cosine to the nearest chosen view
    while len(chosen) < min(k, len(d)):
        nearest[chosen] = np.inf
        v = int(np.argmin(np.round(nearest, 9)))    # the smallest cosine: the largest angle
        chosen.append(v)
        nearest = np.maximum(nearest, d @ d[v])
    return chosen[:k]
