"""Adaptive views: take the chosen views in order and stop once the votes are confident.

After each view the two posteriors are updated from the views so far:

* the class posterior: the views as independent witnesses, ``softmax(sum log p)`` of their
  class softmaxes, each probability floored at :data:`pipeline.learn.infer.LOG_FLOOR`
  (the posterior of the ``logprob`` vote, whatever ``select.vote`` is);
* the yaw posterior: :func:`pipeline.learn.pose.fused_yaw` of the views' viewpoint
  softmaxes (``product`` under ``select.yaw_fusion: product``, else ``sum``).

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
from .pose import fused_yaw

LOG_FLOOR = 1e-6   # a view's class probability is floored here, so one view cannot veto a class


def class_posterior(class_probs: np.ndarray) -> np.ndarray:
    """(n, C) per-view class softmaxes -> (C,) ``softmax(sum_views log max(p, LOG_FLOOR))``."""
    logp = np.log(np.maximum(np.asarray(class_probs, np.float64), LOG_FLOOR)).sum(0)
    e = np.exp(logp - logp.max())
    return e / e.sum()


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


def step(views, class_probs, view_probs, sel: SelectConfig, n_azimuths: int, k: int) -> StopState:
    """The state after the views seen so far (``views``, their softmaxes; ``k``: the most
    views the rule may take)."""
    c = float(class_posterior(class_probs).max())
    y = float(fused_yaw(views, view_probs, n_azimuths, stop_fusion(sel)).max())
    confident = sel.stop_class > 0 and c >= sel.stop_class and y >= sel.stop_yaw
    return StopState(len(views), c, y, confident or len(views) >= k)


def views_taken(views, class_probs, view_probs, sel: SelectConfig, n_azimuths: int, k: int | None = None
                ) -> tuple[int, list[StopState]]:
    """How many of the ordered ``views`` the rule takes, given all their softmaxes, and the
    state after each view taken (the same answer as taking them one at a time). ``k``: the
    most views the rule may take (default ``len(views)``; more: ``views`` are the first
    ones seen, and the last state says whether the rule has stopped within them)."""
    k = len(views) if k is None else k
    states = []
    for m in range(1, len(views) + 1):
        states.append(step(views[:m], class_probs[:m], view_probs[:m], sel, n_azimuths, k))
        if states[-1].stop:
            return m, states
    return len(views), states
