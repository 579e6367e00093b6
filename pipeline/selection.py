"""Which views to classify: strategies that pick view indices from an entropy map.

* ``peaks`` (the paper): the local maxima of the predicted map (:mod:`pipeline.peaks`),
  highest first, at most ``k`` (``k = 0``: every peak).
* ``spread``: greedy over the predicted map, highest first, taking a view only if it is at
  least ``min_distance`` rig steps (Chebyshev distance in ring and azimuth, azimuth wrapping)
  from every view already taken; when no view is that far, the distance is relaxed by one
  step. Exactly ``k`` views (``k = 0``: as many as the map has peaks).
* ``random``: ``k`` distinct views drawn uniformly (a baseline).
* ``true_top``: the ``k`` views of highest *true* entropy (an oracle baseline).

All return view indices ``n_azimuths * ring + azimuth``.
"""

from __future__ import annotations

import numpy as np

from .config import SelectConfig
from .peaks import find_peaks

def choose_views(emap: np.ndarray, cfg: SelectConfig) -> list[int]:
    """(rings, azimuths) predicted entropy map -> view indices chosen by ``cfg``, best first."""
    if cfg.strategy == "peaks":
        return peak_views(emap, cfg.k or None)
    return spread_views(emap, cfg.k or len(find_peaks(emap)), cfg.min_distance)


def peak_views(emap: np.ndarray, k: int | None = None) -> list[int]:
    """View indices of the peaks of a (rings, azimuths) map, highest first, at most ``k``."""
    n_a = np.shape(emap)[1]
    return [r * n_a + a for r, a in find_peaks(emap, top_k=k)]


def view_distance(u: int, v: int, n_azimuths: int = 12) -> int:
    """Chebyshev distance of two views in rig steps: ring difference, azimuth difference around the circle."""
    (ru, au), (rv, av) = divmod(int(u), n_azimuths), divmod(int(v), n_azimuths)
    da = abs(au - av) % n_azimuths
    return max(abs(ru - rv), min(da, n_azimuths - da))


def spread_views(emap: np.ndarray, k: int, min_distance: int = 2) -> list[int]:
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
    """``k`` distinct views drawn uniformly."""
    return sorted(rng.choice(n_views, size=min(k, n_views), replace=False).tolist())


def top_views(entropy: np.ndarray, k: int) -> list[int]:
    """The ``k`` views of highest entropy (ties: lower index first)."""
    return np.argsort(-np.asarray(entropy, np.float64).ravel(), kind="stable")[:k].tolist()
