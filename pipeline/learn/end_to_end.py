"""The evaluation's end-to-end experiments from the mesh: every test mesh turned (by the rig's
azimuth steps and by random angles) and noised, re-normalized, re-voxelized, re-rendered and
predicted, in worker processes (one per core, each with its own copy of the networks) while the
main process makes the view tables; then the turned, continuous and noisy tables."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..config import EvalConfig
from ..data.dataset import safe_join
from ..geometry.meshio import load_mesh
from .infer import Prediction, Predictor
from .pose import rotate_z, step_of, yaw_error
from .records import ObjectRecord, record_prior
from .selection import random_views
from .view_tables import chosen_views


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
