"""Inference: chosen views -> a vote for the class, yaw for the pose.

The views are chosen from the map the selection strategy ranks by (:mod:`pipeline.learn.selection`:
the predicted entropy map, the predicted utility map, the mean utility map, or none) and
taken in that order until the stopping rule is met (:mod:`pipeline.learn.adaptive`;
``select.stop_class`` 0: all k); the class is the vote of the per-view predictions
(``select.vote``: summed log-probabilities, or the paper's majority, ties broken by summed
class probability); the pose is the yaw about +Z (:mod:`pipeline.learn.pose`) under
``select.yaw_fusion``: the paper's majority vote over the views' azimuth offsets
(``vote_step``, always reported) or the mode of the views' yaw distributions summed or
multiplied (``step``), and a continuous yaw read from the same distribution (``yaw_deg``).
With a shape network and a shape prior (``select.shape_class``, ``select.shape_yaw``:
:class:`pipeline.learn.adaptive.ShapePrior`) the class is the argmax of the class posterior
that starts from the shape's, and the pose (``step``, ``yaw_deg``) is read from the yaw
posterior that starts from the shape's (``vote_step`` stays the views' own vote).
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..config import DataSpec, SelectConfig
from .adaptive import LOG_FLOOR, ShapePrior, class_posterior, shape_prior, step, views_taken, yaw_posterior
from .pose import continuous_yaw, fused_yaw, half_turn_iou, ring_agreement, step_of, vote_yaw
from .selection import SCORE_MAP, choose_views


@dataclass
class Prediction:
    """One object's answer: class, pose and the views it came from.

    ``pose`` holds ``step`` (the answer, in rig steps, under ``select.yaw_fusion``),
    ``yaw_deg`` (continuous, from the same distribution), ``yaw_step``, ``vote_step`` /
    ``vote_deg`` (the paper's vote), ``votes``, ``confidence``, ``yaw_distribution``,
    ``fusion`` and ``ring_agreement``; ``per_view`` one dict per view used, in the order taken
    (view, ring, azimuth, class, class_prob, viewpoint, viewpoint_prob, and the posteriors'
    maxima after it: class_posterior, yaw_posterior); ``views_planned`` the k views the
    strategy chose (the first ``len(views_used)`` were taken); ``maps`` {name: (rings,
    azimuths) nested list}, e.g. the utility map the views were chosen from. ``depth`` ((k,
    S, S) uint8, the views used) is for pictures and never in the JSON; ``extra`` is the
    vote over extra views of the same mesh (a baseline); ``shape`` the shape network's own
    answer from the voxels (:meth:`pipeline.learn.adaptive.ShapePrior.to_json`; empty without one).
    """

    source: str
    class_name: str
    label: int
    confidence: float
    class_votes: int
    pose: dict
    views_used: list[int]
    per_view: list[dict]
    views_planned: list[int] = field(default_factory=list)
    maps: dict = field(default_factory=dict)
    depth: np.ndarray | None = None
    extra: "Prediction | None" = None
    shape: dict = field(default_factory=dict)

    def to_json(self) -> dict:
        """The JSON form ``predict`` prints: ``class`` for :attr:`class_name`, each map under its
        name, no depth."""
        out = {"source": self.source, "class": self.class_name, "label": self.label,
               "confidence": self.confidence, "class_votes": self.class_votes, "pose": self.pose,
               "views_used": self.views_used, "views_planned": self.views_planned, "per_view": self.per_view,
               **({"shape": self.shape} if self.shape else {}), **self.maps}
        if self.extra is not None:
            out["extra"] = self.extra.to_json()
        return out


#: with a stopping rule, how many more views each round of :meth:`Predictor.predict_many`
#: renders per mesh not yet stopped (cumulative 1, 2, 3, 5, 8, 12; then the last, again)
ROUNDS = (1, 1, 1, 2, 3, 4)


class _Seen:
    """The views of one mesh rendered and classified so far, in the order rendered."""

    def __init__(self):
        self.views: list[int] = []
        self.at: dict[int, int] = {}
        self.depth: list[np.ndarray] = []
        self.class_probs: list[np.ndarray] = []
        self.view_probs: list[np.ndarray] = []

    def add(self, views, depth, class_probs, view_probs) -> None:
        for v, d, c, p in zip(views, depth, class_probs, view_probs):
            self.at[int(v)] = len(self.views)
            self.views.append(int(v))
            self.depth.append(d)
            self.class_probs.append(c)
            self.view_probs.append(p)

    def probs(self, views=None) -> tuple[np.ndarray, np.ndarray]:
        """(class, viewpoint) softmaxes of ``views`` (default: all seen, in order)."""
        idx = range(len(self.views)) if views is None else [self.at[int(v)] for v in views]
        return np.array([self.class_probs[j] for j in idx]), np.array([self.view_probs[j] for j in idx])


def vote_class(probs: np.ndarray, method: str = "majority") -> tuple[int, float, int]:
    """(n_views, n_classes) softmax -> ``(label, confidence, votes)``.

    ``majority`` (the paper): the class most views predict; ties by summed probability of
    the tied classes. ``logprob``: the class of highest summed log-probability over the
    views (each probability floored at :data:`LOG_FLOOR`), i.e. the views taken as
    independent witnesses; ties to the lower index. Confidence = summed probability of the
    winner / n_views; votes = views whose argmax is the winner.
    """
    probs = np.asarray(probs, dtype=np.float64)
    pred = probs.argmax(1)
    votes = np.bincount(pred, minlength=probs.shape[1])
    score = probs.sum(0)
    if method == "majority":
        best = max(range(probs.shape[1]), key=lambda c: (votes[c], score[c], -c))
    elif method == "logprob":
        best = int(np.argmax(np.log(np.maximum(probs, LOG_FLOOR)).sum(0)))
    else:
        raise ValueError(f"unknown vote {method!r}; choose majority or logprob")
    return int(best), float(score[best] / len(probs)), int(votes[best])


def pose_step(views, view_probs: np.ndarray, n_azimuths: int, fusion: str, prior: ShapePrior | None = None) -> int:
    """The turn in rig steps the views say under ``fusion``: the paper's vote, or the mode of
    the fused yaw distribution (:func:`pipeline.learn.pose.fused_yaw`); with a shape ``prior``
    the mode of :func:`pipeline.learn.adaptive.yaw_posterior` (``vote`` read from the sum)."""
    if prior is not None and prior.yaw_weight:
        return int(np.argmax(yaw_posterior(views, view_probs, n_azimuths, fusion, prior)))
    if fusion == "vote":
        return vote_yaw(views, view_probs, n_azimuths)[0]
    return int(np.argmax(fused_yaw(views, view_probs, n_azimuths, fusion)))


def class_step(class_probs: np.ndarray, vote: str, prior: ShapePrior | None = None) -> int:
    """The class the views say under ``vote`` (:func:`vote_class`); with a shape ``prior`` the
    argmax of :func:`pipeline.learn.adaptive.class_posterior`."""
    if prior is not None and prior.class_weight:
        return int(np.argmax(class_posterior(class_probs, prior)))
    return vote_class(class_probs, vote)[0]


_CORES = 0   # cores this process computes on (0: all of them; :func:`single_core`)


def _threaded(fn, items) -> list:
    """``[fn(x) for x in items]`` on one thread per core: the voxelizer and the raster
    renderer are compiled loops that release the GIL, so meshes run side by side."""
    import os
    from concurrent.futures import ThreadPoolExecutor

    items = list(items)
    cores = _CORES or os.cpu_count() or 1
    if len(items) < 2 or cores < 2:
        return [fn(x) for x in items]
    with ThreadPoolExecutor(max_workers=min(cores, len(items))) as pool:
        return list(pool.map(fn, items))


def single_core() -> None:
    """From now on this process computes on one core: PyTorch, numba's parallel kernels and
    :func:`_threaded` (a worker process beside others, one per core)."""
    global _CORES
    import numba
    import torch

    torch.set_num_threads(1)
    numba.set_num_threads(1)
    _CORES = 1


class Predictor:
    """Class and pose of meshes (or point sets) from an entropy-map predictor and a view classifier.

    ``data_params``: the flat params of the data the models were trained on (manifest /
    model card): rig, voxel grid, normalization and renderer. ``renderer`` overrides the
    recorded one. Subclasses give :meth:`entropy_maps` and :meth:`classify` (and, for the
    ``utility`` and ``fixed`` strategies, :meth:`utility_maps` and :attr:`mean_utility`);
    :class:`NetworkPredictor` loads the trained models.
    """

    mean_utility: np.ndarray | None = None   # (n_views,) mean utility of the training objects
    made_with: tuple | None = None   # (class, models, renderer): to make it again in a worker process
    maps_from_shape: frozenset = frozenset()   # the map kinds ("entropy", "utility") read off the shape network
    yaw_weight: float = 0.5                  # of the utilities the utility model learnt (pipeline.learn.utility)

    def __init__(self, classes: list[str], data_params: dict, renderer: str | None = None,
                 selection: SelectConfig | None = None):
        from ..geometry.render import make_renderer

        self.classes = list(classes)
        self.spec = DataSpec.from_params(data_params)
        self.rig = self.spec.rig
        self.renderer_name = renderer or self.spec.renderer
        self.renderer = make_renderer(self.renderer_name, self.rig)
        self.selection = selection or SelectConfig()

    # -- the model-specific steps, batched over objects or views
    def entropy_maps(self, voxels: np.ndarray) -> np.ndarray:
        """(N, 56, 56, 56) bool -> (N, rings, azimuths) predicted entropy maps."""
        raise NotImplementedError

    def classify(self, depth_u8: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(N, H, W) uint8 views -> (class softmax (N, C), viewpoint softmax (N, n_views))."""
        raise NotImplementedError

    def utility_maps(self, voxels: np.ndarray) -> np.ndarray:
        """(N, 56, 56, 56) bool -> (N, rings, azimuths) predicted utility maps."""
        raise NotImplementedError(f"{type(self).__name__} has no utility model")

    def shape_outputs(self, voxels: np.ndarray) -> dict | None:
        """(N, 56, 56, 56) bool -> the shape network's heads (:func:`pipeline.learn.shape.shape_outputs`:
        ``class`` and ``yaw`` softmaxes, ``entropy`` and ``utility`` maps), or None without one."""
        return None

    def grid_maps(self, kind: str, voxels: np.ndarray, shape: dict | None = None) -> np.ndarray:
        """(N, rings, azimuths) ``kind`` maps ("entropy" or "utility") of the grids: from
        :meth:`entropy_maps` / :meth:`utility_maps`, or from the shape network's heads where
        :attr:`maps_from_shape` names the kind (``shape``: its outputs for these grids, when
        already computed)."""
        if kind in self.maps_from_shape:
            out = self.shape_outputs(voxels) if shape is None else shape
            return out[kind].reshape(len(voxels), self.rig.n_rings, self.rig.n_azimuths)
        return self.entropy_maps(voxels) if kind == "entropy" else self.utility_maps(voxels)

    def shape_priors(self, voxels: np.ndarray, shape: dict | None = None) -> list[ShapePrior | None]:
        """One :class:`ShapePrior` per grid under :attr:`selection`'s weights (None: no prior);
        ``shape``: the shape network's outputs for these grids, when already computed."""
        out = None
        if self.selection.shape_prior:
            out = self.shape_outputs(voxels) if shape is None else shape
        if out is None:
            return [None] * len(voxels)
        halves = [half_turn_iou(g) if self.selection.half_turn_iou > 0 else 0.0 for g in voxels]
        return [shape_prior(self.selection, c, y, h) for c, y, h in zip(out["class"], out["yaw"], halves)]

    def selection_maps(self, voxels: np.ndarray, shape: dict | None = None) -> tuple[str | None, np.ndarray]:
        """``(name, (N, rings, azimuths) maps)`` the strategy ranks views by
        (:data:`pipeline.learn.selection.SCORE_MAP`; ``coverage``: zeros, named None);
        ``shape`` as for :meth:`grid_maps`."""
        kind, dims = SCORE_MAP[self.selection.strategy], (len(voxels), self.rig.n_rings, self.rig.n_azimuths)
        if kind in ("entropy", "utility"):
            return f"{kind}_map", self.grid_maps(kind, voxels, shape)
        if kind == "mean_utility":
            if self.mean_utility is None:
                raise NotImplementedError(f"{type(self).__name__} has no mean utility map (select.strategy fixed)")
            return "mean_utility_map", np.broadcast_to(np.reshape(self.mean_utility, dims[1:]), dims)
        return None, np.zeros(dims)

    def plan_grids(self, voxels: np.ndarray) -> tuple[str | None, np.ndarray, list[ShapePrior | None]]:
        """:meth:`selection_maps` and :meth:`shape_priors` of the grids, the shape network run
        once for both (and not at all when neither needs it: no prior, and a strategy that ranks
        no map off its heads)."""
        ranked = SCORE_MAP[self.selection.strategy]
        shape = self.shape_outputs(voxels) if self.selection.shape_prior or ranked in self.maps_from_shape else None
        name, maps = self.selection_maps(voxels, shape)
        return name, maps, self.shape_priors(voxels, shape)

    def best_views(self, scores: np.ndarray) -> list[int]:
        """View indices chosen from a (rings, azimuths) map of scores by :attr:`selection`, best first."""
        return choose_views(scores, self.selection, self.rig)

    # -- the whole path
    def predict(self, vertices: np.ndarray, faces: np.ndarray, source: str = "") -> Prediction:
        """The whole path on one validated mesh (the prediction keeps the depth of its views).
        With a stopping rule (``select.stop_class`` > 0) the views are rendered and classified
        one at a time, in the strategy's order, until the rule stops; the answer is the one
        :meth:`predict_many` gives, which renders all k."""
        if self.selection.stop_class <= 0:
            return self.predict_many([(vertices, faces)], sources=[source], keep_depth=True)[0]
        from ..data.process import prepare_mesh
        from ..geometry.depth import encode_depth_counts

        v, vox, _ = prepare_mesh(vertices, faces, self.spec)
        name, maps, priors = self.plan_grids(vox[None])
        return self.take_views(self.best_views(maps[0]),
                               lambda views: encode_depth_counts(self.renderer(v, faces, views=views))[0],
                               {name: maps[0]} if name else None, source, priors[0])

    def predict_points(self, points: np.ndarray, source: str = "") -> Prediction:
        """The same path for an object given as points (a scene candidate): voxels from the
        points, best views from the predicted map, splat depth views of the points."""
        from ..geometry.depth import encode_depth_counts
        from ..geometry.points import normalize_points, render_points, voxelize_points

        p, _ = normalize_points(points, self.spec.frame.normalize)
        vox = voxelize_points(p, grid=self.spec.voxels.grid, pad=self.spec.voxels.pad)
        name, maps, priors = self.plan_grids(vox[None])
        return self.take_views(self.best_views(maps[0]),
                               lambda views: encode_depth_counts(render_points(p, self.rig, views=views))[0],
                               {name: maps[0]} if name else None, source, priors[0])

    def take_views(self, planned: list[int], render, maps: dict | None, source: str = "",
                   prior: ShapePrior | None = None) -> Prediction:
        """Render and classify the planned views (``render(views) -> (n, H, W) uint8``): all at
        once without a stopping rule, else one at a time until the rule stops."""
        if self.selection.stop_class <= 0:
            depth = render(planned)
            return self.decide(planned, *self.classify(depth), maps=maps, source=source, depth=depth, prior=prior)
        depth, cps, vps = [], [], []
        for j, view in enumerate(planned):
            depth.append(render([view])[0])
            cp, vp = self.classify(depth[-1][None])
            cps.append(cp[0])
            vps.append(vp[0])
            if step(planned[:j + 1], np.array(cps), np.array(vps), self.selection, self.rig.n_azimuths,
                    len(planned), prior).stop:
                break
        return self.decide(planned, np.array(cps), np.array(vps), maps=maps, source=source, depth=np.stack(depth),
                           prior=prior)

    def predict_many(self, meshes: list[tuple[np.ndarray, np.ndarray]], sources: list[str] | None = None,
                     keep_depth: bool = False, extra_views: list[list[int]] | None = None) -> list[Prediction]:
        """:meth:`predict` for several meshes, each network run once per round on the whole batch.

        Without a stopping rule all k views are rendered and classified in one round; with one,
        in rounds of :data:`ROUNDS` more views each over the meshes not yet stopped, so few
        views past the stop are rendered (the answer is the one of taking them one at a time).
        ``extra_views`` (one list per mesh): as many of them as the chosen ones took are
        rendered and classified too (those not rendered yet) and voted over on their own, as
        :attr:`Prediction.extra` (a baseline: e.g. random views of the same mesh)."""
        from ..data.process import prepare_mesh

        if not meshes:
            return []
        prepared = _threaded(lambda m: prepare_mesh(m[0], m[1], self.spec), meshes)
        norm = [(p[0], f) for p, (_, f) in zip(prepared, meshes)]
        grids = np.stack([p[1] for p in prepared])
        name, maps, priors = self.plan_grids(grids)
        planned = [self.best_views(e) for e in maps]
        seen = [_Seen() for _ in meshes]
        active = list(range(len(meshes)))
        rounds = (itertools.chain(ROUNDS, itertools.repeat(ROUNDS[-1])) if self.selection.stop_class > 0
                  else (max(map(len, planned)),))
        for size in rounds:
            self._see(norm, seen, {i: planned[i][len(seen[i].views):len(seen[i].views) + size] for i in active})
            active = [i for i in active if not self._stopped(seen[i], planned[i], priors[i])]
            if not active:
                break
        out = []
        for i, vs in enumerate(planned):
            cp, vp = seen[i].probs()
            out.append(self.decide(vs, cp, vp, maps={name: maps[i]} if name else None,
                                   source=sources[i] if sources else "",
                                   depth=np.stack(seen[i].depth) if keep_depth else None, prior=priors[i]))
        if extra_views is not None:   # as many extra views as the chosen ones took
            want = [list(x[:len(r.views_used)]) for x, r in zip(extra_views, out)]
            self._see(norm, seen, {i: [v for v in w if v not in seen[i].at] for i, w in enumerate(want)})
            for i, w in enumerate(want):
                cp, vp = seen[i].probs(w)
                out[i].extra = self.decide(w, cp, vp, adaptive=False, prior=priors[i])
        return out

    def _stopped(self, seen: "_Seen", planned: list[int], prior: ShapePrior | None = None) -> bool:
        """Whether the views seen so far (a prefix of ``planned``) end the stopping rule's walk."""
        return len(seen.views) >= len(planned) or views_taken(
            seen.views, *seen.probs(), self.selection, self.rig.n_azimuths, len(planned), prior)[1][-1].stop

    def _see(self, norm, seen: list["_Seen"], views: dict[int, list[int]]) -> None:
        """Render and classify ``views[i]`` of mesh ``norm[i]``, all meshes' views in one batch."""
        from ..geometry.depth import encode_depth_counts

        todo = [i for i, vs in views.items() if vs]
        if not todo:
            return
        render = lambda i: encode_depth_counts(self.renderer(*norm[i], views=views[i]))[0]  # noqa: E731
        # raster: a GIL-free compiled loop; the OpenGL and Embree backends keep state of their own
        depth = _threaded(render, todo) if self.renderer_name == "raster" else [render(i) for i in todo]
        cp, vp = self.classify(np.concatenate(depth))
        start = 0
        for i, d in zip(todo, depth):
            seen[i].add(views[i], d, cp[start:start + len(d)], vp[start:start + len(d)])
            start += len(d)

    def decide(self, views, class_probs, view_probs, maps: dict | None = None, source="",
               depth=None, adaptive: bool = True, prior: ShapePrior | None = None) -> Prediction:
        """Votes over the planned views, in order, as far as the stopping rule takes them
        (``adaptive`` False: all of them; softmaxes may be given for a prefix only, the views
        taken one at a time) -> the :class:`Prediction` (``maps``: {name: (rings, azimuths)
        map} reported beside it, e.g. the entropy map the views were chosen from; ``prior``:
        the shape network's, the posteriors' start)."""
        n_a, sel = self.rig.n_azimuths, self.selection
        planned = [int(v) for v in views]
        if adaptive:
            m, states = views_taken(planned[:len(class_probs)], class_probs, view_probs, sel, n_a, prior=prior)
        else:
            m, states = len(class_probs), [None] * len(class_probs)
        views, class_probs, view_probs = planned[:m], class_probs[:m], view_probs[:m]
        label, conf, votes = vote_class(class_probs, sel.vote)
        if prior is not None and prior.class_weight:
            label = class_step(class_probs, sel.vote, prior)
            conf = float(class_posterior(class_probs, prior)[label])
            votes = int(np.sum(np.asarray(class_probs).argmax(1) == label))
        vote_step, vconf, pvotes = vote_yaw(views, view_probs, n_a)
        dist = yaw_posterior(views, view_probs, n_a, "sum" if sel.yaw_fusion == "vote" else sel.yaw_fusion, prior) \
            if prior is not None and prior.yaw_weight else fused_yaw(views, view_probs, n_a, sel.yaw_fusion)
        yaw = continuous_yaw(dist)
        per_view = []
        for v, cp, vp, s in zip(views, class_probs, view_probs, states):
            r, a = divmod(int(v), n_a)
            c, p = int(cp.argmax()), int(vp.argmax())
            per_view.append({"view": int(v), "ring": r, "azimuth": a, "class": self.classes[c],
                             "class_prob": round(float(cp[c]), 4), "viewpoint": p,
                             "viewpoint_prob": round(float(vp[p]), 4),
                             **({"class_posterior": round(s.class_conf, 4), "yaw_posterior": round(s.yaw_conf, 4)}
                                if s is not None else {})})
        pose = {"step": pose_step(views, view_probs, n_a, sel.yaw_fusion, prior), "fusion": sel.yaw_fusion,
                "yaw_deg": round(yaw, 2), "yaw_step": step_of(yaw, n_a), "vote_step": vote_step,
                "vote_deg": vote_step * 360.0 / n_a, "votes": pvotes, "confidence": round(vconf, 4),
                "yaw_distribution": np.round(dist, 4).tolist(),
                "ring_agreement": round(ring_agreement(views, view_probs, n_a), 4)}
        return Prediction(source=source, class_name=self.classes[label], label=label, confidence=round(conf, 4),
                          class_votes=votes, pose=pose, views_used=views, per_view=per_view, views_planned=planned,
                          maps={name: np.round(m_, 4).tolist() for name, m_ in (maps or {}).items()},
                          depth=None if depth is None else depth[:m],
                          shape=prior.to_json(self.classes) if prior is not None else {})


class NetworkPredictor(Predictor):
    """The trained models under ``MODELS``: ``classifier/model.pt`` (needed), ``entropy/`` and
    ``utility/`` (the entropy and utility 3D CNNs) and ``shape/`` (the shape network). The
    entropy and utility maps come from their own networks where those exist, else from the
    shape network's heads; the shape prior needs the shape network."""

    def __init__(self, models: str | Path = "data/models", renderer: str | None = None,
                 selection: SelectConfig | None = None):
        import torch

        from ..core.errors import DatasetError
        from .models import load_model

        models = Path(models)
        self.made_with = (type(self), str(models), renderer)
        self.classifier, self.card = load_model(models / "classifier" / "model.pt")
        p = self.card.get("data_params")
        if p is None:
            raise DatasetError(f"{models}: model cards lack the data params (trained by an older version; retrain)")
        super().__init__(self.card["classes"], p, renderer=renderer, selection=selection)
        self._torch = torch

        def optional(name: str):
            path = models / name / "model.pt"
            if not path.is_file():
                return None, None
            model, card = load_model(path, self.classes if name == "shape" else None)
            if card.get("data_params") != p:
                raise DatasetError(f"{path}: trained on data made with other params than the classifier's")
            return model, card

        self.entropy_model, self.entropy_card = optional("entropy")
        self.utility_model, self.utility_card = optional("utility")
        self.shape_model, self.shape_card = optional("shape")
        if self.shape_model is not None:
            self.maps_from_shape = frozenset(kind for kind, own in (("entropy", self.entropy_model),
                                                                    ("utility", self.utility_model)) if own is None)
        maps_card = self.utility_card or self.shape_card
        if maps_card is not None:
            self.mean_utility = np.asarray(maps_card["train_mean_utility"])
            self.yaw_weight = maps_card["yaw_weight"]
        if self.entropy_model is None and self.shape_model is None:
            raise DatasetError(f"{models}: no entropy map predictor (entropy/model.pt or shape/model.pt; run the "
                               f"train_shape stage)")
        if SCORE_MAP[self.selection.strategy] in ("utility", "mean_utility") and maps_card is None:
            raise DatasetError(f"{models / 'utility' / 'model.pt'}: no utility model for select.strategy "
                               f"{self.selection.strategy} (run the utility_labels and train_shape stages)")
        if self.selection.shape_prior and self.shape_model is None:
            raise DatasetError(f"{models / 'shape' / 'model.pt'}: no shape network for select.shape_class / "
                               f"select.shape_yaw (run the train_shape stage, or set both to 0)")

    def shape_outputs(self, voxels: np.ndarray) -> dict | None:
        """In the precision the shape network trained in."""
        if self.shape_model is None:
            return None
        from .shape import shape_outputs

        return shape_outputs(self.shape_model, voxels, self.shape_card["params"]["precision"])

    def utility_maps(self, voxels: np.ndarray) -> np.ndarray:
        if self.utility_model is not None:
            return self._maps(self.utility_model, self.utility_card, voxels)
        if "utility" in self.maps_from_shape:
            return self.grid_maps("utility", voxels)
        return super().utility_maps(voxels)

    def entropy_maps(self, voxels: np.ndarray) -> np.ndarray:
        """In the precision the model was trained in (its card's ``precision``, fp32 for older cards)."""
        if self.entropy_model is None:
            return self.grid_maps("entropy", voxels)
        return self._maps(self.entropy_model, self.entropy_card, voxels)

    def _maps(self, model, card: dict, voxels: np.ndarray) -> np.ndarray:
        from .models import autocast

        torch = self._torch
        with torch.no_grad(), autocast("cpu", card["params"].get("precision", "fp32")):
            x = torch.from_numpy(np.asarray(voxels, np.float32)[:, None])
            e = model(x).float().numpy()
        return e.reshape(len(e), self.rig.n_rings, self.rig.n_azimuths)

    def classify(self, depth_u8: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The views are resized to the classifier's input size exactly as its training views were
        (:func:`pipeline.learn.viewcache.resize_views`)."""
        from .models import classify_views
        from .viewcache import resize_views

        lc, lv = classify_views(self.classifier, resize_views(depth_u8, self.card["input_size"]),
                                precision=self.card["params"].get("precision", "fp32"))
        torch = self._torch
        return torch.softmax(lc, 1).numpy(), torch.softmax(lv, 1).numpy()
