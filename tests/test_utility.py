"""View utility: labels of a stub classifier, cross-fitting out of sample, the utility model and
the selection strategies built on it (pipeline.learn.utility, pipeline.learn.selection, pipeline.learn.evaluate)."""

import json
import shutil

import numpy as np
import pytest

from pipeline.config import STRATEGIES, ClassifierConfig, UtilityLabelConfig, UtilityModelConfig
from pipeline.learn.records import ObjectRecord
from pipeline.learn.view_tables import curve_margins, selection_curve
from pipeline.geometry.rig import Rig
from pipeline.learn.selection import SCORE_MAP, choose_views, coverage_views
from pipeline.learn.utility import assign_folds, object_utilities, rank_correlation, view_utility

from .oracle import paper_select

N_R, N_A, N_V, N_C = 5, 12, 60, 3
GOOD_RING = 2
RING2 = list(range(12 * GOOD_RING, 12 * GOOD_RING + 12))


def stub_probs(label: int, wrong: int = 1, shift: int = 3):
    """A classifier right only on ring 2: there class ``label`` at 0.9 and the true viewpoint
    at 1; elsewhere class ``wrong`` at 0.8 (``label`` 0.1) and the viewpoint ``shift``
    azimuth steps off (a wrong yaw)."""
    cp = np.full((N_V, N_C), 0.05)
    vp = np.zeros((N_V, N_V))
    for v in range(N_V):
        r, a = divmod(v, N_A)
        if r == GOOD_RING:
            cp[v, label], vp[v, v] = 0.9, 1.0
            cp[v] /= cp[v].sum()
        else:
            cp[v] = 0.1 / (N_C - 1)
            cp[v, label], cp[v, wrong] = 0.1, 0.8
            cp[v] /= cp[v].sum()
            vp[v, 12 * r + (a + shift) % N_A] = 1.0
    return cp, vp


def test_a_stub_classifier_right_on_one_ring_gives_that_ring_as_its_utilities():
    """Views whose pixels say which view they are; the stub answers from that: utility 1 on
    ring 2 (P(true class) 1, right yaw), 0 elsewhere, exactly."""
    n_obj, labels = 4, np.array([0, 2, 1, 0])
    views = np.zeros((n_obj, N_V, 8, 8), np.uint8)
    for v in range(N_V):
        views[:, v] = 10 + 4 * v          # no two views alike: no object is symmetric
    views[:, :, 0, 0] = (labels + 1)[:, None]

    def classify(x):
        cp, vp = np.zeros((len(x), N_C)), np.zeros((len(x), N_V))
        for i, img in enumerate(x):
            v, lab = (int(img[1, 1]) - 10) // 4, int(img[0, 0]) - 1
            r, a = divmod(v, N_A)
            if r == GOOD_RING:
                cp[i, lab], vp[i, v] = 1.0, 1.0
            else:
                cp[i, (lab + 1) % N_C], vp[i, 12 * r + (a + 5) % N_A] = 1.0, 1.0
        return cp, vp

    u = object_utilities(classify, views, labels, N_R, N_A, yaw_weight=0.5, batch=3)
    expect = np.zeros(N_V)
    expect[RING2] = 1.0
    for i in range(n_obj):
        np.testing.assert_array_equal(u["utility"][i], expect)
        assert u["symmetric"][i] == [0]
    np.testing.assert_array_equal(u["class_prob"], u["yaw_prob"])


def test_utility_is_the_weighted_sum_of_its_parts_and_counts_symmetric_turns():
    cp, vp = stub_probs(0, shift=6)
    u = view_utility(cp, vp, 0, {0}, N_A, yaw_weight=0.25)
    off = 0.75 * cp[0, 0]   # views off ring 2: P(true class) 0.1/..., yaw wrong
    assert np.allclose(u[RING2], 0.75 * cp[RING2[0], 0] + 0.25) and np.allclose(np.delete(u, RING2), off)
    # an object that matches itself turned by 6 steps: the off-ring views' yaw is right too
    u6 = view_utility(cp, vp, 0, {0, 6}, N_A, yaw_weight=0.25)
    assert np.allclose(np.delete(u6, RING2), off + 0.25)


def test_folds_partition_the_objects_evenly_and_rank_correlation():
    ids = [f"o{i}" for i in range(11)]
    f = assign_folds(ids, 3, 0)
    assert sorted(np.bincount(f).tolist()) == [3, 4, 4]
    assert (assign_folds(ids, 3, 0) == f).all() and not (assign_folds(ids, 3, 1) == f).all()
    assert rank_correlation([1, 2, 3], [10, 20, 30]) == pytest.approx(1.0)
    assert rank_correlation([1, 2, 3], [3, 2, 1]) == pytest.approx(-1.0)
    assert rank_correlation([1, 1, 1], [1, 2, 3]) == 0.0


def test_the_new_strategies_pick_what_they_promise():
    assert set(SCORE_MAP) == set(STRATEGIES)
    m = np.zeros((N_R, N_A))
    m[GOOD_RING] = np.linspace(1.0, 0.5, N_A)
    for s in ("utility", "fixed", "spread"):   # the same greedy rule over whichever map
        assert choose_views(m, paper_select(s, 12, 1)) == RING2
    cov = coverage_views(Rig(), 12)
    assert len(set(cov)) == 12 and cov[0] == 12 * (N_R // 2)
    assert choose_views(np.zeros((N_R, N_A)), paper_select("coverage", 6)) == cov[:6]
    # farthest point: the second view is the one opposite the first
    assert cov[1] == 12 * (N_R // 2) + N_A // 2


def _records(n: int = 6):
    rng = np.random.default_rng(0)
    recs = []
    for i in range(n):
        label = i % N_C
        cp, vp = stub_probs(label, wrong=(label + 1) % N_C)
        true_u = view_utility(cp, vp, label, {0}, N_A)
        umap = (true_u + 0.01 * rng.random(N_V)).reshape(N_R, N_A)   # a near-perfect utility model
        emap = rng.random((N_R, N_A))
        recs.append(ObjectRecord(f"o{i}", "c", label, "", emap.ravel(), emap, cp, vp, {0}, umap, true_u))
    return recs


def _expected(views: list[int]) -> tuple[float, float]:
    """Class and yaw right under the stub, from how many of the views sit on ring 2: the logprob
    vote compares the true class (0.9 on the ring, 0.1 off it) with the wrong one (0.05, 0.8),
    per-view normalizations cancelling; the yaw vote counts ring views against the others (ties
    to the smaller turn, 0)."""
    m = sum(v // N_A == GOOD_RING for v in views)
    k = len(views)
    true = m * np.log(0.9) + (k - m) * np.log(0.1)
    wrong = m * np.log(0.05) + (k - m) * np.log(0.8)
    return float(true > wrong), float(m >= k - m)


def test_the_curve_of_a_stub_classifier_equals_the_values_computed_here():
    recs = _records()
    mean_u = np.mean([r.utility for r in recs], axis=0)
    sel = paper_select("utility", 12, 1, "logprob")
    curve = selection_curve(recs, Rig(), [1, 3, 4, 6], sel, mean_utility=mean_u)
    for row in curve[:-1]:
        k = row["k"]
        assert row["utility_class"] == row["true_utility_class"] == row["fixed_class"] == 1.0   # all on ring 2
        assert row["utility_pose"] == row["true_utility_pose"] == 1.0
        cls, pose = _expected(coverage_views(Rig(), k))
        assert (row["coverage_class"], row["coverage_pose"]) == (cls, pose), k
    assert curve[-1]["k"] == 60 and curve[-1]["random_class"] == _expected(list(range(60)))[0]
    margins = curve_margins(curve, "utility")
    assert margins["1"]["class"] == pytest.approx(1.0 - curve[0]["random_class"])


@pytest.fixture(scope="module")
def fitted(trained_models, tmp_path_factory):
    """Cross-fitted utility labels of the tiny synthetic train split, and the models folder
    with a utility model trained on the ring-2 pattern."""
    from pipeline.learn.crossfit import _write_labels, train_utility, utility_labels
    from pipeline.learn.splits import object_ids
    from pipeline.data.shards import SplitReader

    base = trained_models
    out = tmp_path_factory.mktemp("utility")
    quiet = lambda *_: None  # noqa: E731
    cls_cfg = ClassifierConfig(epochs=1, input_size=32, batch=16, lr=1e-3)
    metrics = utility_labels(base / "shards/train", out / "labels", cls_cfg,
                             UtilityLabelConfig(folds=2, epochs=1, input_size=16), log=quiet)
    ids = object_ids(SplitReader(base / "shards/train"))
    pattern = np.zeros(N_V, np.float32)
    pattern[RING2] = 1.0
    _write_labels(out / "ring2.parquet", ids, {o: (0, 0, pattern, pattern, pattern, [0]) for o in ids}, 0.5)
    models = out / "models"
    shutil.copytree(base / "models", models)
    train_utility(base / "shards/train", out / "ring2.parquet", models / "utility",
                  UtilityModelConfig(epochs=2, batch=4, workers=0), log=quiet)
    return base, out, metrics, cls_cfg


def test_cross_fitted_labels_never_come_from_a_model_that_trained_on_the_object(fitted):
    """Each fold model's card names (by digest) the objects it trained on; recomputed here from
    the fold deal and the held-out objects, they never include an object it labelled."""
    import pyarrow.parquet as pq

    from pipeline.learn.models import load_model
    from pipeline.data.shards import SplitReader
    from pipeline.learn.splits import choose_objects, ids_digest, object_ids

    base, out, metrics, cls_cfg = fitted
    ids = object_ids(SplitReader(base / "shards/train"))
    _, val = choose_objects(ids, 1.0, cls_cfg.val_fraction, cls_cfg.seed)
    fold = dict(zip(ids, assign_folds(ids, 2, 0).tolist()))
    t = pq.read_table(out / "labels" / "labels.parquet").to_pydict()
    assert sorted(t["object_id"]) == sorted(ids) and metrics["objects"] == len(ids)
    folds = json.loads((out / "labels" / "folds.json").read_text())
    for k, f in enumerate(folds):
        labelled = {o for o, fk in zip(t["object_id"], t["fold"]) if fk == k}
        assert labelled == set(f["labelled"]) == {o for o in ids if fold[o] == k}
        trained = set(ids) - val - labelled
        _, card = load_model(out / "labels" / "folds" / str(k) / "model.pt")
        assert card["train_ids_sha256"] == f["trained_on_sha256"] == ids_digest(trained)
        assert not trained & labelled and card["train_objects"] == len(trained)
        assert card["input_size"] == 16               # utility_labels.input_size, not the classifier's 32
    u = np.array(t["utility"])
    assert u.shape == (len(ids), N_V) and (u >= 0).all() and (u <= 1).all()


def test_fold_classifiers_take_the_classifier_config_at_their_own_view_size():
    cls = ClassifierConfig(input_size=56, coarse_size=32, coarse_share=0.34, epochs=12, train_fraction=0.5, lr=0.003)
    same = UtilityLabelConfig(epochs=6).fold_config(cls)
    assert (same.input_size, same.coarse_size, same.coarse_share, same.epochs, same.train_fraction, same.lr) == \
        (56, 32, 0.34, 6, 1.0, 0.003)
    coarse = UtilityLabelConfig(epochs=6, input_size=32).fold_config(cls)   # every epoch at 32: no resizing left
    assert (coarse.input_size, coarse.coarse_size, coarse.coarse_share, coarse.coarse_epochs) == (32, 0, 0.0, 0)
    mid = UtilityLabelConfig(epochs=6, input_size=48).fold_config(cls)
    assert (mid.input_size, mid.coarse_size, mid.coarse_epochs) == (48, 32, 2)
    with pytest.raises(ValueError, match="input_size"):
        UtilityLabelConfig(input_size=-1)


def test_a_utility_model_fed_one_ring_selects_that_ring(fitted, tmp_path):
    from pipeline.learn.infer import NetworkPredictor
    from pipeline.geometry.meshio import load_mesh

    base, out, _, _ = fitted
    mesh = load_mesh(next((base / "root").rglob("*.off")))
    for strategy in ("utility", "fixed"):
        pred = NetworkPredictor(out / "models", selection=paper_select(strategy, 12, 1))
        r = pred.predict(*mesh)
        assert sorted(r.views_used) == RING2, strategy
        assert {"utility": "utility_map", "fixed": "mean_utility_map"}[strategy] in r.maps


def test_utility_strategies_need_a_utility_model(trained_models, tmp_path):
    from pipeline.core.errors import DatasetError
    from pipeline.learn.infer import NetworkPredictor

    shutil.copytree(trained_models / "models", tmp_path / "models", ignore=shutil.ignore_patterns("utility", "shape"))
    for s in ("utility", "fixed"):
        with pytest.raises(DatasetError, match="no utility model"):
            NetworkPredictor(tmp_path / "models", selection=paper_select(s))
    assert NetworkPredictor(tmp_path / "models", selection=paper_select("spread")).utility_model is None
    # the shape network's utility head stands in for a utility model
    shutil.copytree(trained_models / "models" / "shape", tmp_path / "models" / "shape")
    pred = NetworkPredictor(tmp_path / "models", selection=paper_select("utility"))
    grids = np.zeros((2, 56, 56, 56), bool)
    grids[:, 20:30, 20:36, 25:30] = True
    np.testing.assert_allclose(pred.utility_maps(grids).reshape(2, -1), pred.shape_outputs(grids)["utility"])
    assert pred.yaw_weight == pred.shape_card["yaw_weight"]
