"""Votes, yaw and view selection on hand-made predictions; predict and evaluate end to end with
predictors whose answers are known (tests/oracle.py)."""

import json

import numpy as np
import pytest

from pipeline.config import EvalConfig, SelectConfig
from pipeline.learn.end_to_end import mesh_variants
from pipeline.learn.evaluate import evaluate
from pipeline.learn.pose import symmetry_steps
from pipeline.geometry.depth import encode_depth_counts
from pipeline.learn.infer import vote_class
from pipeline.data.process import prepare_mesh
from pipeline.learn.pose import (angle_diff, azimuth_offsets, continuous_yaw, rotate_z, step_of, vote_yaw,
                           yaw_distribution, yaw_error)
from pipeline.learn.selection import random_views, spread_views, top_views, view_distance

from .oracle import ConstantPredictor, OraclePredictor, paper_select


def onehot(idx, n, p=0.9):
    m = np.full((len(idx), n), (1 - p) / (n - 1))
    m[np.arange(len(idx)), idx] = p
    return m


def test_class_vote_majority_and_tie_break_by_summed_confidence():
    probs = onehot([1, 1, 2], 3)
    assert vote_class(probs)[:1] == (1,) and vote_class(probs)[2] == 2
    tie = np.array([[0.1, 0.8, 0.1], [0.1, 0.1, 0.8], [0.05, 0.05, 0.9], [0.1, 0.85, 0.05]])
    label, conf, votes = vote_class(tie)  # 2 votes each: class 2 sums 1.85, class 1 sums 1.8
    assert (label, votes) == (2, 2) and np.isclose(conf, (0.1 + 0.8 + 0.9 + 0.05) / 4)


def test_azimuth_offsets_wrap_and_ignore_rings():
    # rendered from azimuth 1, recognized as canonical azimuth 11: turned by 2 steps (60 deg)
    assert azimuth_offsets([12 * 2 + 1], [12 * 2 + 11]).tolist() == [2]
    assert azimuth_offsets([0], [1]).tolist() == [11]
    assert azimuth_offsets([12 * 3 + 5], [12 * 1 + 5]).tolist() == [0]   # a wrong ring costs nothing


def test_yaw_vote_majority_then_confidence():
    views = [0, 13, 26, 39]  # (0,0) (1,1) (2,2) (3,3)
    # the object turned by 3 steps: canonical azimuth = rendered - 3; one view has the wrong ring
    pred = [9, 24 + 10, 24 + 11, 36 + 7]  # last one disagrees (offset 8)
    step, conf, votes = vote_yaw(views, onehot(pred, 60), 12)
    assert (step, votes) == (3, 3) and np.isclose(conf, 3 * 0.9 / 4)
    # a tie between offsets 3 and 5 is broken by the summed confidence of the voters
    probs = np.vstack([onehot([9], 60, 0.5), onehot([12 + 8], 60, 0.95)])
    assert vote_yaw([0, 13], probs, 12)[0] == 5


def test_yaw_distribution_shifts_each_view_by_its_azimuth():
    # a view from azimuth 4 recognized as azimuth 1 (any ring) says: turned by 3 steps
    p = np.zeros((2, 60))
    p[0, 12 * 3 + 1] = 1.0
    p[1, 12 * 0 + (7 - 3)] = 0.5      # a view from azimuth 7 recognized as azimuth 4, half sure...
    p[1, 12 * 4 + (7 - 4)] = 0.5      # ...and as azimuth 3 (turned by 4), other ring
    d = yaw_distribution([12 * 2 + 4, 7], p, 12)
    np.testing.assert_allclose(d, np.eye(12)[3] * 0.75 + np.eye(12)[4] * 0.25)


def test_continuous_yaw_reads_between_the_steps():
    assert continuous_yaw(np.eye(12)[4]) == pytest.approx(120.0)
    assert continuous_yaw(0.5 * np.eye(12)[1] + 0.5 * np.eye(12)[2]) == pytest.approx(45.0)
    assert continuous_yaw(0.5 * np.eye(12)[11] + 0.5 * np.eye(12)[0]) == pytest.approx(345.0)
    # the answer moves towards the heavier neighbour, never past half a step
    y = continuous_yaw(0.7 * np.eye(12)[2] + 0.3 * np.eye(12)[3])
    assert 60 < y < 75


def test_angles_and_symmetric_yaw_error():
    np.testing.assert_allclose(rotate_z(np.array([[1.0, 0, 0]]), 90), [[0, 1, 0]], atol=1e-12)
    np.testing.assert_allclose(rotate_z(np.array([[1.0, 0, 0]]), 360), [[1, 0, 0]], atol=1e-12)
    assert angle_diff(350, 10) == 20 and angle_diff(10, 190) == 180
    assert yaw_error(200, 15) == 175
    assert yaw_error(200, 15, {6}) == 5           # 180-degree symmetric: 15 and 195 are the same pose
    assert step_of(44.9) == 1 and step_of(346) == 0


def test_symmetry_steps_of_a_turned_copy():
    rng = np.random.default_rng(0)
    base = (rng.random((5, 12, 20, 20)) > 0.5).astype(np.uint8) * 200
    assert symmetry_steps(base.reshape(60, 20, 20), 5, 12) == {0}
    periodic = np.concatenate([base[:, :6], base[:, :6]], axis=1)  # the same every 6 steps (180 deg)
    assert symmetry_steps(periodic.reshape(60, 20, 20), 5, 12) == {0, 6}
    near = periodic.copy()
    near[:, 6:, :2] = 0           # the back differs in 10% of every view: not symmetric any more
    assert symmetry_steps(near.reshape(60, 20, 20), 5, 12) == {0}


def test_spread_views_keep_their_distance():
    rng = np.random.default_rng(3)
    for _ in range(50):
        emap = rng.random((5, 12))
        for k, d in ((4, 2), (6, 3), (12, 2)):
            v = spread_views(emap, k, d)
            assert len(v) == len(set(v)) == k
            assert v[0] == int(emap.argmax())
            assert all(view_distance(a, b) >= d for i, a in enumerate(v) for b in v[:i]) or k * (2 * d - 1) ** 2 > 60
        assert len(spread_views(emap, 60, 3)) == 60               # relaxed down to 0: every view
    assert view_distance(0, 11) == 1 and view_distance(0, 12 * 4 + 6) == 6
    assert top_views(np.arange(60.0), 3) == [59, 58, 57]
    assert random_views(60, 5, np.random.default_rng(0)) == random_views(60, 5, np.random.default_rng(0))
    with pytest.raises(ValueError, match="select.strategy must be one of"):
        SelectConfig("best")


# ---------------------------------------------------------------- with known answers
@pytest.fixture(scope="module")
def oracle(oracle_data):
    _, meshes, params = oracle_data
    return OraclePredictor(meshes, params, selection=paper_select())


@pytest.mark.parametrize("selection", [paper_select("peaks", 0), paper_select("spread", 6, 2)])
def test_oracle_predict_names_class_and_yaw_of_turned_meshes(oracle_data, oracle, selection):
    _, meshes, _ = oracle_data
    oracle.selection = selection
    for name, (v, f) in meshes.items():
        for deg in (0, 30, 120, 270):
            r = oracle.predict(rotate_z(v, deg), f)
            assert r.class_name == name, (name, deg)
            assert r.pose["vote_step"] == deg // 30 and r.pose["vote_deg"] == deg, (name, deg, r.pose)
            assert angle_diff(r.pose["yaw_deg"], deg) < 3, (name, deg, r.pose)
            assert r.pose["ring_agreement"] == 1.0
        err, vote_err = [], []
        for deg in (15, 45, 75, 195):   # half-way between two rig steps: the continuous yaw answers between them
            r = oracle.predict(rotate_z(v, deg), f)
            assert r.pose["vote_step"] in (deg // 30, deg // 30 + 1)
            err.append(angle_diff(r.pose["yaw_deg"], deg))
            vote_err.append(angle_diff(r.pose["vote_deg"], deg))
        assert max(err) < 12 and np.mean(err) < np.mean(vote_err) == 15, (name, err)
    oracle.selection = paper_select()


def test_predict_many_equals_predict(oracle_data, oracle):
    _, meshes, _ = oracle_data
    batch = [(rotate_z(v, 75), f) for v, f in meshes.values()]
    many = oracle.predict_many(batch)
    for (v, f), m in zip(batch, many):
        one = oracle.predict(v, f)
        assert one.depth is not None and m.depth is None
        assert one.to_json() == m.to_json()
    # extra views: rendered beside the chosen ones and voted over on their own
    extra = [[0, 17, 45], [3], [59, 1]]
    with_extra = oracle.predict_many(batch, extra_views=extra)
    for (v, f), m, x, w in zip(batch, many, extra, with_extra):
        e, w.extra = w.extra, None
        assert w.to_json() == m.to_json() and e.views_used == x
        norm, _, _ = prepare_mesh(v, f, oracle.spec)
        cp, _ = oracle.classify(encode_depth_counts(oracle.renderer(norm, f, views=x))[0])
        assert [p["class_prob"] for p in e.per_view] == [round(float(c.max()), 4) for c in cp]


def test_a_turn_by_zero_read_from_the_record_is_the_end_to_end_answer(oracle_data):
    """evaluate reads the untouched mesh's prediction from the record of its stored views: the
    same views, class, pose and random baseline as rendering it again, with and without a stop."""
    from pipeline.data.shards import SplitReader
    from pipeline.learn.end_to_end import record_prediction
    from pipeline.learn.records import object_records

    base, meshes, params = oracle_data
    extra = [5, 17, 40, 2, 33, 59, 8, 21, 44, 12, 30, 50]
    for sel in (paper_select("utility", 6, 2), paper_select("utility", 6, 2, stop_class=0.5, stop_yaw=0.3)):
        oracle = OraclePredictor(meshes, params, selection=sel)
        recs = object_records(SplitReader(base / "shards/test"), oracle, {}, log=lambda *_: None)
        assert len(recs) == len(meshes)
        for rec in recs:
            a = record_prediction(rec, oracle, extra)
            b = oracle.predict_many([meshes[rec.class_name]], extra_views=[extra])[0]
            assert a.views_used == b.views_used and a.views_planned == b.views_planned
            assert a.class_name == b.class_name == rec.class_name and a.pose == b.pose
            assert a.extra.views_used == b.extra.views_used == extra[:len(a.views_used)]
            assert a.extra.pose == b.extra.pose


def test_evaluate_with_a_perfect_predictor_gives_one_everywhere(oracle_data, oracle, tmp_path):
    base, _, _ = oracle_data
    cfg = EvalConfig(rotations=list(range(12)), continuous_turns=3, noise=[0.005], curve_k=[1, 3])
    m = evaluate(base / "shards/test", base / "manifest/test.json", base / "models", tmp_path, cfg,
                 predictor=oracle, log=lambda *_: None)
    assert m["objects"] == 3 and m["symmetric_objects"] == 0
    assert m["single_view"] == {"class_acc": 1.0, "view_acc": 1.0}
    for s in ("best", "all", "random_k", "true_top_k"):
        assert m["multi_view"][s]["class_acc"] == m["multi_view"][s]["pose_acc"] == 1.0, s
    assert m["rotated"]["class_acc"] == m["rotated"]["pose_acc"] == 1.0
    assert set(m["rotated"]["per_rotation_pose_acc"]) == {str(30 * s) for s in range(12)}
    c = m["continuous_yaw"]
    assert c["turns"] == 9 and c["class_acc"] == 1.0 and c["within_30"] == 1.0 and c["median_yaw_error_deg"] < 8
    assert c["median_yaw_error_deg"] < c["vote"]["median_yaw_error_deg"]   # reading between steps helps
    assert m["noise"] == {"0.005": 1.0}
    e2e = m["end_to_end_random_views"]   # as many random views of each turned / noisy mesh
    assert e2e["rotated"]["class_acc"] == e2e["rotated"]["pose_acc"] == 1.0 and e2e["noise"] == {"0.005": 1.0}
    assert e2e["continuous_yaw"]["turns"] == 9 and e2e["continuous_yaw"]["within_30"] == 1.0
    rows = (tmp_path / "selection_curve.csv").read_text().splitlines()
    assert rows[0].split(",")[:3] == ["k", "peaks_class", "peaks_pose"] and [r.split(",")[0] for r in rows[1:]] == ["1", "3", "60"]
    assert all(float(x) == 1.0 for r in rows[1:] for x in r.split(",")[1:])
    for name in ("metrics.json", "confusion.csv", "symmetric.csv", "noise.csv", "rotation.csv",
                 "selection_curve.png", "views_per_class.png", "confusion.png"):
        assert (tmp_path / name).stat().st_size > 0, name
    assert json.loads((tmp_path / "metrics.json").read_text()) == json.loads(json.dumps(m))


def test_evaluate_with_a_constant_predictor_gives_chance(oracle_data, tmp_path):
    base, meshes, params = oracle_data
    const = ConstantPredictor(list(meshes), params, selection=paper_select("peaks", 0))
    cfg = EvalConfig(rotations=list(range(12)), continuous_turns=4, noise=[], curve_k=[2])
    m = evaluate(base / "shards/test", base / "manifest/test.json", base / "models", tmp_path, cfg,
                 predictor=const, log=lambda *_: None)
    # class 0 is one object in three; viewpoint 0 is one view in 60
    assert m["single_view"] == {"class_acc": pytest.approx(1 / 3), "view_acc": pytest.approx(1 / 60)}
    assert m["multi_view"]["best"]["class_acc"] == pytest.approx(1 / 3)
    # a flat map has one peak, view 0: it always says "not turned", right for one turn in 12
    assert m["views_used"]["mean"] == 1 and m["rotated"]["pose_acc"] == pytest.approx(1 / 12)
    assert m["rotated"]["per_rotation_pose_acc"]["0"] == 1.0 and m["rotated"]["per_rotation_pose_acc"]["30"] == 0.0
    # continuous: the error of "0 degrees" against the seeded turns, computed here independently
    turns = [x for i in range(3) for kind, x in mesh_variants(i, cfg, 12) if kind == "yaw"]
    err = np.minimum(np.array(turns) % 360, 360 - np.array(turns) % 360)
    assert m["continuous_yaw"]["median_yaw_error_deg"] == pytest.approx(float(np.median(err)), abs=0.01)
    assert m["continuous_yaw"]["within_30"] == pytest.approx(float((err <= 30).mean()))



def test_predict_cli_gives_what_the_predictor_gives(trained_models, tmp_path):   # trained_models needs torch
    from typer.testing import CliRunner

    from pipeline.cli import app
    from pipeline.learn.infer import NetworkPredictor
    from pipeline.geometry.meshio import write_off
    from pipeline.data.synthetic import make_shape

    v, f = make_shape("chair", np.random.default_rng(42))
    write_off(tmp_path / "chair.off", rotate_z(v, 120), f)
    args = ["predict", str(tmp_path / "chair.off"), "--models", str(trained_models / "models"),
            "--params", str(tmp_path / "none.yaml"), "--png", str(tmp_path / "p.png"), "-o", str(tmp_path / "p.json")]
    r = CliRunner().invoke(app, args)
    assert r.exit_code == 0, r.output
    out = json.loads((tmp_path / "p.json").read_text())
    from pipeline.geometry.meshio import load_mesh

    from pipeline.geometry.peaks import find_peaks
    from pipeline.data.process import prepare_mesh

    pred = NetworkPredictor(trained_models / "models", selection=SelectConfig())   # what the CLI reads: the defaults
    mesh = load_mesh(tmp_path / "chair.off")
    direct = pred.predict(*mesh, source=str(tmp_path / "chair.off"))
    assert out == json.loads(json.dumps(direct.to_json()))
    assert "extra" not in out and "depth" not in out and out["class"] == direct.class_name
    umap = pred.utility_maps(prepare_mesh(*mesh, pred.spec)[1][None])[0]
    chosen = spread_views(umap, 12, 2)   # the default selection: utility, 2 steps apart, taken in order until sure
    assert 1 <= len(out["views_used"]) <= 12 and out["views_used"] == chosen[:len(out["views_used"])]
    assert np.allclose(out["utility_map"], umap, atol=1e-4)
    assert (tmp_path / "p.png").stat().st_size > 1000
    r = CliRunner().invoke(app, args[:-4] + ["--strategy", "peaks", "--views", "0", "-o", str(tmp_path / "s.json")])
    assert r.exit_code == 0, r.output
    peaks = json.loads((tmp_path / "s.json").read_text())
    assert peaks["views_used"] == [12 * r_ + a for r_, a in find_peaks(np.array(peaks["entropy_map"]))]
    bad = CliRunner().invoke(app, ["predict", str(tmp_path / "chair.off"), "--models", str(tmp_path)])
    assert bad.exit_code == 1 and "model file not found" in bad.output
    # many meshes in one call: a folder, the models loaded once, one JSON line per mesh, a bad one reported
    many = tmp_path / "many"
    many.mkdir()
    write_off(many / "a.off", rotate_z(v, 120), f)
    write_off(many / "b.off", v, f)
    (many / "c.off").write_text("OFF\n3 1 0\n0 0 0\n0 0 0\n0 0 0\n3 0 1 2\n")   # zero extent
    r = CliRunner().invoke(app, ["predict", str(many), "--models", str(trained_models / "models"),
                                 "--params", str(tmp_path / "none.yaml")])
    assert r.exit_code == 1
    lines = [json.loads(x) for x in r.stdout.splitlines() if x.startswith("{")]
    assert [x["source"] for x in lines] == [str(many / n) for n in ("a.off", "b.off", "c.off")]
    assert {k: lines[0][k] for k in ("class", "pose", "views_used")} == {k: out[k] for k in ("class", "pose", "views_used")}
    assert "error" in lines[2] and "zero" in lines[2]["error"]
    r = CliRunner().invoke(app, ["predict", str(many / "*.off"), "--models", str(trained_models / "models"),
                                 "--params", str(tmp_path / "none.yaml"), "-o", str(tmp_path / "all.json")])
    assert len(json.loads((tmp_path / "all.json").read_text())) == 3


def test_the_turned_and_noisy_meshes_in_worker_processes_give_the_same_answers(trained_models):
    """The batches of changed meshes in worker processes (each its own NetworkPredictor on one
    core) answer exactly as one process on one core; batches of 2 take the same views (their
    probabilities differ in the last digits on CPUs whose matrix products sum a batch of 2 in
    another order, and so may a tie between votes)."""
    import copy
    import os

    from pipeline.data.dataset import read_prepared
    from pipeline.data.shards import SplitReader
    from pipeline.learn.end_to_end import predict_variants
    from pipeline.learn.records import object_records
    from pipeline.learn.infer import NetworkPredictor

    sel = paper_select(k=4, stop_class=0.9, stop_yaw=0.5, yaw_fusion="sum", shape_class=1.0, shape_yaw=1.0,
                       half_turn_iou=0.9)
    pred = NetworkPredictor(trained_models / "models", selection=sel)
    here = copy.copy(pred)
    here.made_with = None                 # not to be made again elsewhere: this process, every core
    prepared = read_prepared(trained_models / "manifest/test.json")
    quiet = lambda *_: None  # noqa: E731
    recs = object_records(SplitReader(trained_models / "shards/test"), pred, prepared.sources(), log=quiet)
    cfg = EvalConfig(rotations=[0, 3, 6], continuous_turns=1, noise=[0.05])
    assert len(recs) >= 3 and (os.cpu_count() or 1) >= 2
    # one process on one core, as each worker computes: torch's CPU kernels may sum in another
    # order on more threads (on AVX2-only CPUs they do), which is not what this test is about
    import numba
    import torch

    from pipeline.learn import infer

    threads, numba_threads = torch.get_num_threads(), numba.get_num_threads()
    infer.single_core()
    try:
        one = predict_variants(recs, prepared.root, here, cfg, log=quiet, batch=1)
        again = predict_variants(recs, prepared.root, here, cfg, log=quiet, batch=2)
    finally:
        torch.set_num_threads(threads)
        numba.set_num_threads(numba_threads)
        infer._CORES = 0
    workers = predict_variants(recs, prepared.root, pred, cfg, log=quiet, batch=1)
    as_json = lambda vs: [[(k, x, r.to_json(), r.extra.to_json()) for k, x, r in v] for v in vs]  # noqa: E731
    assert len(workers) == len(one) == len(recs)
    assert as_json(workers) == as_json(one)
    # the noise and the random views are the objects' own (seeded by their index), not the batch's
    assert [[r.views_used for _, _, r in v] for v in again] == [[r.views_used for _, _, r in v] for v in one]
