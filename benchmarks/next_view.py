"""The next view from what was seen, against the `utility` order and random next views (issue #33, item 2).

All three take the same first view (the `utility` strategy's best) and the same stopping
rule (`select.stop_class`, `select.stop_yaw`, at most `select.k` views, `pipeline.learn.adaptive`);
they differ in how each next view is chosen:

* ``utility``: the utility strategy's order, fixed before any view is seen (the default);
* ``posterior``: the view of highest expected out-of-sample utility under the posteriors
  so far,  E[v] = sum_c sum_s P(c) P(s) Q[c, u(v, s)],  where P(c) is the class posterior
  and P(s) the yaw posterior (turn in steps) of the views taken, u(v, s) the canonical
  viewpoint that camera view v shows an object turned by s (same ring, azimuth a(v) - s),
  and Q[c, u] the mean utility of canonical view u over the training objects of class c,
  read out of sample by the utility labels' fold classifiers (``labels.parquet``), with the
  validation objects left out of Q; views within ``select.min_distance`` of a taken view
  are skipped while others remain;
* ``random``: the next views drawn uniformly from the views not yet taken (seeded; the mean
  of ``--draws`` draws).

Scored on the training objects every model held out for validation, never the test split:

    python benchmarks/next_view.py [--data data]
"""

import argparse
import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from pipeline.bench import machine  # noqa: E402
from pipeline.config import load_config  # noqa: E402
from pipeline.learn.adaptive import class_posterior, step, stop_fusion  # noqa: E402
from pipeline.learn.records import validation_records  # noqa: E402
from pipeline.learn.view_tables import _vote, chosen_views  # noqa: E402
from pipeline.learn.infer import NetworkPredictor  # noqa: E402
from pipeline.learn.pose import fused_yaw  # noqa: E402
from pipeline.learn.selection import view_distance  # noqa: E402

THRESHOLDS = [(0.9, 0.5), (0.95, 0.7), (0.99, 0.8), (0.999, 0.9), (1.0, 1.0)]   # (stop_class, stop_yaw)


def class_view_utility(labels_path: Path, leave_out: set, n_classes: int) -> np.ndarray:
    """(n_classes, n_views) mean out-of-sample utility of each canonical view, per class."""
    import pyarrow.parquet as pq

    d = pq.read_table(labels_path, columns=["object_id", "label", "utility"]).to_pydict()
    keep = [i for i, o in enumerate(d["object_id"]) if o not in leave_out]
    u = np.array([d["utility"][i] for i in keep], np.float64)
    lab = np.array([d["label"][i] for i in keep])
    return np.stack([u[lab == c].mean(0) for c in range(n_classes)])


def expected_utility(q: np.ndarray, p_class: np.ndarray, p_yaw: np.ndarray, n_azimuths: int) -> np.ndarray:
    """(n_views,) E[Q[c, u(v, s)]] under the class (C,) and yaw (n_azimuths,) posteriors."""
    n_v = q.shape[1]
    ring, az = np.divmod(np.arange(n_v), n_azimuths)
    s = np.arange(n_azimuths)
    canon = ring[:, None] * n_azimuths + (az[:, None] - s[None, :]) % n_azimuths     # (n_views, turns)
    by_class = p_class @ q                                                            # (n_views,) per canonical view
    return by_class[canon] @ p_yaw


def take(rec, first: int, nxt, sel, n_a: int) -> list[int]:
    """Views taken one at a time from ``first``, each next ``nxt(views)``, until the rule stops."""
    views = [first]
    while True:
        st = step(views, rec.class_probs[views], rec.view_probs[views], sel, n_a, sel.k)
        if st.stop:
            return views
        views.append(nxt(views))


def spread_best(scores: np.ndarray, taken: list[int], min_distance: int, n_a: int) -> int:
    """The highest-scoring view not taken, ``min_distance`` from every taken view while one is."""
    order = np.argsort(-scores, kind="stable")
    for d in range(min_distance, -1, -1):
        for v in order:
            if v not in taken and all(view_distance(v, t, n_a) >= d for t in taken):
                return int(v)
    raise ValueError("no view left")


def run(recs, pred, q, sel, draws: int) -> dict:
    n_a, n_v = pred.rig.n_azimuths, q.shape[1]
    fusion = stop_fusion(sel)
    rows = {"utility": [], "posterior": [], "object+posterior": [], "random": []}
    q_mean = q.mean(0)
    for i, r in enumerate(recs):
        order = chosen_views(r, pred)
        rows["utility"].append(take(r, order[0], lambda vs, o=order: o[len(vs)], sel, n_a))

        def posterior_next(vs, r=r):
            pc = class_posterior(r.class_probs[vs])
            py = fused_yaw(vs, r.view_probs[vs], n_a, fusion)
            return spread_best(expected_utility(q, pc, py, n_a), vs, sel.min_distance, n_a)

        rows["posterior"].append(take(r, order[0], posterior_next, sel, n_a))

        def object_posterior_next(vs, r=r):
            pc = class_posterior(r.class_probs[vs])
            py = fused_yaw(vs, r.view_probs[vs], n_a, fusion)
            shift = expected_utility(q, pc, py, n_a) - expected_utility(q_mean[None], np.ones(1), py, n_a)
            return spread_best(np.ravel(r.umap) + shift, vs, sel.min_distance, n_a)

        rows["object+posterior"].append(take(r, order[0], object_posterior_next, sel, n_a))
        for d in range(draws):
            rng = np.random.default_rng([i, d])
            rest = [v for v in rng.permutation(n_v).tolist() if v != order[0]]
            rows["random"].append(take(r, order[0], lambda vs, rest=rest: rest[len(vs) - 1], sel, n_a))
    out = {}
    for name, taken in rows.items():
        rs = recs if name != "random" else [r for r in recs for _ in range(draws)]
        ok = np.array([_vote(r, vs, n_a, sel.vote, sel.yaw_fusion) for r, vs in zip(rs, taken)], float)
        out[name] = {"class_acc": ok[:, 0].mean(), "pose_acc": ok[:, 1].mean(),
                     "mean_views": float(np.mean([len(v) for v in taken]))}
    return out


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--data", type=Path, default=Path("data"), help="DVC data folder (shards/, models/, utility/)")
    ap.add_argument("--draws", type=int, default=5, help="random next views: draws per object")
    a = ap.parse_args()
    t = time.time()
    sel = load_config().select
    pred = NetworkPredictor(a.data / "models", selection=sel)
    recs = validation_records(a.data / "shards" / "train", pred, log=lambda *_: None)
    val_ids = {r.object_id for r in recs}
    q = class_view_utility(a.data / "utility" / "labels.parquet", val_ids, len(pred.classes))
    print(f"{len(recs)} validation objects; {machine()}; classified in {time.time() - t:.0f} s; "
          f"first view and order: {sel.strategy}, at most {sel.k} views, min_distance {sel.min_distance}, "
          f"vote {sel.vote}, yaw_fusion {sel.yaw_fusion}; Q from {a.data / 'utility' / 'labels.parquet'} "
          f"without the validation objects")
    print("\nstop_class stop_yaw | " + " | ".join(f"{n:^22s}" for n in ("utility", "posterior", "object+posterior", "random")))
    print(" " * 20 + "| " + " | ".join(f"{'class':>6s} {'pose':>6s} {'views':>6s}  " for _ in range(4)))
    for c, y in THRESHOLDS + ([(sel.stop_class, sel.stop_yaw)] if (sel.stop_class, sel.stop_yaw) not in THRESHOLDS
                              else []):
        s = replace(sel, stop_class=c, stop_yaw=y)
        res = run(recs, pred, q, s, a.draws)
        mark = "  <- params" if (c, y) == (sel.stop_class, sel.stop_yaw) else ""
        print(f"{c:10g} {y:8g} | " + " | ".join(f"{m['class_acc']:6.3f} {m['pose_acc']:6.3f} {m['mean_views']:6.2f}  "
                                                 for m in res.values()) + mark)


if __name__ == "__main__":
    main()
