"""Shards, reader, resume, determinism, rejects and verify on a small synthetic split."""

import json
import shutil

import numpy as np
import pytest

from pipeline import DatasetError, Rig, load_mesh, make_renderer, process_mesh
from pipeline.data.build import render_split
from pipeline.config import DataSpec
from pipeline.data.dataset import scan
from pipeline.data.shards import SplitReader
from pipeline.data.synthetic import write_dataset
from pipeline.data.verify import verify_split

SETTINGS = DataSpec(shard_size=3, rig=Rig(image_size=96))


@pytest.fixture(scope="module")
def root(tmp_path_factory):
    r = tmp_path_factory.mktemp("syn")
    write_dataset(r, per_split={"train": 1, "test": 2}, classes=["chair", "monitor", "table", "toilet"])
    return r


@pytest.fixture(scope="module")
def built(root, tmp_path_factory):
    out = tmp_path_factory.mktemp("shards") / "test"
    classes, entries = scan(root, "test")
    m = render_split(root, entries, classes, out, "test", SETTINGS, jobs=1, progress=False)
    return out, m, classes, entries


def files_bytes(d):
    return {p.name: p.read_bytes() for p in sorted(d.iterdir()) if p.is_file()}


def test_manifest_and_layout(built):
    out, m, classes, entries = built
    assert m["schema_version"] == 2 and m["counts"] == {"inputs": 8, "objects": 8, "views": 480, "rejected": 0}
    assert m["classes"] == ["chair", "monitor", "table", "toilet"]
    names = sorted(p.name for p in out.iterdir())
    assert names == ["README.md", "manifest.json"] + [f"objects-0000{k}-of-00003.parquet" for k in range(3)] + \
        [f"views-0000{k}-of-00003.parquet" for k in range(3)]
    assert [s["rows"] for s in m["shards"]] == [3, 3, 2]
    assert m["params"]["image_size"] == 96 and m["params"]["renderer"] == "raster"
    import numba
    import numpy

    assert m["versions"]["numpy"] == numpy.__version__ and m["versions"]["numba"] == numba.__version__
    assert "python" not in m["versions"] and "zlib" not in m["versions"]   # the machine's, not the lock's
    assert "open3d" not in m["versions"]          # the raster backend does not use it
    from pipeline.data.fingerprint import library_versions
    import open3d

    assert library_versions("open3d")["open3d"] == open3d.__version__


def test_parquet_schema_and_metadata(built):
    import pyarrow.parquet as pq

    out, m, _, _ = built
    t = pq.read_table(out / m["shards"][0]["objects"])
    assert t.column_names == ["object_id", "class_name", "label", "split", "source", "source_sha256", "voxels",
                              "entropy", "norm_scale", "norm_offset", "source_to_unit", "missing_materials",
                              "unread_material", "points"]   # the default: 2048 points
    meta = json.loads(pq.ParquetFile(out / m["shards"][0]["objects"]).metadata.metadata[b"more_data"])
    assert meta["schema_version"] == 2 and meta["rows"] == 3 and meta["config"] == m["config"]
    v = pq.read_table(out / m["shards"][0]["views"])
    assert v.column_names == ["object_id", "label", "view", "ring", "azimuth", "depth", "entropy", "projection",
                              "fx", "fy", "cx", "cy", "pose", "depth_near", "depth_far"]   # the default: no channels
    assert pq.ParquetFile(out / m["shards"][0]["views"]).metadata.row_group(0).column(0).compression == "ZSTD"


def test_reader_round_trip_matches_direct_computation(root, built):
    out, m, classes, entries = built
    reader = SplitReader(out)
    objs = list(reader.objects())
    assert [o["object_id"] for o in objs] == [e.object_id for e in entries]
    renderer = make_renderer("open3d", SETTINGS.rig)
    e = entries[3]
    direct = process_mesh(*load_mesh(root / e.path), renderer)
    o = objs[3]
    assert o["voxels"].shape == (56, 56, 56) and (o["voxels"] == direct.voxels).all()
    np.testing.assert_array_equal(o["entropy"], direct.entropy)
    assert o["label"] == classes.index(o["class_name"]) and o["source"] == e.path and o["source_sha256"] == e.sha256
    views = [v for v in reader.views() if v["object_id"] == e.object_id]
    assert [v["view"] for v in views] == list(range(60))
    assert [(v["ring"], v["azimuth"]) for v in views[:14:13]] == [(0, 0), (1, 1)]
    np.testing.assert_array_equal(np.stack([v["depth"] for v in views]), direct.depth)
    np.testing.assert_allclose([v["entropy"] for v in views], direct.entropy)


def test_stored_entropies_are_skimage_entropies_of_the_stored_views(built, modelnet10, tmp_path):
    """Independent check of the label: skimage's Shannon entropy of each decoded stored view,
    on the synthetic split and on real ModelNet meshes."""
    from skimage.measure import shannon_entropy

    from .conftest import sample_files

    real = tmp_path / "real"
    (real / "bed" / "test").mkdir(parents=True)
    for p in sample_files("bed/test/*.off")[:2]:
        (real / "bed" / "test" / p.name).symlink_to(p)
    classes, entries = scan(real, "test")
    render_split(real, entries, classes, tmp_path / "out", "test", DataSpec(shard_size=2), jobs=1,
                 progress=False)
    for out in (built[0], tmp_path / "out"):
        reader = SplitReader(out)
        stored = {o["object_id"]: o["entropy"] for o in reader.objects()}
        for v in reader.views():
            assert v["depth"].shape == (reader.manifest["params"]["image_size"],) * 2
            assert abs(shannon_entropy(v["depth"]) - v["entropy"]) < 1e-5
            assert v["entropy"] == stored[v["object_id"]][v["view"]]


def test_npz_holds_the_same_content(root, built, tmp_path):
    out, m, classes, entries = built
    import dataclasses

    s = dataclasses.replace(SETTINGS, format="npz")
    mz = render_split(root, entries, classes, tmp_path / "test", "test", s, jobs=1, progress=False)
    assert mz["shards"][0]["objects"].endswith(".npz")
    a, b = SplitReader(out), SplitReader(tmp_path / "test")
    for x, y in zip(a.objects(), b.objects(), strict=True):
        assert x["object_id"] == y["object_id"] and (x["voxels"] == y["voxels"]).all()
        np.testing.assert_array_equal(x["entropy"], y["entropy"])
    for x, y in zip(a.views(), b.views(), strict=True):
        assert (x["view"], x["ring"], x["azimuth"]) == (y["view"], y["ring"], y["azimuth"])
        np.testing.assert_array_equal(x["depth"], y["depth"])
    with np.load(tmp_path / "test" / mz["shards"][0]["views"], allow_pickle=False) as z:
        assert z["depth"].shape == (180, 96, 96)
    assert verify_split(tmp_path / "test") == []


def test_byte_identical_whatever_the_jobs(root, built, tmp_path):
    out, m, classes, entries = built
    m2 = render_split(root, entries, classes, tmp_path / "test", "test", SETTINGS, jobs=2, progress=False)
    assert files_bytes(out) == files_bytes(tmp_path / "test")
    assert m2 == m


def test_byte_identical_when_the_workers_write_the_shards(root, built, tmp_path):
    out, m, classes, entries = built
    logs = []
    for name, cache in (("fresh", None), ("cached", tmp_path / "cache"), ("from-cache", tmp_path / "cache")):
        work = tmp_path / name / "test"
        m2 = render_split(root, entries, classes, work, "test", SETTINGS, jobs=2, progress=False,
                          write_shards="workers", object_cache=cache, log=logs.append)
        assert files_bytes(out) == files_bytes(work) and m2 == m
        assert not [p for p in work.iterdir() if p.name.startswith(".")]   # no records, partials or temp files
    n = m["counts"]["inputs"]
    assert logs[1].startswith(f"render test: {n} objects rendered")
    assert logs[2].startswith("render test: 0 objects rendered")    # the workers' shards went into the cache


def test_resume_keeps_finished_shards_and_ends_identical(root, built, tmp_path, monkeypatch):
    out, m, classes, entries = built
    work = tmp_path / "test"
    shutil.copytree(out, work)
    # an interrupted run: shard 1 never written, manifest not yet written, a temp file left behind
    (work / m["shards"][1]["objects"]).unlink()
    (work / "manifest.json").unlink()
    (work / ".views-00002-of-00003.parquet.tmp").write_bytes(b"half")
    import pipeline.data.build as build

    seen = []
    real = build.process_entry

    def spy(root_, entry, *a, **k):
        seen.append(entry["object_id"])
        return real(root_, entry, *a, **k)

    monkeypatch.setattr(build, "process_entry", spy)
    render_split(root, entries, classes, work, "test", SETTINGS, jobs=1, progress=False)
    assert seen == [e.object_id for e in entries[3:6]]  # only shard 1's objects were redone
    assert files_bytes(work) == files_bytes(out)


def test_finished_objects_of_an_unfinished_shard_are_not_redone(root, built, tmp_path, monkeypatch):
    out, m, classes, entries = built
    import pipeline.data.build as build

    real = build.process_entry
    calls = []

    def crash_on_fifth(root_, entry, *a, **k):
        if len(calls) == 4:
            raise KeyboardInterrupt  # the build stops in the middle of shard 1
        calls.append(entry["object_id"])
        return real(root_, entry, *a, **k)

    monkeypatch.setattr(build, "process_entry", crash_on_fifth)
    with pytest.raises(KeyboardInterrupt):
        render_split(root, entries, classes, tmp_path / "test", "test", SETTINGS, jobs=1, progress=False)
    assert not (tmp_path / "test" / "manifest.json").exists()
    seen = []

    def spy(root_, entry, *a, **k):
        seen.append(entry["object_id"])
        return real(root_, entry, *a, **k)

    monkeypatch.setattr(build, "process_entry", spy)
    render_split(root, entries, classes, tmp_path / "test", "test", SETTINGS, jobs=1, progress=False)
    assert seen == [e.object_id for e in entries[4:]]  # objects 0-3 were done: 0-2 in shard 0, 3 partial
    assert files_bytes(tmp_path / "test") == files_bytes(out)
    assert not any(p.is_dir() for p in (tmp_path / "test").iterdir())


def test_changed_settings_discard_old_shards(root, built, tmp_path):
    out, m, classes, entries = built
    work = tmp_path / "test"
    shutil.copytree(out, work)
    import dataclasses

    m2 = render_split(root, entries, classes, work, "test", dataclasses.replace(SETTINGS, shard_size=8),
                      jobs=1, progress=False)
    assert len(m2["shards"]) == 1 and m2["config"] != m["config"]
    assert sorted(p.name for p in work.iterdir()) == ["README.md", "manifest.json", "objects-00000-of-00001.parquet",
                                                      "views-00000-of-00001.parquet"]


def test_rejects_are_listed_and_the_rest_is_built(root, tmp_path):
    bad_root = tmp_path / "root"
    shutil.copytree(root, bad_root)
    (bad_root / "chair" / "test" / "chair_0099.off").write_bytes(b"OFF\n3 1 0\nnan 0 0\n1 0 0\n0 1 0\n3 0 1 2\n")
    (bad_root / "table" / "test" / "table_0098.off").write_bytes(b"")
    classes, entries = scan(bad_root, "test")
    m = render_split(bad_root, entries, classes, tmp_path / "out", "test", SETTINGS, jobs=1, progress=False)
    assert m["counts"]["objects"] == 8 and m["counts"]["rejected"] == 2
    reasons = {r["object_id"]: r["reason"] for r in m["rejects"]}
    assert "non-finite" in reasons["chair_0099"] and "missing OFF header" in reasons["table_0098"]
    assert verify_split(tmp_path / "out") == []


def test_verify_detects_damage(built, tmp_path):
    out, m, _, _ = built

    def damaged(fn):
        work = tmp_path / f"w{len(list(tmp_path.iterdir()))}"
        shutil.copytree(out, work)
        fn(work)
        return verify_split(work)

    shard = m["shards"][1]["views"]

    def flip(w):
        b = bytearray((w / shard).read_bytes())
        b[len(b) // 2] ^= 0xFF
        (w / shard).write_bytes(bytes(b))

    assert any("sha256" in p for p in damaged(flip))
    assert any("sha256" in p for p in damaged(lambda w: (w / shard).write_bytes((w / shard).read_bytes()[:100])))
    assert any("missing" in p for p in damaged(lambda w: (w / shard).unlink()))

    def foreign(w):  # a shard of another run, with its checksum patched into the manifest
        from pipeline.core.fileio import sha256_file
        from pipeline.data.shards import write_shard

        rows = []
        man = json.loads((w / "manifest.json").read_text())
        write_shard(w, 1, 3, "parquet", rows, {"config": "someotherrun", "n_azimuths": 12, "image_size": 96,
                                               "voxel_bytes": 21952, "rows": 0, "rejects": [], "inputs": []}, Rig())
        for kind in ("objects", "views"):
            man["shards"][1][f"{kind}_sha256"] = sha256_file(w / man["shards"][1][kind])
        (w / "manifest.json").write_text(json.dumps(man))

    assert any("another run" in p for p in damaged(foreign))


def test_reader_refuses_other_schema_versions(built, tmp_path):
    out, m, _, _ = built
    shutil.copytree(out, tmp_path / "t")
    man = json.loads((tmp_path / "t" / "manifest.json").read_text())
    man["schema_version"] = 3
    (tmp_path / "t" / "manifest.json").write_text(json.dumps(man))
    with pytest.raises(DatasetError, match="schema version 3"):
        SplitReader(tmp_path / "t")
    with pytest.raises(DatasetError, match="no manifest"):
        SplitReader(tmp_path)


def test_code_fingerprint_ignores_prose_but_not_code():
    from pipeline.data.fingerprint import source_fingerprint

    a = 'def f(x):\n    """Doc."""\n    return x + 1  # one\n'
    b = 'def f(x):\n    """Another doc,\n    longer."""\n\n    return x + 1\n'
    c = 'def f(x):\n    return x + 2\n'
    assert source_fingerprint(a) == source_fingerprint(b) != source_fingerprint(c)
