"""The render stage on a Dask cluster (LocalCluster, two worker processes, loopback)."""

from dataclasses import replace

import pytest

distributed = pytest.importorskip("distributed", reason="dask.distributed is not installed")

from pipeline import Rig  # noqa: E402
from pipeline.data.build import render_split  # noqa: E402
from pipeline.config import DataSpec  # noqa: E402
from pipeline.data.dataset import scan  # noqa: E402
from pipeline.data.synthetic import write_dataset  # noqa: E402


def files(d):
    return {p.name: p.read_bytes() for p in sorted(d.iterdir())}


def test_dask_build_is_byte_identical_to_a_local_build(tmp_path):
    root = tmp_path / "root"
    write_dataset(root, per_split={"train": 0, "test": 2}, classes=["bed", "chair", "sofa"])
    (root / "chair" / "test" / "chair_0099.off").write_bytes(b"OFF\n1 1 0\n")  # a reject travels too
    classes, entries = scan(root, "test")
    s = DataSpec(rig=Rig(image_size=64), shard_size=3)
    local = render_split(root, entries, classes, tmp_path / "local", "test", s, jobs=1, progress=False)
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, host="127.0.0.1",
                                  dashboard_address=None) as cluster:
        for ship, writer in ((True, "driver"), (False, "driver"), (True, "workers"), (False, "workers")):
            out = tmp_path / f"dask-{ship}-{writer}"
            m = render_split(root, entries, classes, out, "test", s, scheduler=cluster.scheduler_address,
                             ship_meshes=ship, write_shards=writer, progress=False)
            assert m == local
            assert files(out) == files(tmp_path / "local")
    assert local["counts"]["rejected"] == 1


def test_shards_a_worker_wrote_where_the_driver_cannot_see_them_are_a_clear_error(tmp_path, monkeypatch):
    from pipeline import DatasetError
    from pipeline.data import build

    root = tmp_path / "root"
    write_dataset(root, per_split={"train": 0, "test": 1}, classes=["bed", "chair"])
    classes, entries = scan(root, "test")
    elsewhere = tmp_path / "worker-disk"
    elsewhere.mkdir()
    real = build.render_shard
    monkeypatch.setattr(build, "render_shard", lambda task: real(replace(task, target=str(elsewhere))))
    with pytest.raises(DatasetError, match="on its own machine"):
        render_split(root, entries, classes, tmp_path / "o", "test", DataSpec(rig=Rig(image_size=32)), jobs=1,
                     write_shards="workers", progress=False)
    assert not (tmp_path / "o" / "manifest.json").exists()


def test_unreachable_scheduler_is_a_clear_error(tmp_path):
    from pipeline import DatasetError

    root = tmp_path / "root"
    write_dataset(root, per_split={"train": 0, "test": 1}, classes=["bed"])
    classes, entries = scan(root, "test")
    with pytest.raises(DatasetError, match="cannot reach the Dask scheduler"):
        render_split(root, entries, classes, tmp_path / "o", "test", DataSpec(), scheduler="tcp://127.0.0.1:9",
                     progress=False)


def test_a_lost_worker_is_retried_not_lost(tmp_path):
    import os
    import signal
    import threading
    import time

    root = tmp_path / "root"
    write_dataset(root, per_split={"train": 0, "test": 4}, classes=["bed", "chair", "desk", "sofa"])
    classes, entries = scan(root, "test")
    s = DataSpec(shard_size=4)
    local = render_split(root, entries, classes, tmp_path / "local", "test", s, jobs=1, progress=False)
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, host="127.0.0.1",
                                  dashboard_address=None) as cluster:
        out = tmp_path / "dask"
        result = {}
        t = threading.Thread(target=lambda: result.update(m=render_split(
            root, entries, classes, out, "test", s, scheduler=cluster.scheduler_address, progress=False)))
        t.start()
        with distributed.Client(cluster.scheduler_address) as client:
            deadline = time.time() + 120
            while time.time() < deadline and not list(out.glob("objects-*.parquet")):
                time.sleep(0.05)
            pids = client.run(os.getpid)
            unfinished = not (out / "manifest.json").exists()
            os.kill(next(iter(pids.values())), signal.SIGKILL)  # one worker dies mid-run
        t.join(timeout=300)
    assert unfinished, "the build finished before the worker was killed; the test proves nothing"
    assert result["m"] == local
    assert files(out) == files(tmp_path / "local")
