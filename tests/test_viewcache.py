"""The view cache: the classifier's input views, decoded and resized once per split."""

import json

import numpy as np
import pytest
from PIL import Image

from pipeline import Rig
from pipeline.data.build import render_split
from pipeline.config import DataSpec
from pipeline.data.dataset import scan
from pipeline.core.errors import DatasetError
from pipeline.data.shards import SplitReader
from pipeline.data.synthetic import write_dataset
from pipeline.learn.viewcache import cache_key, load_view_cache, load_view_caches, resize_views


@pytest.fixture(scope="module")
def split(tmp_path_factory):
    root = tmp_path_factory.mktemp("root")
    write_dataset(root, per_split={"train": 3, "test": 1}, classes=["chair", "monitor", "table"])
    out = tmp_path_factory.mktemp("shards")
    classes, entries = scan(root, "train")
    render_split(root, entries, classes, out / "train", "train", DataSpec(rig=Rig(image_size=64), shard_size=4),
                 jobs=1, progress=False)
    return out / "train"


def test_resize_is_the_block_mean_for_integer_factors():
    rng = np.random.default_rng(0)
    views = rng.integers(0, 256, (5, 224, 224), dtype=np.uint8)
    views[0, :100] = 0  # background, as in a depth view
    small = resize_views(views, 56)
    for i, j in [(0, 0), (30, 17), (55, 55)]:   # pixel by pixel, in plain Python
        block = [int(views[2, 4 * i + a, 4 * j + b]) for a in range(4) for b in range(4)]
        assert small[2, i, j] == int(sum(block) / 16 + 0.5)
    blocks = views.reshape(5, 56, 4, 56, 4).astype(np.float64).mean(axis=(2, 4))
    assert small.dtype == np.uint8 and small.shape == (5, 56, 56)
    assert np.abs(small.astype(np.float64) - blocks).max() <= 0.5  # rounded block means
    odd = resize_views(views, 64)  # 224 / 64 is no integer: Pillow's BOX filter
    assert odd.shape == (5, 64, 64)
    assert np.array_equal(odd[1], np.asarray(Image.fromarray(views[1]).resize((64, 64), Image.Resampling.BOX)))
    assert resize_views(views, 224) is views
    with pytest.raises(ValueError, match="uint8"):
        resize_views(views.astype(np.float32), 56)


def test_cached_views_equal_the_decoded_and_resized_shard_views(split, tmp_path):
    cache = load_view_cache(split, 24, tmp_path, jobs=2, log=lambda *_: None)
    reader = SplitReader(split)
    assert cache.images.shape == (len(reader), 60, 24, 24) and cache.images.dtype == np.uint8
    ids = [o["object_id"] for o in reader.objects(columns=["object_id", "label"])]
    assert cache.object_ids == ids and cache.classes == reader.classes
    for i, v in enumerate(reader.views()):   # row by row, through Pillow directly
        o, view = divmod(i, 60)
        assert v["object_id"] == ids[o] and v["view"] == view and cache.labels[o] == v["label"]
        ref = np.asarray(Image.fromarray(v["depth"]).resize((24, 24), Image.Resampling.BOX))  # 64/24: no integer
        assert np.array_equal(cache.images[o, view], ref)
    assert (cache.images > 0).any(axis=(2, 3)).all()  # every view shows the object


def test_cache_is_reused_keyed_and_replaced_when_the_data_changes(split, tmp_path):
    logs = []
    load_view_cache(split, 16, tmp_path, jobs=1, log=logs.append)
    assert any("decoding" in m for m in logs)
    logs.clear()
    again = load_view_cache(split, 16, tmp_path, jobs=1, log=logs.append)
    assert logs == [] and again.path.name == f"train-16px-{cache_key(split, 16)}.npy"
    other = load_view_cache(split, 20, tmp_path, jobs=1, log=lambda *_: None)  # another size: its own file
    assert other.path != again.path and again.path.exists()
    # a changed manifest (e.g. a re-render) changes the key: rebuilt, the stale file removed
    copy = tmp_path / "copy" / "train"
    import shutil

    shutil.copytree(split, copy)
    man = json.loads((copy / "manifest.json").read_text())
    man["params"]["note"] = "re-rendered"
    (copy / "manifest.json").write_text(json.dumps(man))
    assert cache_key(copy, 16) != cache_key(split, 16)
    new = load_view_cache(copy, 16, tmp_path, jobs=1, log=lambda *_: None)
    assert new.path != again.path and not again.path.exists()
    assert np.array_equal(new.images, again.images)


def test_several_sizes_come_from_one_decoding_and_equal_their_own_builds(split, tmp_path):
    logs = []
    both = load_view_caches(split, [16, 32, 16], tmp_path / "both", jobs=2, log=logs.append)
    assert sorted(both) == [16, 32]
    assert [m for m in logs if "decoding" in m] == [m for m in logs if "decoding" in m and "16x16, 32x32" in m]
    assert len([m for m in logs if "decoding" in m]) == 1
    for size, cache in both.items():   # each as a build of that size alone (one process)
        alone = load_view_cache(split, size, tmp_path / f"alone{size}", jobs=1, log=lambda *_: None)
        assert np.array_equal(cache.images, alone.images) and np.array_equal(cache.labels, alone.labels)
        assert cache.object_ids == alone.object_ids == [o["object_id"] for o in SplitReader(split).objects()]
    logs.clear()
    more = load_view_caches(split, [16, 24], tmp_path / "both", jobs=2, log=logs.append)  # 16 kept, 24 built
    assert [m for m in logs if "decoding" in m and "24x24" in m and "16x16" not in m] and len(more) == 2
    assert more[16].path == both[16].path


def test_cache_of_a_folder_that_is_no_split_fails_clearly(tmp_path):
    with pytest.raises(DatasetError, match="no manifest.json"):
        load_view_cache(tmp_path, 16, tmp_path / "cache")
