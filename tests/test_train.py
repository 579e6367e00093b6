"""Training: one step per model, weights, resume, training fraction, bad input."""

import json
import shutil

import numpy as np
import pytest

torch = pytest.importorskip("torch", reason="the train extra (torch, torchvision) is not installed")

from pipeline import DatasetError  # noqa: E402
from pipeline.core.timing import TIME_LINE  # noqa: E402
from pipeline.config import ClassifierConfig, EntropyConfig  # noqa: E402
from pipeline.learn.models import EntropyNet, ViewClassifier, load_model, preprocess_views  # noqa: E402
from pipeline.learn.torchdata import ShardStream  # noqa: E402
from pipeline.learn.splits import choose_objects  # noqa: E402
from pipeline.learn.train import epoch_views, kept_count, kept_views, train_classifier, train_entropy  # noqa: E402

from .conftest import synthetic_shards  # noqa: E402


@pytest.fixture(scope="module")
def shards(tmp_path_factory):
    return synthetic_shards(tmp_path_factory, {"train": 3, "test": 1}, image_size=64)


def test_entropy_net_one_step_lowers_the_loss_on_a_tiny_batch():
    torch.manual_seed(0)
    net = EntropyNet(pool=4)
    x = (torch.rand(4, 1, 56, 56, 56) > 0.9).float()
    y = torch.rand(4, 60) * 2
    opt = torch.optim.Adam(net.parameters(), lr=1e-4)
    losses = []
    for _ in range(30):
        loss = torch.nn.functional.l1_loss(net(x), y)
        opt.zero_grad()
        loss.backward()
        opt.step()
        losses.append(loss.item())
    assert net(x).shape == (4, 60)
    assert np.mean(losses[-3:]) < 0.85 * np.mean(losses[:3])


def fit_tiny_batch(net, steps: int, lr: float):
    """Train a classifier on 6 random views for ``steps`` steps -> (last logits, losses)."""
    torch.manual_seed(0)
    x = preprocess_views(torch.randint(0, 256, (6, 32, 32), dtype=torch.uint8))
    assert x.shape == (6, 1, 32, 32) and 0 <= x.min() and x.max() <= 1
    c, v = torch.tensor([0, 1, 2, 0, 1, 2]), torch.tensor([0, 5, 10, 15, 20, 59])
    opt = torch.optim.Adam(net.parameters(), lr=lr)
    losses = []
    for _ in range(steps):
        lc, lv = net(x)
        loss = torch.nn.functional.cross_entropy(lc, c) + torch.nn.functional.cross_entropy(lv, v)
        opt.zero_grad()
        loss.backward()
        opt.step()
        losses.append(loss.item())
    return (lc, lv), losses


def test_classifier_one_step_lowers_the_loss_on_a_tiny_batch():
    torch.manual_seed(0)
    (lc, lv), losses = fit_tiny_batch(ViewClassifier(n_classes=3), 8, 1e-3)
    assert lc.shape == (6, 3) and lv.shape == (6, 60)
    assert losses[-1] < 0.5 * losses[0]


def test_vgg16_backbone_has_two_heads():
    net = ViewClassifier(n_classes=4, backbone="vgg16").eval()
    lc, lv = net(torch.zeros(1, 1, 32, 32))
    assert lc.shape == (1, 4) and lv.shape == (1, 60)


def test_backbone_weights_load_from_a_local_file(tmp_path):
    import torchvision

    ref = torchvision.models.mobilenet_v2(weights=None)
    torch.nn.init.constant_(ref.features[0][0].weight, 0.123)
    torch.save(ref.state_dict(), tmp_path / "mobilenet_v2_imagenet.pth")
    net = ViewClassifier(n_classes=3)
    n = net.load_backbone_weights(tmp_path / "mobilenet_v2_imagenet.pth")
    assert n > 100
    assert torch.allclose(net.features[0][0][0].weight, torch.full_like(net.features[0][0][0].weight, 0.123))
    with pytest.raises(DatasetError, match="not found"):
        net.load_backbone_weights(tmp_path / "missing.pth")
    (tmp_path / "junk.pth").write_bytes(b"junk")
    with pytest.raises(DatasetError, match="not a loadable"):
        net.load_backbone_weights(tmp_path / "junk.pth")


def test_missing_weights_file_fails_at_once(shards, tmp_path):
    cfg = ClassifierConfig(weights=str(tmp_path / "nope.pth"), epochs=1, input_size=32, )
    with pytest.raises(DatasetError, match="not found"):
        train_classifier(shards / "train", shards / "test", tmp_path / "m", cfg, log=lambda *_: None)


def test_training_fraction_is_chosen_by_object():
    ids = [f"obj_{i:03d}" for i in range(100)]
    seen = {}
    for frac in (1, 1 / 3, 1 / 10, 1 / 20):
        train, val = choose_objects(ids, frac, 0.1, seed=0)
        assert len(val) == 10 and not (train & val)
        assert len(train) == int(np.ceil(frac * 90))
        assert choose_objects(ids, frac, 0.1, seed=0) == (train, val)
        seen[frac] = train
    assert seen[1 / 20] <= seen[1 / 10] <= seen[1 / 3] <= seen[1]


@pytest.mark.parametrize("n_objects,fraction", [(90, 1 / 3), (90, 1 / 10), (90, 1 / 20), (500, 1 / 20), (7, 0.01)])
def test_a_view_fraction_keeps_the_documented_number_of_views_and_every_object(n_objects, fraction):
    keep = kept_views(n_objects, 60, fraction, [0, 3])
    want = max(n_objects, round(fraction * n_objects * 60))           # README "Table 3"
    assert keep.shape == (n_objects, 60) and keep.sum() == want == kept_count(n_objects, 60, fraction)
    assert keep.any(axis=1).all()                                        # every object represented
    assert np.array_equal(keep, kept_views(n_objects, 60, fraction, [0, 3]))   # seeded
    assert not np.array_equal(keep, kept_views(n_objects, 60, fraction, [1, 3]))
    if want > 2 * n_objects:   # beyond the one per object, uniform over all views: no view index favoured
        per_view = keep.sum(0)
        assert per_view.max() - per_view.min() < 6 * np.sqrt(want / 60) + 3
    assert kept_views(n_objects, 60, 1.0, [0, 3]).all()


def test_an_epoch_draws_only_kept_views_at_most_k_per_object():
    keep = kept_views(40, 60, 1 / 10, [0, 3])
    obj, view = epoch_views(40, 60, 4, np.random.default_rng(5), keep)
    assert keep[obj, view].all()                                           # only kept views
    pairs = set(zip(obj.tolist(), view.tolist()))
    assert len(pairs) == len(obj)                                          # distinct
    assert np.array_equal(np.bincount(obj, minlength=40), np.minimum(keep.sum(1), 4))
    obj, view = epoch_views(40, 60, 0, np.random.default_rng(5), keep)    # k = 0: every kept view
    assert len(obj) == keep.sum() and set(zip(obj.tolist(), view.tolist())) == set(zip(*np.nonzero(keep)))


def test_the_view_fraction_trains_on_every_object_and_the_object_fraction_on_fewer(shards, tmp_path):
    base = ClassifierConfig(epochs=1, input_size=32, batch=16, lr=1e-3, train_fraction=0.1, val_fraction=0.1)
    by_views = train_classifier(shards / "train", shards / "test", tmp_path / "v", base, log=lambda *_: None)
    by_objects = train_classifier(shards / "train", shards / "test", tmp_path / "o",
                                  ClassifierConfig(**{**base.__dict__, "subsample": "objects"}), log=lambda *_: None)
    full = json.loads((shards / "train" / "manifest.json").read_text())["counts"]["objects"]
    cv = json.loads((tmp_path / "v" / "card.json").read_text())
    co = json.loads((tmp_path / "o" / "card.json").read_text())
    n_train = full - cv["val_objects"]
    assert cv["train_objects"] == n_train and co["train_objects"] == int(np.ceil(0.1 * n_train)) < n_train
    assert by_views["train_views"] == kept_count(n_train, 60, 0.1) and by_views["subsample"] == "views"
    assert by_objects["train_views"] == co["train_objects"] * 60 and by_objects["subsample"] == "objects"


def test_streamed_views_hold_whole_objects(shards):
    ds = ShardStream(shards / "train", "views", keep={"chair_0001", "table_0002"}, shuffle=50, seed=1,
                     columns=["object_id", "label", "view", "depth"])
    rows = list(ds)
    assert len(rows) == 120
    views = sorted(int(v) for _, _, v in rows)
    assert views == sorted(list(range(60)) * 2)
    img, label, _ = rows[0]
    assert img.shape == (64, 64) and img.dtype == torch.uint8


def test_train_both_models_end_to_end_and_resume(shards, tmp_path):
    cfg = EntropyConfig(epochs=2, batch=4, lr=1e-3, workers=0)
    logs = []
    m = train_entropy(shards / "train", shards / "test", tmp_path / "ent", cfg, log=logs.append)
    assert m["epochs"] == 2 and m["test_objects"] == 3 and np.isfinite(m["test_mae"])
    card = json.loads((tmp_path / "ent" / "card.json").read_text())
    assert card["classes"] == ["chair", "monitor", "table"] and card["metrics"]["test_mae"] == m["test_mae"]
    model, card2 = load_model(tmp_path / "ent" / "model.pt")
    assert card2["model"] == "EntropyNet"
    # more epochs continue from the checkpoint instead of starting over
    logs.clear()
    m3 = train_entropy(shards / "train", shards / "test", tmp_path / "ent", EntropyConfig(**{**cfg.__dict__,
                                                                                            "epochs": 3}),
                       log=logs.append)
    said = [line for line in logs if not TIME_LINE.match(line)]   # beside the phases' times
    assert said[0] == "entropy: resuming after epoch 2" and m3["epochs"] == 3
    assert {TIME_LINE.match(line).group(1) for line in logs if TIME_LINE.match(line)} == {
        "entropy setup", "entropy training epochs", "entropy validation", "entropy test"}

    ccfg = ClassifierConfig(epochs=2, input_size=32, batch=16, lr=1e-3)

    class Stop(Exception):
        pass

    def stop_after_first(msg):
        if msg.startswith("classifier epoch 1/"):
            raise Stop

    with pytest.raises(Stop):  # a training stopped after its first epoch...
        train_classifier(shards / "train", shards / "test", tmp_path / "cls", ccfg, log=stop_after_first)
    logs.clear()
    mc = train_classifier(shards / "train", shards / "test", tmp_path / "cls", ccfg, log=logs.append)
    said = [line for line in logs if not TIME_LINE.match(line)]
    assert said[0] == "classifier: resuming after epoch 1"  # ...resumes
    assert mc["epochs"] == 2 and mc["test_views"] == 180
    lines = (tmp_path / "cls" / "confusion.csv").read_text().splitlines()
    assert lines[0] == "actual,predicted" and len(lines) == 181
    # the reported accuracy is the one of the per-view predictions it wrote
    pairs = [ln.split(",") for ln in lines[1:]]
    assert mc["test_class_acc"] == pytest.approx(sum(a == b for a, b in pairs) / 180)
    with pytest.raises(DatasetError, match="trained on classes"):
        load_model(tmp_path / "cls" / "model.pt", expect_classes=["chair", "sofa", "table"])


def test_class_lists_must_match(shards, tmp_path):
    bad = tmp_path / "test"
    shutil.copytree(shards / "test", bad)
    man = json.loads((bad / "manifest.json").read_text())
    man["classes"] = ["chair", "monitor", "sofa"]
    (bad / "manifest.json").write_text(json.dumps(man))
    with pytest.raises(DatasetError, match="different class lists"):
        train_entropy(shards / "train", bad, tmp_path / "m", EntropyConfig(epochs=1), log=lambda *_: None)


def test_convnet_backbone_has_two_heads_and_learns():
    torch.manual_seed(0)
    net = ViewClassifier(n_classes=3, backbone="convnet", width=8)
    (lc, lv), losses = fit_tiny_batch(net, 15, 3e-3)
    assert lc.shape == (6, 3) and lv.shape == (6, 60)
    assert losses[-1] < 0.5 * losses[0]
    with pytest.raises(DatasetError, match="no pretrained weights"):
        net.load_backbone_weights("whatever.pth")


def test_epoch_views_draws_k_distinct_views_of_every_object():
    from pipeline.learn.train import epoch_views

    obj, view = epoch_views(7, 60, 5, np.random.default_rng(0))
    assert len(obj) == 35 and np.array_equal(np.bincount(obj), [5] * 7)
    for o in range(7):
        assert len(set(view[obj == o].tolist())) == 5
    assert not np.array_equal(obj, np.sort(obj))  # shuffled across objects
    obj, view = epoch_views(3, 60, 0, np.random.default_rng(0))  # 0: every view
    assert sorted(zip(obj.tolist(), view.tolist())) == [(o, v) for o in range(3) for v in range(60)]
    a = epoch_views(4, 60, 3, np.random.default_rng([0, 1]))
    b = epoch_views(4, 60, 3, np.random.default_rng([0, 2]))
    assert not np.array_equal(a[1], b[1])  # another epoch, other views


def test_best_model_keeps_the_lowest_validation_score():
    from pipeline.learn.checkpoints import BestModel

    net = torch.nn.Linear(2, 1)
    best = BestModel()
    for epoch, (score, w) in enumerate([(0.5, 1.0), (0.3, 2.0), (0.4, 3.0), (0.3, 4.0)], start=1):
        torch.nn.init.constant_(net.weight, w)
        best.update(epoch, score, net)
    assert best.epoch == 2 and best.score == 0.3   # a tie later does not replace it
    again = BestModel(best.state())                # as stored in a checkpoint
    again.restore(net)
    assert torch.all(net.weight == 2.0)


def test_the_best_validation_epoch_is_the_model_kept(shards, tmp_path):
    """model.pt holds the epoch of lowest validation loss, and the test figures are its own."""
    from pipeline.learn.train import _eval_classifier
    from pipeline.learn.viewcache import load_view_cache

    # a learning rate this high makes validation loss jump around, so the last epoch is rarely the best
    cfg = ClassifierConfig(backbone="convnet", width=8, epochs=4, input_size=32, batch=8, lr=0.05, val_fraction=0.3)
    m = train_classifier(shards / "train", shards / "test", tmp_path / "cls", cfg, cache_dir=tmp_path / "cache",
                         log=lambda *_: None)
    hist = list(csv_rows(tmp_path / "cls" / "history.csv"))
    val = [float(r["val_loss"]) for r in hist]
    assert m["best_epoch"] == 1 + int(np.argmin(val))
    model, card = load_model(tmp_path / "cls" / "model.pt")
    assert card["best_epoch"] == m["best_epoch"]
    test = load_view_cache(shards / "test", 32, tmp_path / "cache")
    again = _eval_classifier(model, test.images, test.labels, torch.device("cpu"))
    assert again["class_acc"] == m["test_class_acc"] and again["view_acc"] == m["test_view_acc"]
    ckpt = torch.load(tmp_path / "cls" / "checkpoint.pt", weights_only=True)
    last = ckpt["model"]
    if m["best_epoch"] != len(val):  # then the file is not simply the last epoch's weights
        assert any(not torch.equal(last[k], v) for k, v in model.state_dict().items())
    assert all(torch.equal(ckpt["best"]["model"][k], v) for k, v in model.state_dict().items())


def csv_rows(path):
    import csv

    with open(path, newline="") as f:
        yield from csv.DictReader(f)


def test_validation_views_are_the_views_the_images_show():
    """A stub classifier that reads the viewpoint off the image: with a subset of views per
    object, every image must be scored against its own viewpoint (view accuracy 1.0)."""
    from torch import nn

    from pipeline.learn.train import _eval_classifier, view_subset

    views = view_subset(6, 60, 12, [0, 1])
    assert views.shape == (6, 12) and all(len(set(r)) == 12 and list(r) == sorted(r) for r in views)
    assert np.array_equal(views, view_subset(6, 60, 12, [0, 1]))
    assert np.array_equal(view_subset(2, 60, 0, [0, 1]), np.tile(np.arange(60), (2, 1)))
    images = np.broadcast_to(views[:, :, None, None].astype(np.uint8), (6, 12, 8, 8)).copy()

    class ReadsView(nn.Module):
        def __init__(self):
            super().__init__()
            self.dummy = nn.Parameter(torch.zeros(1))

        def forward(self, x):
            v = torch.round(x[:, 0, 0, 0] * 255).long()
            return torch.zeros(len(x), 3), nn.functional.one_hot(v, 60).float() * 10

    m = _eval_classifier(ReadsView(), images, np.zeros(6, np.int64), "cpu", "fp32", views)
    assert m["view_acc"] == 1.0 and m["n"] == 72
    assert _eval_classifier(ReadsView(), images, np.zeros(6, np.int64), "cpu", "fp32")["view_acc"] < 0.2


def test_the_test_pass_scores_each_drawn_view_as_that_view(shards, tmp_path, monkeypatch):
    """test_views: the test pass hands the scorer each object's drawn views (distinct, seeded,
    not the validation draw), every image the cache's image of that (object, view)."""
    import pipeline.learn.train as train
    from pipeline.learn.viewcache import load_view_cache

    cfg = ClassifierConfig(backbone="convnet", width=8, epochs=1, input_size=32, test_views=5, val_views=5)
    from pipeline.learn.splits import Splits

    splits = Splits(shards / "train", shards / "test", 1.0, cfg.val_fraction, cfg.seed)
    task = train.ClassifierTask(splits, cfg, torch.device("cpu"), tmp_path / "cache", tmp_path / "out",
                                log=lambda *_: None)
    seen = {}
    real = train._eval_classifier
    monkeypatch.setattr(train, "_eval_classifier", lambda model, images, labels, dev, precision, views=None:
                        seen.update(images=images, views=views) or real(model, images, labels, dev, precision, views))
    m = task.test()
    cache = load_view_cache(shards / "test", 32, tmp_path / "cache")
    n = len(cache.labels)
    views = seen["views"]
    assert views.shape == (n, 5) and m["test_views"] == 5 * n
    assert all(len(set(r)) == 5 for r in views) and len({tuple(r) for r in views}) > 1
    assert not np.array_equal(views, train.view_subset(n, 60, 5, [cfg.seed, 1]))   # not the validation draw
    for o in range(n):
        for j, v in enumerate(views[o]):
            assert np.array_equal(seen["images"][o, j], cache.images[o, v])


def test_coarse_epochs_train_on_the_same_views_at_the_coarse_size(shards, tmp_path):
    """Progressive resizing: the first floor(coarse_share * epochs) epochs draw the same
    objects and views as they would at input_size, as the coarse cache's views (each pixel
    the 2x2 mean of the fine one's, within rounding), are not validated, and the kept epoch
    is one at input_size."""
    from pipeline.learn.splits import Splits
    from pipeline.learn.train import ClassifierTask

    cfg = ClassifierConfig(backbone="convnet", width=8, epochs=3, input_size=32, coarse_size=16, coarse_share=0.5,
                           batch=8, lr=0.01, val_fraction=0.3, views_per_object=6)
    assert cfg.coarse_epochs == 1
    splits = Splits(shards / "train", shards / "test", 1.0, cfg.val_fraction, cfg.seed)
    task = ClassifierTask(splits, cfg, torch.device("cpu"), tmp_path / "cache", tmp_path / "out", log=lambda *_: None)
    assert not task.validates(0) and task.validates(1)
    coarse = list(task.batches(0))
    task.coarse_images = task.images             # the same epoch's draw, at input_size
    fine = list(task.batches(0))
    assert len(coarse) == len(fine) > 0
    for (xc, (lc, vc)), (xf, (lf, vf)) in zip(coarse, fine):
        assert xc.shape[-2:] == (16, 16) and xf.shape[-2:] == (32, 32)
        assert torch.equal(lc, lf) and torch.equal(vc, vf)
        pooled = torch.nn.functional.avg_pool2d(xf.float(), 2)
        assert (pooled - xc.float()).abs().max() <= 1 / 255 + 1e-6
        assert (pooled - xc.float()).abs().mean() < 0.5 / 255

    m = train_classifier(shards / "train", shards / "test", tmp_path / "cls", cfg, cache_dir=tmp_path / "cache",
                         log=lambda *_: None)
    hist = list(csv_rows(tmp_path / "cls" / "history.csv"))
    assert [int(r["input_size"]) for r in hist] == [16, 32, 32]
    assert list(hist[0])[:6] == ["epoch", "input_size", "train_loss", "val_loss", "val_class_acc", "val_view_acc"]
    assert np.isnan(float(hist[0]["val_loss"])) and all(np.isfinite(float(r["val_loss"])) for r in hist[1:])
    assert np.isnan(float(hist[0]["val_class_acc"])) and all(0 <= float(r["val_class_acc"]) <= 1 for r in hist[1:])
    assert [int(r["epoch"]) for r in hist] == [1, 2, 3] and all(float(r["lr"]) < 0.02 for r in hist)
    assert m["best_epoch"] == 2 + int(np.argmin([float(r["val_loss"]) for r in hist[1:]]))


@pytest.mark.parametrize("kw, message", [({"coarse_share": 1.0, "coarse_size": 16}, "in \\[0, 1\\)"),
                                         ({"coarse_share": 0.5}, "needs a coarse_size"),
                                         ({"coarse_share": 0.5, "coarse_size": 64}, "needs a coarse_size")])
def test_coarse_epochs_refuse_a_share_without_a_smaller_size(kw, message):
    with pytest.raises(ValueError, match=message):
        ClassifierConfig(input_size=32, **kw)


def test_only_the_last_val_epochs_are_validated_and_kept(shards, tmp_path):
    """val_epochs 2 of 4: the first two epochs are neither validated nor kept, even where a
    learning rate this high makes a later epoch worse."""
    cfg = ClassifierConfig(backbone="convnet", width=8, epochs=4, input_size=32, batch=8, lr=0.05, val_fraction=0.3,
                           val_epochs=2)
    m = train_classifier(shards / "train", shards / "test", tmp_path / "cls", cfg, cache_dir=tmp_path / "cache",
                         log=lambda *_: None)
    val = [float(r["val_loss"]) for r in csv_rows(tmp_path / "cls" / "history.csv")]
    assert np.isnan(val[:2]).all() and np.isfinite(val[2:]).all()
    assert m["best_epoch"] == 3 + int(np.argmin(val[2:]))
