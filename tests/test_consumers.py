"""The shards read by other tools with no code of this package: Hugging Face `datasets`
(the dataset card), WebDataset (the export), duckdb, and the PyTorch dataset, each on a
real build of ModelNet10 sample meshes at 224 px."""

import json
from collections import Counter
from hashlib import sha256

import numpy as np
import pytest
import yaml

from pipeline import DatasetError, Rig
from pipeline.data.build import render_split
from pipeline.data.card import write_root_card
from pipeline.config import DataSpec
from pipeline.data.dataset import scan
from pipeline.data.shards import ROW_GROUP_OBJECTS, SplitReader


@pytest.fixture(scope="module")
def real(modelnet10, tmp_path_factory):
    """``OUT`` with ``train`` (1 mesh per class) and ``test`` (2 per class) of the real sample,
    8 objects per shard, and the root card."""
    out = tmp_path_factory.mktemp("consumers") / "shards"
    for split, per_class in (("train", 1), ("test", 2)):
        classes, entries = scan(modelnet10, split)
        seen = Counter()
        keep = [e for e in entries if not e.error and (seen.update([e.class_name]) or seen[e.class_name] <= per_class)]
        render_split(modelnet10, keep, classes, out / split, split, DataSpec(shard_size=8), jobs=2, progress=False)
    write_root_card(out)
    return out


def front_matter(path):
    text = path.read_text()
    assert text.startswith("---\n")
    return yaml.safe_load(text.split("---\n")[1])


def reader_views(path):
    return [(v["object_id"], int(v["view"]), v["depth"]) for v in SplitReader(path).views()]


def test_cards_declare_both_configs_with_their_files_and_counts(real):
    root = front_matter(real / "README.md")
    assert [c["config_name"] for c in root["configs"]] == ["views", "objects"]
    assert root["configs"][0]["data_files"] == [{"split": "train", "path": "train/views-*.parquet"},
                                                {"split": "test", "path": "test/views-*.parquet"}]
    test = SplitReader(real / "test").manifest
    info = {c["config_name"]: c for c in root["dataset_info"]}
    assert {s["name"]: s["num_examples"] for s in info["views"]["splits"]} == \
        {"train": 600, "test": test["counts"]["views"]}
    names = info["objects"]["features"][2]["dtype"]["class_label"]["names"]
    assert [names[str(i)] for i in range(len(names))] == test["classes"]
    split = front_matter(real / "test" / "README.md")   # written by the build itself
    assert split["configs"][1]["data_files"] == [{"split": "test", "path": "objects-*.parquet"}]


def test_datasets_loads_views_and_objects_as_the_reader_gives_them(real, tmp_path, monkeypatch):
    monkeypatch.setenv("HF_DATASETS_OFFLINE", "1")
    monkeypatch.setenv("HF_HUB_OFFLINE", "1")
    datasets = pytest.importorskip("datasets")
    views = datasets.load_dataset(str(real), "views", split="test", cache_dir=str(tmp_path / "hf"))
    mine = reader_views(real / "test")
    assert views.num_rows == len(mine) == 20 * 60
    assert views.features["label"].names == SplitReader(real / "test").classes
    assert isinstance(views.features["depth"], datasets.Image)
    for i in (0, 59, 61, len(mine) - 1):
        row = views[i]
        img = np.asarray(row["depth"])
        assert (row["object_id"], row["view"]) == mine[i][:2]
        assert img.shape == (224, 224) and img.dtype == np.uint8 and np.array_equal(img, mine[i][2])
    objects = datasets.load_dataset(str(real), "objects", cache_dir=str(tmp_path / "hf"))
    assert objects["train"].num_rows == 10 and objects["test"].num_rows == 20
    reader = SplitReader(real / "train")
    for row, obj in zip(objects["train"], reader.objects()):
        assert row["object_id"] == obj["object_id"] and row["label"] == obj["label"]
        assert np.array_equal(reader.unpack_voxels(row["voxels"]), obj["voxels"])
        assert np.array_equal(np.asarray(row["entropy"], np.float32), obj["entropy"])
    # a split imported alone (dvc import data/shards/test) loads through its own card
    alone = datasets.load_dataset(str(real / "test"), "views", split="test", streaming=True)
    first = next(iter(alone))
    assert first["object_id"] == mine[0][0] and np.array_equal(np.asarray(first["depth"]), mine[0][2])


def test_root_card_refuses_splits_of_different_params(real, tmp_path, modelnet10):
    out = tmp_path / "mixed"
    for split, size in (("train", 224), ("test", 64)):
        classes, entries = scan(modelnet10, split)
        render_split(modelnet10, entries[:1], classes, out / split, split, DataSpec(rig=Rig(image_size=size)),
                     jobs=1, progress=False)
    with pytest.raises(DatasetError, match="image_size"):
        write_root_card(out)


def test_row_groups_hold_whole_objects_and_line_up(real):
    import pyarrow.parquet as pq

    r = SplitReader(real / "test")
    for obj_file, view_file in zip(r.files("objects"), r.files("views")):
        o, v = pq.ParquetFile(obj_file), pq.ParquetFile(view_file)
        assert o.num_row_groups == v.num_row_groups == -(-o.metadata.num_rows // ROW_GROUP_OBJECTS)
        for g in range(o.num_row_groups):
            ids = o.read_row_group(g, columns=["object_id"]).column(0).to_pylist()
            vids = v.read_row_group(g, columns=["object_id"]).column(0).to_pylist()
            assert len(ids) <= ROW_GROUP_OBJECTS and vids == [i for i in ids for _ in range(60)]


def test_shard_size_auto():
    assert DataSpec().objects_per_shard == 2048 and DataSpec(shard_size=5).objects_per_shard == 5
    assert DataSpec(format="npz").objects_per_shard == 89                 # 256 MiB of 60 x 224^2 uint8
    assert DataSpec(format="npz", rig=Rig(image_size=64)).objects_per_shard == 1092
    assert DataSpec(format="npz", rig=Rig(image_size=32)).objects_per_shard == 2048
    assert DataSpec(format="npz").params()["shard_size"] == 89


def test_webdataset_export_round_trips_and_is_deterministic(real, tmp_path):
    wds = pytest.importorskip("webdataset")
    from pipeline.data.export import export_wds

    m = export_wds(real / "test", tmp_path / "a", progress=False)
    assert [s["name"] for s in m["shards"]] == [f"test-{k:05d}-of-00003.tar.gz" for k in range(3)]
    assert m["samples"] == 20 and [s["samples"] for s in m["shards"]] == [8, 8, 4]
    urls = str(tmp_path / "a" / m["urls"])          # brace pattern, as one passes it to WebDataset
    samples = list(wds.WebDataset(urls, shardshuffle=False).decode("l8"))
    reader = SplitReader(real / "test")
    objs, views = list(reader.objects()), reader_views(real / "test")
    assert [s["__key__"] for s in samples] == [o["object_id"] for o in objs]
    for s, o in zip(samples, objs):
        assert s["json"]["class_name"] == o["class_name"] and s["cls"] == o["label"]
        assert np.array_equal(s["voxels.npy"], o["voxels"]) and np.array_equal(s["entropy.npy"], o["entropy"])
        depth = np.stack([s[f"{v:02d}.depth.png"] for v in range(60)])
        want = np.stack([d for oid, _, d in views if oid == o["object_id"]])
        assert np.array_equal(depth, want)
    again = export_wds(real / "test", tmp_path / "b", progress=False)
    for x, y in zip(m["shards"], again["shards"]):
        assert (tmp_path / "a" / x["name"]).read_bytes() == (tmp_path / "b" / y["name"]).read_bytes()
        assert sha256((tmp_path / "a" / x["name"]).read_bytes()).hexdigest() == x["sha256"]
    plain = export_wds(real / "test", tmp_path / "c", compress=False, progress=False)
    assert sum(1 for _ in wds.WebDataset(str(tmp_path / "c" / plain["urls"]), shardshuffle=False)) == 20


def test_duckdb_reads_the_views_shards(real):
    duckdb = pytest.importorskip("duckdb")
    m = json.loads((real / "test" / "manifest.json").read_text())
    db = duckdb.connect()
    views, objects = f"{real}/test/views-*.parquet", f"{real}/test/objects-*.parquet"
    n, n_obj = db.execute(f"SELECT count(*), count(DISTINCT object_id) FROM '{views}'").fetchone()
    assert (n, n_obj) == (m["counts"]["views"], m["counts"]["objects"])
    per = db.execute(f"SELECT min(c), max(c) FROM (SELECT count(*) c FROM '{views}' GROUP BY object_id)").fetchone()
    assert per == (60, 60)
    mismatched = db.execute(f"SELECT count(*) FROM '{views}' v JOIN '{objects}' o USING (object_id) "
                            "WHERE v.label <> o.label OR v.view <> 12 * v.ring + v.azimuth").fetchone()[0]
    assert mismatched == 0


def test_torch_dataset_workers_read_each_view_once(real):
    torch = pytest.importorskip("torch")
    from pipeline.learn.torchdata import ShardStream, loader

    def key(depth, label, view):
        return int(label), int(view), sha256(np.ascontiguousarray(depth).tobytes()).hexdigest()

    r = SplitReader(real / "test")
    want = Counter(key(v["depth"], v["label"], v["view"]) for v in r.views())
    for shuffle in (0, 256):
        got = Counter()
        first = None
        for depth, label, view in loader(ShardStream(real / "test", "views", shuffle=shuffle, seed=1), batch=50,
                                         workers=2):
            assert depth.dtype == torch.uint8 and depth.shape[1:] == (224, 224)
            first = first if first is not None else label.tolist()
            got.update(key(d.numpy(), lb, vw) for d, lb, vw in zip(depth, label, view))
        assert got == want    # every view exactly once across the two workers
