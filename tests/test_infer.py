"""Votes and pose arithmetic on hand-made predictions; predict and evaluate end to end."""

import json

import numpy as np
import pytest

from pipeline.infer import pose_offsets, rotate_z, vote_class, vote_pose
from pipeline.evaluate import symmetry_steps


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


def test_pose_offsets_wrap_around_in_azimuth():
    # rendered from azimuth 1, recognized as canonical azimuth 11: turned by 2 steps (60 deg)
    assert pose_offsets([12 * 2 + 1], [12 * 2 + 11]) == [(0, 2)]
    assert pose_offsets([0], [12 * 0 + 1]) == [(0, 11)]
    assert pose_offsets([12 * 3 + 5], [12 * 2 + 5]) == [(1, 0)]


def test_pose_vote_majority_then_confidence():
    views = [0, 13, 26, 39]  # (0,0) (1,1) (2,2) (3,3)
    # the object turned by 3 steps: canonical azimuth = rendered - 3
    pred = [9, 12 + 10, 24 + 11, 36 + 7]  # last one disagrees (offset 8)
    (dr, da), conf, votes = vote_pose(views, onehot(pred, 60), 12)
    assert (dr, da, votes) == (0, 3, 3)
    # a tie between offsets 3 and 5 is broken by the summed confidence of the voters
    probs = np.vstack([onehot([9], 60, 0.5), onehot([12 + 8], 60, 0.95)])
    assert vote_pose([0, 13], probs, 12)[0] == (0, 5)


def test_rotate_z_turns_counter_clockwise():
    np.testing.assert_allclose(rotate_z(np.array([[1.0, 0, 0]]), 3), [[0, 1, 0]], atol=1e-12)
    np.testing.assert_allclose(rotate_z(np.array([[1.0, 0, 0]]), 12), [[1, 0, 0]], atol=1e-12)


def test_symmetry_steps_of_a_turned_copy():
    rng = np.random.default_rng(0)
    base = (rng.random((5, 12, 20, 20)) > 0.5).astype(np.uint8) * 200
    assert symmetry_steps(base.reshape(60, 20, 20), 5, 12) == {0}
    periodic = np.concatenate([base[:, :6], base[:, :6]], axis=1)  # the same every 6 steps (180 deg)
    assert symmetry_steps(periodic.reshape(60, 20, 20), 5, 12) == {0, 6}


torch = pytest.importorskip("torch", reason="the train extra is not installed")


def test_predict_end_to_end_on_a_generated_mesh(trained_models, tmp_path):
    from typer.testing import CliRunner

    from pipeline.cli import app
    from pipeline.meshio import write_off
    from pipeline.synthetic import make_shape

    v, f = make_shape("chair", np.random.default_rng(42))
    write_off(tmp_path / "chair.off", rotate_z(v, 4), f)
    r = CliRunner().invoke(app, ["predict", str(tmp_path / "chair.off"), "--models", str(trained_models / "models"),
                                 "--png", str(tmp_path / "p.png"), "-o", str(tmp_path / "p.json")])
    assert r.exit_code == 0, r.output
    out = json.loads((tmp_path / "p.json").read_text())
    assert out["class"] in ("chair", "monitor", "table") and 0 < out["confidence"] <= 1
    assert 0 <= out["pose"]["azimuth_steps"] < 12 and out["pose"]["azimuth_deg"] == 30 * out["pose"]["azimuth_steps"]
    assert len(out["views_used"]) == len(out["per_view"]) >= 1
    assert np.array(out["entropy_map"]).shape == (5, 12)
    from pipeline.peaks import find_peaks

    assert out["views_used"] == [12 * r_ + a for r_, a in find_peaks(np.array(out["entropy_map"]))]
    assert (tmp_path / "p.png").stat().st_size > 1000
    bad = CliRunner().invoke(app, ["predict", str(tmp_path / "chair.off"), "--models", str(tmp_path)])
    assert bad.exit_code == 1 and "model file not found" in bad.output


def test_evaluate_writes_every_figure(trained_models, tmp_path):
    from pipeline.evaluate import EvalConfig, evaluate

    m = evaluate(trained_models / "shards/test", trained_models / "manifest/test.json", trained_models / "models", tmp_path,
                 EvalConfig(rotations=[0, 3], noise=[0.02], max_objects=2), log=lambda *_: None)
    assert m["objects"] == 2
    for s in ("best", "all", "random_k", "true_top_k"):
        assert 0 <= m["multi_view"][s]["class_acc"] <= 1 and 0 <= m["multi_view"][s]["pose_acc"] <= 1
    assert set(m["rotated"]["per_rotation_pose_acc"]) == {"0", "90"} and set(m["noise"]) == {"0.02"}
    for name in ("metrics.json", "confusion.csv", "noise.csv", "train_fraction.csv", "rotation.csv",
                 "views_per_class.png", "confusion.png"):
        assert (tmp_path / name).stat().st_size > 0, name
