"""The settings of view selection and evaluation: sections ``select`` and ``evaluate``.

Apart from :mod:`pipeline.config` (which re-exports them) so that the training stages,
which never read them, do not depend on them: changing how views are chosen reruns only
``evaluate``.
"""

from __future__ import annotations

from dataclasses import dataclass, field

STRATEGIES = ("peaks", "spread", "utility", "fixed", "coverage")   # pipeline.learn.selection.SCORE_MAP
VOTES = ("majority", "logprob")
YAW_FUSIONS = ("vote", "sum", "product")   # how the pose is read from the views (pipeline.learn.pose.fused_yaw)


def _choice(owner: str, name: str, value, allowed) -> None:
    if value not in allowed:
        raise ValueError(f"{owner}.{name} must be one of {', '.join(map(str, allowed))}, not {value!r}")


@dataclass(frozen=True)
class SelectConfig:
    """``select``: how ``predict`` and ``evaluate`` choose the views to classify
    (:mod:`pipeline.learn.selection`); the default won on validation objects (README)."""

    strategy: str = "utility"  # won on validation objects of real ModelNet10 (README "View selection")
    k: int = 12                # views to use; 0 = the number of peaks of the predicted map
    min_distance: int = 2      # spread, utility, fixed: rig steps between chosen views
    vote: str = "logprob"      # class from the views: logprob (summed log-probabilities) or majority (the paper)
    yaw_fusion: str = "sum"    # pose from the views' whole yaw distributions summed, or multiplied
                               # (pipeline.learn.pose.fused_yaw), or vote (the paper's majority)
    stop_class: float = 0.999  # adaptive views: stop once the class posterior reaches this (0: never, k views:
    stop_yaw: float = 0.5      # ... the paper) and the yaw posterior this (pipeline.learn.adaptive)
    shape_class: float = 1.0   # weight of the shape network's class log-probabilities in the views' class
                               # posterior (0: no shape prior, the paper; pipeline.learn.adaptive.ShapePrior)
    shape_yaw: float = 0.0     # ... and of its yaw log-probabilities in the views' yaw posterior
    half_turn_iou: float = 0.9 # with a shape prior: a grid that matches itself turned by 180 degrees with at
                               # least this IoU leaves the tie between a turn and its half turn unsplit when
                               # the rule stops (0: never)

    def __post_init__(self):
        _choice("select", "strategy", self.strategy, STRATEGIES)
        _choice("select", "vote", self.vote, VOTES)
        _choice("select", "yaw_fusion", self.yaw_fusion, YAW_FUSIONS)
        if self.k < 0 or self.min_distance < 0:
            raise ValueError("select.k and select.min_distance must be >= 0")
        if not (0 <= self.stop_class <= 1 and 0 <= self.stop_yaw <= 1):
            raise ValueError("select.stop_class and select.stop_yaw must be in [0, 1] (0: no early stop)")
        if not 0 <= self.half_turn_iou <= 1:
            raise ValueError("select.half_turn_iou must be in [0, 1] (0: never)")
        if self.shape_class < 0 or self.shape_yaw < 0:
            raise ValueError("select.shape_class and select.shape_yaw must be >= 0 (0: no shape prior)")

    @property
    def shape_prior(self) -> bool:
        """Whether the shape network's posteriors weigh in (either weight above 0)."""
        return self.shape_class > 0 or self.shape_yaw > 0


@dataclass
class EvalConfig:
    """``evaluate``: the test-split experiments (:mod:`pipeline.learn.evaluate`)."""

    rotations: list[int] = field(default_factory=lambda: list(range(12)))  # turns in rig steps
    continuous_turns: int = 2          # random (seeded) continuous turns per test mesh
    noise: list[float] = field(default_factory=lambda: [0.02, 0.04, 0.06, 0.08, 0.10])
    curve_k: list[int] = field(default_factory=lambda: list(range(1, 13)))   # selection curve
    random_baseline: bool = True       # the turned and noisy meshes: also vote over as many random views
    max_objects: int | None = None
    seed: int = 0
