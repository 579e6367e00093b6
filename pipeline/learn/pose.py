"""Pose as a yaw about +Z, from the viewpoints the classifier recognizes.

Convention: the pose of an object is the angle, in degrees in [0, 360), by which
it is turned counter-clockwise about +Z (seen from above) from its canonical frame
(upright, as the training meshes sit). A view rendered from azimuth ``a`` that the
classifier recognizes as canonical viewpoint ``(ring', a')`` says the object is
turned by ``(a - a') mod n_azimuths`` azimuth steps (``360 / n_azimuths`` degrees
each). Rings do not enter the pose: a turn about +Z never moves a view to another
ring (ring agreement is kept as a diagnostic).

Two readings of the same predictions:

* :func:`vote_yaw`, the paper's: every view votes for its azimuth offset, the most
  votes win (ties by summed confidence); a whole number of rig steps.
* :func:`yaw_distribution` + :func:`continuous_yaw`: each view's viewpoint softmax,
  summed over rings and shifted by the view's own azimuth, is a distribution over
  the 12 turns; the views' distributions are summed, and the yaw is the circular
  mean of the mode and its two neighbours weighted by their mass, so a turn between
  two rig steps is answered between them.

Symmetric objects (:func:`symmetry_steps`): an object is symmetric under a turn of d
azimuth steps when its own 60 canonical views, shifted by d in azimuth, match themselves;
a yaw counts as correct when it differs from the true turn by such a d (d = 0 always).
"""

from __future__ import annotations

import numpy as np

from ..config.evaluation import YAW_FUSIONS
from ..core.jit import lazy_njit


def rotate_z(vertices: np.ndarray, degrees: float) -> np.ndarray:
    """(V, 3) vertices turned counter-clockwise about +Z (seen from above) by ``degrees``."""
    t = np.radians(float(degrees))
    c, s = np.cos(t), np.sin(t)
    rot = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    return np.asarray(vertices, np.float64) @ rot.T


def azimuth_offsets(views, predicted, n_azimuths: int = 12) -> np.ndarray:
    """Per view, the turn it says in steps: rendered azimuth minus predicted azimuth, mod ``n_azimuths``."""
    views, predicted = np.asarray(views, int), np.asarray(predicted, int)
    return (views % n_azimuths - predicted % n_azimuths) % n_azimuths


def vote_yaw(views, view_probs: np.ndarray, n_azimuths: int = 12) -> tuple[int, float, int]:
    """Views rendered and their (n, n_views) viewpoint softmax -> ``(step, confidence, votes)``.

    Majority of the per-view azimuth offsets; ties by the summed top probability of
    the voting views, then by the smaller step. Confidence = that sum / n.
    """
    view_probs = np.asarray(view_probs, np.float64)
    pred = view_probs.argmax(1)
    offs = azimuth_offsets(views, pred, n_azimuths)
    votes = np.bincount(offs, minlength=n_azimuths)
    conf = np.bincount(offs, weights=view_probs[np.arange(len(pred)), pred], minlength=n_azimuths)
    best = max(range(n_azimuths), key=lambda s: (votes[s], conf[s], -s))
    return int(best), float(conf[best] / len(offs)), int(votes[best])


def ring_agreement(views, view_probs: np.ndarray, n_azimuths: int = 12) -> float:
    """Fraction of views whose predicted ring is the ring they were rendered from (diagnostic)."""
    pred = np.asarray(view_probs).argmax(1)
    return float(np.mean(np.asarray(views) // n_azimuths == pred // n_azimuths))


def yaw_likelihoods(views, view_probs: np.ndarray, n_azimuths: int = 12) -> np.ndarray:
    """(n, n_azimuths): each view's distribution over turns in steps (each row sums to 1).

    View ``v`` at azimuth ``a`` with softmax ``p`` gives turn ``s`` the mass
    ``sum_r p[n_azimuths * r + (a - s) mod n_azimuths]``.
    """
    p = np.asarray(view_probs, np.float64)
    by_az = p.reshape(len(p), -1, n_azimuths).sum(1)          # (n, n_azimuths): predicted azimuth
    a = np.asarray(views, int)[:, None] % n_azimuths
    s = np.arange(n_azimuths)[None, :]
    return np.take_along_axis(by_az, (a - s) % n_azimuths, axis=1)


def yaw_distribution(views, view_probs: np.ndarray, n_azimuths: int = 12) -> np.ndarray:
    """(n_azimuths,) distribution over turns in steps, the views' :func:`yaw_likelihoods`
    summed (sums to 1)."""
    d = yaw_likelihoods(views, view_probs, n_azimuths).sum(0)
    return d / d.sum()


YAW_FLOOR = 1e-6    # product: a view's likelihood is floored here, so one view cannot veto a turn


def fused_yaw(views, view_probs: np.ndarray, n_azimuths: int = 12, fusion: str = "sum") -> np.ndarray:
    """(n_azimuths,) posterior over turns from the views' whole yaw distributions:
    ``sum`` (:func:`yaw_distribution`) or ``product`` (the views as independent witnesses:
    the normalized product of their :func:`yaw_likelihoods`, each floored at
    :data:`YAW_FLOOR`). ``vote`` (the paper's hard majority) has no distribution of its own:
    it is read from the sum."""
    if fusion in ("sum", "vote"):
        return yaw_distribution(views, view_probs, n_azimuths)
    if fusion != "product":
        raise ValueError(f"unknown yaw fusion {fusion!r}; choose one of {', '.join(YAW_FUSIONS)}")
    logl = np.log(np.maximum(yaw_likelihoods(views, view_probs, n_azimuths), YAW_FLOOR)).sum(0)
    d = np.exp(logl - logl.max())
    return d / d.sum()


def continuous_yaw(dist: np.ndarray) -> float:
    """Yaw in degrees [0, 360) from a distribution over equally spaced turns: the circular
    mean of the mode and its two neighbours, weighted by their mass."""
    dist = np.asarray(dist, np.float64)
    n = len(dist)
    m = int(np.argmax(dist))
    idx = np.array([m - 1, m, m + 1]) % n
    ang = 2 * np.pi * idx / n
    w = dist[idx]
    return float(np.degrees(np.arctan2((w * np.sin(ang)).sum(), (w * np.cos(ang)).sum())) % 360.0)


def angle_diff(a, b) -> np.ndarray:
    """Smallest absolute difference of angles in degrees, in [0, 180]."""
    d = np.abs((np.asarray(a, np.float64) - np.asarray(b, np.float64)) % 360.0)
    return np.minimum(d, 360.0 - d)


def yaw_error(predicted_deg: float, true_deg: float, symmetric_steps=(0,), n_azimuths: int = 12) -> float:
    """Degrees between a predicted and the true yaw, the smallest over the object's symmetric
    turns (``symmetric_steps`` in rig steps; 0 is always one)."""
    step = 360.0 / n_azimuths
    return float(min(angle_diff(predicted_deg, true_deg + step * s) for s in set(symmetric_steps) | {0}))


def step_of(yaw_deg: float, n_azimuths: int = 12) -> int:
    """The rig step a yaw rounds to."""
    return int(round(yaw_deg / (360.0 / n_azimuths))) % n_azimuths


def half_turn_iou(grid: np.ndarray) -> float:
    """IoU of a (G, G, G) voxel grid and the same grid turned by half a turn about +Z (exact on the
    grid: ``i, j -> G-1-i, G-1-j``); 1: the grid matches itself turned by 180 degrees."""
    g = np.asarray(grid, bool)
    t = g[::-1, ::-1, :]
    union = np.logical_or(g, t).sum()
    return float(np.logical_and(g, t).sum() / union) if union else 1.0


def symmetry_steps(depth: np.ndarray, n_rings: int, n_azimuths: int, iou_mean: float = 0.98,
                   iou_min: float = 0.95, diff_max: float = 3.0) -> set[int]:
    """Azimuth turns (in steps) under which an object's (n_views, H, W) uint8 views match themselves.

    Turn s matches when view (r, a) and view (r, a - s) have silhouette IoU >= ``iou_min`` for
    every view and >= ``iou_mean`` on average, and their 8-bit depths differ by at most
    ``diff_max`` on average over the pixels both hit (one compiled pass counts all of it)."""
    d = np.ascontiguousarray(np.asarray(depth, np.uint8).reshape(n_rings, n_azimuths, -1))
    inter, union, dsum = _symmetry_kernel()(d)
    out = {0}
    for s in range(1, n_azimuths):
        iou = inter[s] / np.maximum(union[s], 1)
        if iou.mean() < iou_mean or iou.min() < iou_min:
            continue   # the silhouettes differ: no need to compare depths
        both = inter[s].sum()
        if (dsum[s] / both if both else 255.0) <= diff_max:
            out.add(s)
    return out


def _symmetry_loop(d):
    """d (rings, azimuths, pixels) uint8 -> per turn s: (s, rings, azimuths) pixels both hit
    and either hits of view (r, a) and view (r, a - s), and (s,) summed |depth difference| where both hit."""
    n_r, n_a, n_p = d.shape
    inter = np.zeros((n_a, n_r, n_a), np.int64)
    union = np.zeros((n_a, n_r, n_a), np.int64)
    dsum = np.zeros(n_a, np.int64)
    for s in range(1, n_a):
        for r in range(n_r):
            for a in range(n_a):
                u, v = d[r, a], d[r, (a - s) % n_a]
                both = 0
                either = 0
                diff = 0
                for i in range(n_p):
                    x, y = u[i], v[i]
                    if x > 0 and y > 0:
                        both += 1
                        diff += abs(np.int64(x) - np.int64(y))
                    elif x > 0 or y > 0:
                        either += 1
                inter[s, r, a] = both
                union[s, r, a] = both + either
                dsum[s] += diff
    return inter, union, dsum


_symmetry_kernel = lazy_njit(_symmetry_loop)
