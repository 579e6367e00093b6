"""Adaptive views: take the chosen views in order and stop once the votes are confident.

After each view the two posteriors are updated from the views so far:

* the class posterior: the views as independent witnesses, ``softmax(sum log p)`` of their
  class softmaxes, each probability floored at :data:`pipeline.learn.infer.LOG_FLOOR`
  (the posterior of the ``logprob`` vote, whatever ``select.vote`` is);
* the yaw posterior: :func:`pipeline.learn.pose.fused_yaw` of the views' viewpoint
  softmaxes (``product`` under ``select.yaw_fusion: product``, else ``sum``).

With a shape prior (:class:`ShapePrior`: the shape network's class and yaw softmaxes of the
object's voxel grid, ``select.shape_class`` and ``select.shape_yaw`` their weights) both
posteriors start from it: the class posterior is ``softmax(w_c log q + sum log p)`` and the
yaw posterior fuses the shape's yaw softmax with the views' as the views are fused among
themselves, at weight ``w_y`` (``sum``: the shape counts as ``w_y`` more views; ``product``:
its softmax to the power ``w_y``) (:func:`class_posterior`, :func:`yaw_posterior`), so the
rule may stop after one view when the shape and that view agree. An object whose voxel grid
matches itself turned by half a turn (IoU at least ``select.half_turn_iou``,
:func:`pipeline.learn.pose.half_turn_iou`) is symmetric under it, whatever the views say: for
it the rule reads the yaw posterior's confidence with each turn and its half turn together
(:func:`yaw_confidence`), so the split between them does not keep it taking views.

The views stop at the first m (1 <= m <= k) where the class posterior's maximum is at
least ``select.stop_class`` **and** the yaw posterior's maximum at least
``select.stop_yaw``; otherwise all k are taken. ``stop_class = 0`` turns it off (k views,
as the paper). A symmetric object's yaw posterior spreads over its symmetric turns, so it
takes more views unless ``stop_yaw`` allows for that.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..config import SelectConfig
from .pose import YAW_FLOOR, fused_yaw

LOG_FLOOR = 1e-6   # a view's class probability is floored here, so one view cannot veto a class


@dataclass(frozen=True)
class ShapePrior:
    """One object's shape-network posteriors and their weights in the views' posteriors:
    ``class_probs`` (C,) and ``yaw_probs`` (n_azimuths,) softmaxes (yaw ``s``: turned
    counter-clockwise by ``s`` steps, :mod:`pipeline.learn.pose`)."""

    class_probs: np.ndarray
    yaw_probs: np.ndarray
    class_weight: float = 1.0
    yaw_weight: float = 1.0
    ties: tuple = ()    # turns (steps) under which the grid matches itself: left unsplit by the stop rule

    def to_json(self, classes: list[str]) -> dict:
        c, y = int(np.argmax(self.class_probs)), int(np.argmax(self.yaw_probs))
        return {"class": classes[c], "class_prob": round(float(self.class_probs[c]), 4), "yaw_step": y,
                "yaw_prob": round(float(self.yaw_probs[y]), 4), "class_weight": self.class_weight,
                "yaw_weight": self.yaw_weight}


def shape_prior(sel: SelectConfig, class_probs, yaw_probs, half_iou: float = 0.0) -> ShapePrior | None:
    """The prior of ``sel``'s weights (None where ``sel`` has no shape prior); ``half_iou``: the
    grid's :func:`pipeline.learn.pose.half_turn_iou` (a half-turn tie where it reaches
    ``sel.half_turn_iou``)."""
    if not sel.shape_prior:
        return None
    yaw_probs = np.asarray(yaw_probs, np.float64)
    ties = (len(yaw_probs) // 2,) if sel.half_turn_iou > 0 and half_iou >= sel.half_turn_iou else ()
    return ShapePrior(np.asarray(class_probs, np.float64), yaw_probs, sel.shape_class, sel.shape_yaw, ties)


def yaw_confidence(posterior: np.ndarray, prior: ShapePrior | None = None) -> float:
    """The largest mass of one turn, or with the prior's ties, of one turn and its tied turns together."""
    p = np.asarray(posterior, np.float64)
    if prior is None or not prior.ties:
        return float(p.max())
    return float(max(sum(p[(s + d) % len(p)] for d in {0, *prior.ties}) for s in range(len(p))))


def _normalized_exp(logp: np.ndarray) -> np.ndarray:
    e = np.exp(logp - logp.max())
    return e / e.sum()


def class_posterior(class_probs: np.ndarray, prior: ShapePrior | None = None) -> np.ndarray:
    """(n, C) per-view class softmaxes -> (C,) ``softmax(w_c log max(q, LOG_FLOOR) + sum_views
    log max(p, LOG_FLOOR))`` (``q``, ``w_c``: the prior's class softmax and weight; no prior: 0)."""
    logp = np.log(np.maximum(np.asarray(class_probs, np.float64), LOG_FLOOR)).sum(0)
    if prior is not None and prior.class_weight:
        logp = logp + prior.class_weight * np.log(np.maximum(prior.class_probs, LOG_FLOOR))
    return _normalized_exp(logp)


def yaw_posterior(views, view_probs, n_azimuths: int, fusion: str, prior: ShapePrior | None = None) -> np.ndarray:
    """(n_azimuths,) posterior over turns: the views' :func:`pipeline.learn.pose.fused_yaw` under
    ``fusion`` with the prior's yaw softmax q fused the same way, at weight ``w_y``: ``sum`` (and
    ``vote``): ``(n d + w_y q) / (n + w_y)``, the shape counted as ``w_y`` more views of the n;
    ``product``: ``d q^w_y`` normalized (both floored at :data:`pipeline.learn.pose.YAW_FLOOR`).
    No prior: the views' alone."""
    d = fused_yaw(views, view_probs, n_azimuths, fusion)
    if prior is None or not prior.yaw_weight:
        return d
    q, w = np.asarray(prior.yaw_probs, np.float64), prior.yaw_weight
    if fusion == "product":
        return _normalized_exp(np.log(np.maximum(d, YAW_FLOOR)) + w * np.log(np.maximum(q, YAW_FLOOR)))
    n = len(views)
    return (n * d + w * q / q.sum()) / (n + w)


def stop_fusion(sel: SelectConfig) -> str:
    """The yaw fusion whose posterior the stopping rule reads."""
    return "product" if sel.yaw_fusion == "product" else "sum"


@dataclass(frozen=True)
class StopState:
    """The posteriors' maxima after ``views`` views, and whether the rule stops there."""

    views: int
    class_conf: float
    yaw_conf: float
    stop: bool

    def to_json(self) -> dict:
        return {"views": self.views, "class_posterior": round(self.class_conf, 4),
                "yaw_posterior": round(self.yaw_conf, 4), "stop": self.stop}


def step(views, class_probs, view_probs, sel: SelectConfig, n_azimuths: int, k: int,
         prior: ShapePrior | None = None) -> StopState:
    """The state after the views seen so far (``views``, their softmaxes; ``k``: the most
    views the rule may take; ``prior``: the shape's, if any)."""
    c = float(class_posterior(class_probs, prior).max())
    y = yaw_confidence(yaw_posterior(views, view_probs, n_azimuths, stop_fusion(sel), prior), prior)
    confident = sel.stop_class > 0 and c >= sel.stop_class and y >= sel.stop_yaw
    return StopState(len(views), c, y, confident or len(views) >= k)


def views_taken(views, class_probs, view_probs, sel: SelectConfig, n_azimuths: int, k: int | None = None,
                prior: ShapePrior | None = None) -> tuple[int, list[StopState]]:
    """How many of the ordered ``views`` the rule takes, given all their softmaxes, and the
    state after each view taken (the same answer as taking them one at a time). ``k``: the
    most views the rule may take (default ``len(views)``; more: ``views`` are the first
    ones seen, and the last state says whether the rule has stopped within them)."""
    k = len(views) if k is None else k
    states = []
    for m in range(1, len(views) + 1):
        states.append(step(views[:m], class_probs[:m], view_probs[:m], sel, n_azimuths, k, prior))
        if states[-1].stop:
            return m, states
    return len(views), states
