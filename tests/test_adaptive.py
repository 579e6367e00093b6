"""Adaptive views and the pose from whole distributions, with stub predictions whose answers
the tests compute by hand."""

from dataclasses import replace

import numpy as np
import pytest

from pipeline.config import SelectConfig
from pipeline.learn.adaptive import LOG_FLOOR, class_posterior, views_taken
from pipeline.learn.infer import Predictor, pose_step
from pipeline.learn.pose import fused_yaw, yaw_likelihoods

from .oracle import OraclePredictor, paper_select

N_C, N_V, N_A = 4, 60, 12


def onehot(idx, n, p=0.9):
    m = np.full((len(idx), n), (1 - p) / (n - 1))
    m[np.arange(len(idx)), idx] = p
    return m


def test_class_posterior_is_the_normalized_product_of_the_views():
    probs = np.array([[0.6, 0.2, 0.1, 0.1], [0.5, 0.3, 0.1, 0.1], [0.0, 0.5, 0.25, 0.25]])
    by_hand = np.array([0.6 * 0.5 * LOG_FLOOR, 0.2 * 0.3 * 0.5, 0.1 * 0.1 * 0.25, 0.1 * 0.1 * 0.25])
    np.testing.assert_allclose(class_posterior(probs), by_hand / by_hand.sum(), rtol=1e-9)


def test_fused_yaw_of_stub_distributions_by_hand():
    # view at azimuth 2 (ring 1) says "canonical azimuth 0" with 0.6 (ring 1), azimuth 11 with 0.4 (ring 3):
    # turns 2 and 3; the view at azimuth 5 says azimuth 3 with 0.7 (turn 2) and azimuth 1 with 0.3 (turn 4)
    p = np.zeros((2, N_V))
    p[0, 12 + 0], p[0, 36 + 11] = 0.6, 0.4
    p[1, 3], p[1, 24 + 1] = 0.7, 0.3
    views = [12 + 2, 5]
    lik = np.zeros((2, N_A))
    lik[0, 2], lik[0, 3] = 0.6, 0.4
    lik[1, 2], lik[1, 4] = 0.7, 0.3
    np.testing.assert_allclose(yaw_likelihoods(views, p, N_A), lik)
    np.testing.assert_allclose(fused_yaw(views, p, N_A, "sum"), lik.sum(0) / 2)
    prod = np.maximum(lik[0], 1e-6) * np.maximum(lik[1], 1e-6)
    np.testing.assert_allclose(fused_yaw(views, p, N_A, "product"), prod / prod.sum(), rtol=1e-9)
    assert pose_step(views, p, N_A, "product") == 2 and pose_step(views, p, N_A, "sum") == 2
    # where the hard vote and the distributions disagree: two views vote turn 1 at 0.4 each,
    # but each gives turn 5 0.35, and the third view is sure of turn 5
    q = np.zeros((3, N_V))
    for i in range(2):
        q[i, (0 - 1) % 12], q[i, 12 + (0 - 5) % 12], q[i, 24 + 7] = 0.4, 0.35, 0.25
    q[2, 12 * 2 + (3 - 5) % 12], q[2, 0 + 3] = 0.3, 0.7    # azimuth 3: turn 5 (0.3) or turn 0 (0.7)
    views = [0, 0, 3]
    assert pose_step(views, q, N_A, "vote") in (1, 0)
    assert pose_step(views, q, N_A, "sum") == 5         # 0.35 + 0.35 + 0.3 beats 0.4 + 0.4 and 0.7
    with pytest.raises(ValueError, match="unknown yaw fusion"):
        fused_yaw(views, q, N_A, "mean")


def test_a_classifier_certain_on_every_view_stops_after_one():
    sel = paper_select(stop_class=0.9, stop_yaw=0.8)
    views = [12 * 2 + a for a in range(0, 12, 2)]
    cp = onehot([1] * 6, N_C, 0.99)
    vp = onehot(views, N_V, 0.99)               # the right viewpoint, sure: turn 0
    m, states = views_taken(views, cp, vp, sel, N_A)
    assert m == 1 and states[0].stop and np.isclose(states[0].class_conf, 0.99)


def test_an_uncertain_classifier_takes_exactly_the_views_the_rule_implies():
    """Class evidence of 0.4 against 0.2 per view: the posterior of class 1 after m views is
    2^m / (2^m + 3); it reaches 0.9 first at m = 5 (32/35 = 0.914; 16/19 = 0.842 at m = 4).
    The yaw is sure from the first view, so the class alone decides."""
    sel = paper_select(stop_class=0.9, stop_yaw=0.5)
    views = list(range(12))
    cp = np.tile([0.2, 0.4, 0.2, 0.2], (12, 1))
    vp = onehot(views, N_V, 0.95)
    m, states = views_taken(views, cp, vp, sel, N_A)
    assert m == 5 and [round(s.class_conf, 4) for s in states] == [round(2 ** j / (2 ** j + 3), 4)
                                                                   for j in range(1, 6)]
    # the yaw then holds it back: views that spread their yaw evenly over two turns (a
    # symmetric object) never give a yaw posterior above 0.5 under the sum
    half = np.zeros((12, N_V))
    half[np.arange(12), views] = 0.5
    half[np.arange(12), [(v + 6) % 12 for v in views]] = 0.5
    m, _ = views_taken(views, cp, half, replace(sel, stop_yaw=0.6), N_A)
    assert m == 12
    assert views_taken(views, cp, vp, paper_select(), N_A)[0] == 12   # stop_class 0: all k views


class _Stub(Predictor):
    """Class 1 and the right viewpoint; unsure of the class (0.55) before the ``sure_at``-th view
    of the plan, sure (0.99) from it; counts the views it renders and classifies."""

    def __init__(self, data_params, sure_at, **kw):
        super().__init__(["a", "b"], data_params, **kw)
        self.sure_at, self.rendered, self.classified = sure_at, [], 0
        real = self.renderer

        def spy(v, f, views=None):
            self.rendered += list(views)
            return real(v, f, views=views)

        self.renderer = spy

    def utility_maps(self, voxels):
        return np.tile(np.arange(N_V, 0, -1, dtype=float).reshape(5, 12), (len(voxels), 1, 1))

    entropy_maps = utility_maps

    def classify(self, depth_u8):
        """Row i of the call is the planned view at position ``classified + i`` (one mesh per stub)."""
        n = len(depth_u8)
        pos = np.arange(self.classified, self.classified + n)
        self.classified += n
        p = np.where(pos >= self.sure_at - 1, 0.99, 0.55)
        planned = self.best_views(self.utility_maps(np.zeros((1, 1, 1, 1)))[0])
        return np.stack([1 - p, p], 1), onehot([planned[i] for i in pos], N_V, 0.99)


def test_predict_renders_only_the_views_it_takes(modelnet10):
    from pipeline.config import DataSpec
    from pipeline.geometry.meshio import load_mesh
    from pipeline.geometry.rig import Rig

    mesh = load_mesh(modelnet10 / "chair" / "test" / "chair_0890.off")
    params = DataSpec(rig=Rig(image_size=32)).params()
    sel = paper_select(strategy="utility", k=8, stop_class=0.95, stop_yaw=0.9)
    stub = _Stub(params, sure_at=3, selection=sel)
    r = stub.predict(*mesh)
    planned = stub.best_views(stub.utility_maps(np.zeros((1, 1, 1, 1)))[0])
    assert r.views_planned == planned and r.views_used == planned[:3]
    assert stub.rendered == planned[:3] and stub.classified == 3        # one at a time, three views
    assert [v["view"] for v in r.per_view] == planned[:3] and r.per_view[-1]["class_posterior"] >= 0.95
    assert r.class_name == "b" and r.pose["step"] == 0 and r.depth.shape == (3, 32, 32)
    j = r.to_json()
    assert j["views_used"] == planned[:3] and "yaw_posterior" in j["per_view"][0]
    # the same answer as rendering all k at once and applying the rule afterwards
    batch = _Stub(params, sure_at=3, selection=sel).predict_many([mesh])[0]
    assert batch.views_used == r.views_used and batch.pose == r.pose and batch.class_name == r.class_name
    fixed = _Stub(params, sure_at=3, selection=replace(sel, stop_class=0.0))
    assert len(fixed.predict(*mesh).views_used) == 8 and len(fixed.rendered) == 8


def test_predict_many_renders_in_rounds_and_the_baseline_only_what_it_lacks(modelnet10):
    """Rounds of 1, 1, 1, 2, ... views: sure from the 4th view, the batch path renders 5 and
    takes 4; the baseline's 4 extra views cost only the 3 not rendered yet."""
    from pipeline.config import DataSpec
    from pipeline.geometry.meshio import load_mesh
    from pipeline.geometry.rig import Rig
    from pipeline.learn.infer import ROUNDS

    assert ROUNDS[:4] == (1, 1, 1, 2)
    mesh = load_mesh(modelnet10 / "chair" / "test" / "chair_0890.off")
    params = DataSpec(rig=Rig(image_size=32)).params()
    sel = paper_select(strategy="utility", k=8, stop_class=0.95, stop_yaw=0.9)
    stub = _Stub(params, sure_at=4, selection=sel)
    planned = stub.best_views(stub.utility_maps(np.zeros((1, 1, 1, 1)))[0])
    extra = [planned[0], 59, 58, 57, 56]
    assert not set(extra[1:]) & set(planned[:5])
    r = stub.predict_many([mesh], extra_views=[extra])[0]
    assert r.views_used == planned[:4] and r.views_planned == planned
    assert stub.rendered == planned[:5] + [59, 58, 57]
    assert r.extra.views_used == extra[:4]
    one = _Stub(params, sure_at=4, selection=sel).predict(*mesh)   # one at a time: the same answer
    assert one.views_used == r.views_used and one.pose == r.pose and one.per_view == r.per_view


def test_the_oracle_stops_early_and_stays_right(oracle_data):
    """A predictor whose every canonical view is recognized stops after one view per object
    at thresholds its first view already meets, with the class and pose it has over 12."""
    _, meshes, params = oracle_data
    sel = paper_select(strategy="utility", k=12, stop_class=0.5, stop_yaw=0.3, yaw_fusion="sum")
    oracle = OraclePredictor(meshes, params, selection=sel)
    fixed = OraclePredictor(meshes, params, selection=replace(sel, stop_class=0.0))
    for name, (v, f) in meshes.items():
        a, b = oracle.predict(v, f), fixed.predict(v, f)
        assert len(a.views_used) < len(b.views_used) == 12
        assert a.class_name == b.class_name == name and a.pose["step"] == b.pose["step"] == 0


def test_select_settings_are_checked():
    with pytest.raises(ValueError, match="yaw_fusion"):
        SelectConfig(yaw_fusion="median")
    with pytest.raises(ValueError, match="stop_class"):
        SelectConfig(stop_class=1.5)


def test_evaluate_reports_adaptive_views_and_the_fusions(oracle_data, tmp_path):
    """The oracle recognizes every canonical view: adaptive views keep class and pose at 1
    with fewer views than k; the turned meshes go the same way, beside as many random views."""
    from pipeline.config import EvalConfig
    from pipeline.learn.evaluate import evaluate

    base, meshes, params = oracle_data
    sel = paper_select(strategy="utility", k=6, stop_class=0.5, stop_yaw=0.3, yaw_fusion="product")
    oracle = OraclePredictor(meshes, params, selection=sel)
    cfg = EvalConfig(rotations=[0, 3], continuous_turns=1, noise=[], curve_k=[1])
    m = evaluate(base / "shards/test", base / "manifest/test.json", base / "models", tmp_path, cfg,
                 predictor=oracle, log=lambda *_: None)
    a = m["multi_view"]["adaptive"]
    assert a["class_acc"] == a["pose_acc"] == 1.0 and 1 <= a["mean_views"] < 6 and a["stop_class"] == 0.5
    assert set(a["per_class"]) == set(meshes) and all(c["class_acc"] == 1.0 for c in a["per_class"].values())
    assert m["rotated"]["pose_acc"] == 1.0 and m["rotated"]["mean_views"] < 6
    assert m["end_to_end_random_views"]["rotated"]["mean_views"] == m["rotated"]["mean_views"]   # as many
    assert set(m["pose_fusions"]) == {"vote", "sum", "product"} and m["pose_fusions"]["product"]["all"] == 1.0
    assert all(v["objects"] == 1 for v in m["pose_per_class"].values())
    rows = (tmp_path / "adaptive_sweep.csv").read_text().splitlines()
    assert rows[0] == "stop_class,stop_yaw,class_acc,pose_acc,mean_views" and len(rows) == 1 + 7 * 7
    assert (tmp_path / "adaptive.png").stat().st_size > 0
