"""The shape network: its turned training copies and targets against independent
computations, its prior in the views' posteriors by hand, a sure stub shape network in the
adaptive rule, and the trained network through the stage, the predictor and evaluate."""

import json
from dataclasses import replace

import numpy as np
import pytest

from pipeline.config import DataSpec, Rig
from pipeline.data.process import prepare_mesh
from pipeline.learn.turns import TurnCache, pack_grids, turned_grids, unpack_grids
from pipeline.geometry.depth import encode_depth_counts
from pipeline.geometry.entropy import entropy_from_counts
from pipeline.geometry.normalize import normalize
from pipeline.geometry.render import make_renderer
from pipeline.learn.adaptive import LOG_FLOOR, ShapePrior, class_posterior, views_taken, yaw_posterior
from pipeline.learn.pose import YAW_FLOOR, fused_yaw, rotate_z
from pipeline.learn.shape import turned_targets

from .oracle import OraclePredictor, paper_select


def disc_and_block(n=72, post=True):
    """A flat disc of radius 0.5 (its bounding box, so the cube normalization, the same at every
    turn) with a block standing on it off the centre, towards +x: an asymmetric object whose
    turned copies are exact turns of one another; a post beside it breaks the mirror symmetry."""
    import trimesh

    disc = trimesh.creation.cylinder(radius=0.5, height=0.04, sections=n)
    block = trimesh.creation.box(extents=(0.16, 0.1, 0.3))
    block.apply_translation((0.3, 0.0, 0.17))
    extra = trimesh.creation.box(extents=(0.06, 0.06, 0.5))   # no mirror symmetry either
    extra.apply_translation((-0.1, 0.3, 0.27))
    m = trimesh.util.concatenate([disc, block] + ([extra] if post else []))
    return np.asarray(m.vertices), np.asarray(m.faces)


def centroid_angle(grid: np.ndarray) -> float:
    """Degrees, counter-clockwise from +x seen from above, of the centroid of the occupied voxels
    above the disc (grid index i along x, j along y, k along z; about the grid's centre)."""
    i, j, k = np.nonzero(grid)
    i, j = i[k > k.min() + 3], j[k > k.min() + 3]
    c = (grid.shape[0] - 1) / 2
    return float(np.degrees(np.arctan2(j.mean() - c, i.mean() - c)) % 360)


def test_turned_grids_are_the_mesh_turned_counter_clockwise_by_each_step():
    v, f = disc_and_block(post=False)   # one block: its centroid turns with it
    v, _ = normalize(v, f, "cube")
    spec = DataSpec()
    grids = turned_grids(v, f, spec)
    assert grids.shape == (12, 56, 56, 56) and grids.dtype == bool
    np.testing.assert_array_equal(grids[0], prepare_mesh(v, f, spec)[1])
    for s in range(12):   # the block's voxels move round the centre by 30 degrees a step, counter-clockwise
        d = (centroid_angle(grids[s]) - centroid_angle(grids[0]) - 30 * s + 180) % 360 - 180
        assert abs(d) < 4, (s, centroid_angle(grids[s]))
    # a quarter turn counter-clockwise: x -> y, y -> -x, exactly, in index terms
    np.testing.assert_array_equal(grids[3], np.rot90(grids[0], 1, axes=(0, 1)))
    np.testing.assert_array_equal(unpack_grids(pack_grids(grids), 56), grids)


def test_turned_grids_are_what_predict_voxelizes_for_real_meshes_turned(modelnet10):
    """Turns past a quarter are grids turned on the grid: the same voxels as the turned mesh
    voxelized, on real ModelNet10 meshes."""
    from pipeline.geometry.meshio import load_mesh

    from .conftest import sample_files

    spec = DataSpec()
    for path in sample_files(every=25):
        v, f = load_mesh(path)
        v, _ = normalize(v, f, "cube")
        grids = turned_grids(v, f, spec)
        for s in (1, 4, 6, 11):
            direct = prepare_mesh(rotate_z(v, 30 * s), f, spec)[1]
            iou = (grids[s] & direct).sum() / (grids[s] | direct).sum()
            assert iou > 0.999, (path.name, s, iou)


def test_turned_map_targets_are_the_entropies_of_the_turned_meshes():
    """The target of turn s is the canonical map shifted by s azimuth steps: checked against
    the entropies of the views rendered of the mesh turned by s steps (a quarter turn and a half turn,
    where the cube normalization is exact)."""
    v, f = disc_and_block()
    v, _ = normalize(v, f, "cube")
    rig = Rig(image_size=64)
    render = make_renderer("raster", rig)

    def entropies(verts):
        return entropy_from_counts(encode_depth_counts(render(verts, f))[1])

    canon = entropies(v)
    for s in (3, 6, 9):
        turned = entropies(normalize(rotate_z(v, 30 * s), f, "cube")[0])
        target = turned_targets(canon[None], np.array([s]), 12)[0]
        np.testing.assert_allclose(target, turned, atol=0.02)
        right = np.abs(target - turned).mean()
        # the other way round, or one step off, is several times further from it
        for wrong in {-s % 12, s + 1, s - 1} - {s}:
            assert np.abs(turned_targets(canon[None], np.array([wrong]), 12)[0] - turned).mean() > 3 * right + 0.005


def test_turn_cache_keeps_each_mesh_once_and_redoes_a_damaged_file(tmp_path):
    spec = DataSpec()
    cache = TurnCache(tmp_path, spec)
    packed = pack_grids(np.zeros((12, 56, 56, 56), bool))
    cache.put("ab" * 32, packed)
    np.testing.assert_array_equal(cache.get("ab" * 32), packed)
    cache.path("ab" * 32).write_bytes(b"damaged")
    assert cache.get("ab" * 32) is None
    other = TurnCache(tmp_path, replace(spec, rig=Rig(n_azimuths=6)))
    assert other.dir != cache.dir   # another number of turns: other files


def test_fused_posteriors_by_hand():
    views_c = np.array([[0.6, 0.3, 0.1], [0.5, 0.4, 0.1]])
    prior = ShapePrior(np.array([0.1, 0.8, 0.1]), np.full(12, 1 / 12), class_weight=2.0, yaw_weight=0.5)
    by_hand = np.array([0.6 * 0.5 * 0.1 ** 2, 0.3 * 0.4 * 0.8 ** 2, 0.1 * 0.1 * 0.1 ** 2])
    np.testing.assert_allclose(class_posterior(views_c, prior), by_hand / by_hand.sum(), rtol=1e-9)
    assert class_posterior(views_c, prior).argmax() == 1 and class_posterior(views_c).argmax() == 0
    # a class the shape rules out is floored, not vetoed
    zero = ShapePrior(np.array([0.0, 0.5, 0.5]), np.full(12, 1 / 12))
    assert class_posterior(views_c, zero)[0] == pytest.approx(
        0.3 * LOG_FLOOR / (0.3 * LOG_FLOOR + 0.12 * 0.5 + 0.01 * 0.5))
    # yaw: the views' summed distribution times the shape's yaw softmax to the power w
    vp = np.zeros((2, 60))
    vp[0, 0], vp[0, 1] = 0.7, 0.3     # view 2 (azimuth 2) says canonical azimuth 0 or 1: turns 2, 1
    vp[1, 14], vp[1, 13] = 0.5, 0.5   # view 16 (azimuth 4) says azimuth 2 or 1: turns 2, 3
    d = np.zeros(12)
    d[2], d[1], d[3] = 0.7 + 0.5, 0.3, 0.5
    d /= 2
    np.testing.assert_allclose(fused_yaw([2, 16], vp, 12, "sum"), d, atol=1e-12)
    q = np.full(12, 0.7 / 11)
    q[3] = 0.3
    weak = ShapePrior(np.ones(3) / 3, q, 1.0, 0.5)
    # sum: the shape counted as w more views of the n = 2: (2 d + w q) / (2 + w)
    post = yaw_posterior([2, 16], vp, 12, "sum", weak)
    np.testing.assert_allclose(post, (2 * d + 0.5 * q) / 2.5, rtol=1e-9)
    assert post.argmax() == 2   # the views outweigh a weak prior ...
    strong = yaw_posterior([2, 16], vp, 12, "sum", replace(weak, yaw_weight=8.0))
    assert strong.argmax() == 3   # ... not a strong one
    # product: the views' product times the shape's softmax to the power w
    lik = np.zeros((2, 12))
    lik[0, 2], lik[0, 1] = 0.7, 0.3
    lik[1, 2], lik[1, 3] = 0.5, 0.5
    prod = np.maximum(lik, YAW_FLOOR).prod(0)
    prod /= prod.sum()
    expect = np.maximum(prod, YAW_FLOOR) * q ** 0.5
    np.testing.assert_allclose(yaw_posterior([2, 16], vp, 12, "product", weak), expect / expect.sum(), rtol=1e-6)


def test_a_sure_shape_network_makes_the_rule_take_exactly_one_view():
    sel = paper_select(stop_class=0.95, stop_yaw=0.7, yaw_fusion="sum")
    views = [0, 14, 27, 40]
    # every view says class 0 at 0.6 and its own azimuth at 0.6: not enough alone ...
    cp = np.tile([0.6, 0.2, 0.2], (4, 1))
    vp = np.full((4, 60), 0.4 / 59)
    vp[np.arange(4), views] = 0.6
    m, states = views_taken(views, cp, vp, sel, 12)
    assert m > 1
    # ... but with a sure shape network that agrees, one view is enough
    sure = ShapePrior(np.array([0.98, 0.01, 0.01]), np.eye(12)[0] * 0.97 + 0.03 / 12, 1.0, 1.0)
    m, states = views_taken(views, cp, vp, sel, 12, prior=sure)
    assert m == 1 and states[0].stop and states[0].class_conf >= 0.95 and states[0].yaw_conf >= 0.7
    # a sure shape network and a sure view that disagree do not stop the rule there
    wrong = ShapePrior(np.array([0.01, 0.98, 0.01]), np.eye(12)[0] * 0.97 + 0.03 / 12, 1.0, 1.0)
    sure_views = np.tile([0.9, 0.05, 0.05], (4, 1))
    m, states = views_taken(views, sure_views, vp, sel, 12, prior=wrong)
    assert m > 1 and states[0].class_conf < 0.95


class ShapeOracle(OraclePredictor):
    """The oracle with a shape network that knows each canonical object's grid at every turn:
    class and yaw of the nearest of them (sure), as a trained shape network should say."""

    def __init__(self, meshes, data_params, **kw):
        super().__init__(meshes, data_params, **kw)
        self.turned = np.stack([turned_grids(prepare_mesh(v, f, self.spec)[0], f, self.spec)
                                for v, f in meshes.values()])   # (C, 12, G, G, G)

    def shape_outputs(self, voxels):
        out = {"class": [], "yaw": []}
        for g in np.asarray(voxels, bool):
            iou = (g & self.turned).sum((2, 3, 4)) / np.maximum((g | self.turned).sum((2, 3, 4)), 1)
            c, s = np.unravel_index(iou.argmax(), iou.shape)
            out["class"].append(np.eye(len(self.classes))[c] * 0.9 + 0.1 / len(self.classes))
            out["yaw"].append(np.eye(12)[s] * 0.9 + 0.1 / 12)
        return {k: np.array(v) for k, v in out.items()}


def test_the_shape_prior_agrees_with_the_views_on_meshes_turned_by_known_angles(oracle_data):
    """The shape's yaw and the views' yaw read one turn convention: on meshes turned by known
    steps the prior, the views and the fused answer all give that step, and the rule stops at
    one view; a prior read the other way round would disagree with the views."""
    _, meshes, params = oracle_data
    sel = paper_select(strategy="coverage", k=6, stop_class=0.95, stop_yaw=0.7, yaw_fusion="sum",
                       shape_class=1.0, shape_yaw=1.0)
    pred = ShapeOracle(meshes, params, selection=sel)
    plain = OraclePredictor(meshes, params, selection=replace(sel, shape_class=0.0, shape_yaw=0.0))
    v, f = meshes["chair"]
    for s in (1, 4, 7):
        turned = rotate_z(v, 30 * s)
        r = pred.predict(turned, f)
        assert r.class_name == "chair" and r.shape["class"] == "chair"
        assert r.shape["yaw_step"] == s and r.pose["step"] == s and r.pose["vote_step"] == s
        assert len(r.views_used) <= len(plain.predict(turned, f).views_used)
    assert len(pred.predict(rotate_z(v, 30), f).views_used) == 1


@pytest.fixture(scope="module")
def shape_model(trained_models):
    return trained_models / "models" / "shape"


def test_the_shape_stage_writes_its_model_and_figures(shape_model, trained_models):
    from pipeline.learn.models import ShapeNet, load_model

    card = json.loads((shape_model / "card.json").read_text())
    m = card["metrics"]
    for key in ("val_class_acc", "val_yaw_acc", "test_class_acc", "test_yaw_acc"):
        assert 0 <= m[key] <= 1, key
    for key in ("val_utility_rank_corr", "val_entropy_rank_corr", "test_entropy_rank_corr"):
        assert -1 <= m[key] <= 1, key
    assert card["heads"] == ["entropy", "utility", "class", "yaw"] and card["n_azimuths"] == 12
    model, _ = load_model(shape_model / "model.pt")
    assert isinstance(model, ShapeNet)
    # the test figures are the saved model's on the test split's own grids (turn 0)
    from pipeline.data.shards import SplitReader
    from pipeline.learn.shape import shape_outputs

    cols = ["object_id", "label", "voxels", "entropy"]
    objs = list(SplitReader(trained_models / "shards/test").objects(columns=cols))
    out = shape_outputs(model, np.stack([o["voxels"] for o in objs]), card["params"]["precision"])
    labels = np.array([o["label"] for o in objs])
    assert m["test_class_acc"] == pytest.approx(float((out["class"].argmax(1) == labels).mean()))
    assert m["test_yaw_acc"] == pytest.approx(float((out["yaw"].argmax(1) == 0).mean()))
    assert m["test_entropy_mae"] == pytest.approx(
        float(np.abs(out["entropy"] - np.stack([o["entropy"] for o in objs])).mean()), rel=1e-4)
    # every training object's turned grids are cached, one file per mesh
    files = list((trained_models / "turns").rglob("*.npz"))
    assert len(files) == card["train_objects"] + card["val_objects"]


def test_network_predictor_reads_the_shape_network_and_evaluate_reports_it(trained_models, tmp_path):
    from pipeline.config import EvalConfig
    from pipeline.learn.evaluate import evaluate
    from pipeline.learn.infer import NetworkPredictor

    sel = paper_select(k=4, stop_class=0.9, stop_yaw=0.5, yaw_fusion="sum", shape_class=1.0, shape_yaw=1.0)
    pred = NetworkPredictor(trained_models / "models", selection=sel)
    import trimesh

    m = trimesh.creation.box(extents=(1.0, 0.5, 0.3))
    r = pred.predict(np.asarray(m.vertices), np.asarray(m.faces))
    assert r.shape["class"] in pred.classes and 0 <= r.shape["yaw_step"] < 12
    out = pred.shape_outputs(prepare_mesh(np.asarray(m.vertices), np.asarray(m.faces), pred.spec)[1][None])
    np.testing.assert_allclose(out["class"].sum(1), 1, atol=1e-6)
    # the answer is the argmax of the posterior that starts from the shape's
    prior = ShapePrior(out["class"][0], out["yaw"][0], 1.0, 1.0)
    cp, vp = pred.classify(r.depth)
    assert r.label == int(class_posterior(cp, prior).argmax())
    cfg = EvalConfig(rotations=[0, 3], continuous_turns=0, noise=[], curve_k=[1, 2], max_objects=3)
    metrics = evaluate(trained_models / "shards/test", trained_models / "manifest/test.json", trained_models / "models",
                       tmp_path / "eval", cfg, selection=sel, log=lambda *_: None)
    sh = metrics["shape"]
    for t in ("shape", "views_all", "fused_all", "views_chosen", "fused_chosen", "views_adaptive", "fused_adaptive"):
        assert 0 <= sh[t]["class_acc"] <= 1 and 0 <= sh[t]["pose_acc"] <= 1, t
    assert set(sh["maps"]) == {"entropy", "utility"}
    rows = (tmp_path / "eval" / "shape_confusion.csv").read_text().splitlines()
    assert len(rows) == 1 + metrics["objects"]
    # a shape prior with no shape network is a clear error
    import shutil

    from pipeline.core.errors import DatasetError

    shutil.copytree(trained_models / "models", tmp_path / "models", ignore=shutil.ignore_patterns("shape"))
    with pytest.raises(DatasetError, match="train_shape"):
        NetworkPredictor(tmp_path / "models", selection=sel)


def test_a_grid_symmetric_under_a_half_turn_leaves_that_tie_unsplit():
    from pipeline.learn.pose import half_turn_iou

    import trimesh

    box = trimesh.creation.box(extents=(1.0, 0.5, 0.3))
    spec = DataSpec()
    assert half_turn_iou(prepare_mesh(np.asarray(box.vertices), np.asarray(box.faces), spec)[1]) == 1.0
    v, f = disc_and_block()
    assert half_turn_iou(prepare_mesh(v, f, spec)[1]) < 0.9
    # views split between a turn and its half turn: the yaw never reaches 0.7 ...
    sel = paper_select(stop_class=0.9, stop_yaw=0.7, yaw_fusion="sum", shape_class=1.0, shape_yaw=1.0,
                       half_turn_iou=0.9)
    views = [0, 14, 27]
    cp = np.tile([0.98, 0.01, 0.01], (3, 1))
    vp = np.full((3, 60), 0.0)
    for j, v_ in enumerate(views):       # each view: its own azimuth (turn 0) or the opposite one (turn 6)
        vp[j, v_] = vp[j, (v_ // 12) * 12 + (v_ % 12 + 6) % 12] = 0.5
    flat = np.full(12, 0.1 / 10)         # the shape network split the same way
    flat[0] = flat[6] = 0.45
    from pipeline.learn.adaptive import shape_prior

    split = shape_prior(sel, [0.9, 0.05, 0.05], flat, half_iou=0.5)
    assert split.ties == () and views_taken(views, cp, vp, sel, 12, prior=split)[0] == 3
    # ... but a grid that matches its half turn leaves the tie unsplit: one view
    tied = shape_prior(sel, [0.9, 0.05, 0.05], flat, half_iou=0.95)
    assert tied.ties == (6,)
    m, states = views_taken(views, cp, vp, sel, 12, prior=tied)
    assert m == 1 and states[0].yaw_conf == pytest.approx(0.95, abs=1e-4)
    assert shape_prior(replace(sel, half_turn_iou=0.0), [0.9, 0.05, 0.05], flat, half_iou=1.0).ties == ()


def test_predict_cli_with_and_without_the_shape_prior(trained_models, tmp_path):
    import trimesh
    from typer.testing import CliRunner

    from pipeline.cli import app

    m = trimesh.creation.box(extents=(1.0, 0.5, 0.3))
    m.export(tmp_path / "box.off")
    base = ["predict", str(tmp_path / "box.off"), "--models", str(trained_models / "models")]
    with_shape = CliRunner().invoke(app, base + ["-o", str(tmp_path / "a.json")])
    assert with_shape.exit_code == 0, with_shape.output
    out = json.loads((tmp_path / "a.json").read_text())
    assert out["shape"]["class"] in ("chair", "monitor", "table") and out["shape"]["class_weight"] > 0
    alone = CliRunner().invoke(app, base + ["--no-shape", "-o", str(tmp_path / "b.json")])
    assert alone.exit_code == 0, alone.output
    assert "shape" not in json.loads((tmp_path / "b.json").read_text())


def test_maps_from_the_shape_heads_with_one_pass_of_the_shape_network(trained_models, tmp_path, monkeypatch):
    import shutil

    import pipeline.learn.shape as shape_mod
    from pipeline.learn.infer import NetworkPredictor

    shutil.copytree(trained_models / "models", tmp_path / "models", ignore=shutil.ignore_patterns("entropy", "utility"))
    sel = paper_select(k=4, stop_class=0.9, stop_yaw=0.5, yaw_fusion="sum", shape_class=1.0, shape_yaw=1.0)
    pred = NetworkPredictor(tmp_path / "models", selection=sel)
    assert pred.maps_from_shape == {"entropy", "utility"}
    import trimesh

    m = trimesh.creation.box(extents=(1.0, 0.5, 0.3))
    v, f = np.asarray(m.vertices), np.asarray(m.faces)
    grid = prepare_mesh(v, f, pred.spec)[1][None]
    out = pred.shape_outputs(grid)
    # the maps are the shape network's heads, in the rig's (rings, azimuths) layout
    np.testing.assert_array_equal(pred.entropy_maps(grid)[0].ravel(), out["entropy"][0])
    np.testing.assert_array_equal(pred.utility_maps(grid)[0].ravel(), out["utility"][0])
    calls = []
    real = shape_mod.shape_outputs
    monkeypatch.setattr(shape_mod, "shape_outputs", lambda *a, **k: calls.append(1) or real(*a, **k))
    r = pred.predict(v, f)
    assert len(calls) == 1                      # the maps and the prior from one pass
    for strategy, prior, passes in (("coverage", 0.0, 0), ("peaks", 0.0, 1), ("coverage", 1.0, 1)):
        pred.selection = replace(sel, strategy=strategy, shape_class=prior, shape_yaw=prior)
        calls.clear()
        pred.predict(v, f)
        assert len(calls) == passes, strategy   # no map off the heads and no prior: no pass at all
    pred.selection = sel
    np.testing.assert_allclose(r.maps["utility_map"], out["utility"][0].reshape(5, 12), atol=1e-4)   # rounded
    assert r.shape["class"] == pred.classes[int(out["class"][0].argmax())]
