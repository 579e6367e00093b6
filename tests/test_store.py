"""Output to object storage, against a real S3-compatible server started here (moto's)."""

import json
import os
import re
import shutil
import signal
import subprocess
import sys
import time

import pytest
import yaml

moto_server = pytest.importorskip("moto.server", reason="moto[server] is not installed")
pytest.importorskip("s3fs", reason="s3fs is not installed")

from typer.testing import CliRunner  # noqa: E402

from pipeline.cli import app  # noqa: E402
from pipeline.data.store import fetch, open_store, staging_dir  # noqa: E402
from pipeline.data.synthetic import write_dataset  # noqa: E402

from .conftest import ROOT  # noqa: E402
from .faultproxy import FAULTS, FaultProxy  # noqa: E402


def files(d):
    return {p.name: p.read_bytes() for p in sorted(d.iterdir()) if p.is_file()}


@pytest.fixture(scope="module")
def s3():
    server = moto_server.ThreadedMotoServer(ip_address="127.0.0.1", port=0, verbose=False)
    server.start()
    host, port = server.get_host_and_port()
    env = {"AWS_ACCESS_KEY_ID": "testing", "AWS_SECRET_ACCESS_KEY": "testing", "AWS_DEFAULT_REGION": "us-east-1",
           "FSSPEC_S3_ENDPOINT_URL": f"http://{host}:{port}", "AWS_ENDPOINT_URL": f"http://{host}:{port}"}
    old = {k: os.environ.get(k) for k in env}
    os.environ.update(env)
    fs, _ = open_store("s3://more-data")
    fs.mkdir("more-data")
    yield {**env, "fs": fs}
    for k, v in old.items():
        if v is None:
            os.environ.pop(k, None)
        else:
            os.environ[k] = v
    server.stop()


@pytest.fixture(scope="module")
def data(tmp_path_factory):
    d = tmp_path_factory.mktemp("store")
    write_dataset(d / "root", per_split={"train": 0, "test": 3}, classes=["bed", "chair", "table"])
    (d / "params.yaml").write_text(yaml.safe_dump({"views": {"image_size": 48}, "render": {"shard_size": 2}}))
    return d


def render(data, out, *more):
    return ["render", "--split", "test", "--root", str(data / "root"), "--out", str(out), "--params",
            str(data / "params.yaml"), "--jobs", "1", "-q", *more]


@pytest.fixture(scope="module")
def local(data):
    r = CliRunner().invoke(app, render(data, data / "local"))
    assert r.exit_code == 0, r.output
    return data / "local"


def test_a_build_to_s3_verifies_and_equals_a_local_build(s3, data, local, monkeypatch):
    monkeypatch.chdir(data)
    r = CliRunner().invoke(app, render(data, "s3://more-data/ds"))
    assert r.exit_code == 0, r.output
    fs = s3["fs"]
    assert fs.exists("more-data/ds/test/manifest.json") and fs.exists("more-data/ds/README.md")
    r = CliRunner().invoke(app, ["verify", "s3://more-data/ds"])
    assert r.exit_code == 0 and "s3://more-data/ds/test: ok (9 objects" in r.output, r.output
    copy = fetch("s3://more-data/ds/test", data / "copy")
    assert files(copy) == files(local / "test")
    # the export reads from the store and writes to it, manifest last
    r = CliRunner().invoke(app, ["export", "s3://more-data/ds/test", "--out", "s3://more-data/wds/test", "-q"])
    assert r.exit_code == 0, r.output
    assert fs.exists("more-data/wds/test/manifest.json") and fs.exists("more-data/wds/test/test-00000-of-00005.tar.gz")


def test_consumers_read_the_store(s3, data, local, monkeypatch):
    monkeypatch.chdir(data)
    assert CliRunner().invoke(app, render(data, "s3://more-data/read")).exit_code == 0
    import datasets
    import duckdb

    # the store is the point here: not offline, even if another test imported datasets offline
    monkeypatch.setenv("HF_HUB_OFFLINE", "0")
    monkeypatch.setenv("HF_DATASETS_OFFLINE", "0")
    monkeypatch.setattr(datasets.config, "HF_HUB_OFFLINE", False)
    monkeypatch.setattr(datasets.config, "HF_DATASETS_OFFLINE", False)
    duckdb.register_filesystem(s3["fs"])
    n = duckdb.sql("SELECT count(*) FROM read_parquet('s3://more-data/read/test/views-*.parquet')").fetchall()[0][0]
    assert n == 9 * 60
    views = datasets.load_dataset("parquet", data_files={"test": "s3://more-data/read/test/views-*.parquet"},
                                  split="test", cache_dir=str(data / "hf"))
    assert len(views) == 9 * 60 and views[0]["view"] == 0


def store_env(s3):
    return {**os.environ, **{k: v for k, v in s3.items() if k != "fs"}, "PYTHONPATH": str(ROOT)}


def cli(s3, *args, cwd):
    """``more-data ARGS`` in a process of its own (its workers start with the store's credentials)."""
    return subprocess.run([sys.executable, "-m", "pipeline", *args], cwd=cwd, env=store_env(s3),
                          capture_output=True, text=True)


def test_workers_write_their_shards_straight_to_the_store(s3, data, local, tmp_path):
    url = "s3://more-data/tasks"
    r = cli(s3, *render(data, url, "--write-shards", "workers", "--jobs", "2"), cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    staged = staging_dir(f"{url}/test", tmp_path / ".cache" / "staging")
    assert not list(staged.glob("*.parquet")), "the driver wrote shards: the workers should have"
    assert len(list((staged / f".shards-{json.loads((staged / 'manifest.json').read_text())['config']}")
                    .glob("*.json"))) == 5          # a record per shard, from the workers' tasks
    copy = fetch(f"{url}/test", tmp_path / "copy")
    assert files(copy) == files(local / "test")
    r = CliRunner().invoke(app, ["verify", url])
    assert r.exit_code == 0 and "ok (9 objects" in r.output, r.output
    # the staging folder lost: the store's shards of this build are read back, not rendered again
    shutil.rmtree(staged)
    r = cli(s3, *render(data, url, "--write-shards", "workers", "--jobs", "2"), cwd=tmp_path)
    assert r.returncode == 0 and "0 objects rendered" in r.stderr and "9 in shards kept" in r.stderr, r.stderr
    assert files(fetch(f"{url}/test", tmp_path / "copy-2")) == files(local / "test")


def test_a_store_shard_of_another_build_is_not_taken_for_this_one(s3, data, local, monkeypatch):
    """Same names and sizes, other metadata: uploaded again, not skipped."""
    monkeypatch.chdir(data)
    url = "s3://more-data/other"
    assert CliRunner().invoke(app, render(data, url)).exit_code == 0
    fs = s3["fs"]
    name = "views-00000-of-00005.parquet"
    mine = (local / "test" / name).read_bytes()
    config = json.loads((local / "test" / "manifest.json").read_text())["config"]
    other = mine.replace(f'"config": "{config}"'.encode(), f'"config": "{"0" * 16}"'.encode())
    assert other != mine and len(other) == len(mine)    # the same name and size, another build's metadata
    with fs.open(f"more-data/other/test/{name}", "wb") as f:
        f.write(other)
    from pipeline.data.store import SplitUpload

    up = SplitUpload(f"{url}/test")
    assert not up.holds(local / "test" / name) and up.holds(local / "test" / "objects-00000-of-00005.parquet")
    assert CliRunner().invoke(app, render(data, url, "--write-shards", "workers")).exit_code == 0
    assert files(fetch(f"{url}/test", data / "other-copy")) == files(local / "test")


@pytest.mark.parametrize("writer", ["driver", "workers"])
def test_a_killed_build_to_s3_leaves_no_manifest_and_resumes(s3, data, local, tmp_path, writer):
    fs, url = s3["fs"], f"s3://more-data/killed-{writer}"
    # a finished build of other params there first: its manifest must go before any shard is replaced
    (tmp_path / "other.yaml").write_text(yaml.safe_dump({"views": {"image_size": 32}, "render": {"shard_size": 2}}))
    other = [str(tmp_path / "other.yaml") if x == str(data / "params.yaml") else x for x in render(data, url)]
    assert cli(s3, *other, cwd=tmp_path).returncode == 0
    assert fs.exists(f"{url[5:]}/test/manifest.json")
    first = f"{url[5:]}/test/views-00000-of-00005.parquet"
    fs.rm_file(first)
    args = render(data, url, "--write-shards", writer)
    p = subprocess.Popen([sys.executable, "-m", "pipeline", *args], cwd=tmp_path, env=store_env(s3),
                         stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.time() + 120
    while time.time() < deadline and not fs.exists(first):
        fs.invalidate_cache()
        if p.poll() is not None:
            break
        time.sleep(0.02)
    fs.invalidate_cache()
    finished = fs.exists(f"{url[5:]}/test/manifest.json")
    p.send_signal(signal.SIGKILL)
    p.wait()
    if finished:
        pytest.skip("the build finished before it could be killed")
    assert not fs.exists(f"{url[5:]}/test/manifest.json")   # unfinished, and says so
    r = cli(s3, *args, cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    kept = int(re.search(r"(\d+) in shards kept", r.stderr).group(1))
    assert kept >= 2, r.stderr   # the shard the killed run finished is not redone
    copy = fetch(f"{url}/test", tmp_path / "copy")
    assert files(copy) == files(local / "test")


def test_a_dvc_remote_on_the_store_pushes_and_imports(s3, data, local, tmp_path):
    if shutil.which("git") is None:
        pytest.skip("git is not installed")
    pytest.importorskip("dvc_s3", reason="dvc-s3 is not installed")
    env = {**os.environ, "GIT_AUTHOR_NAME": "t", "GIT_AUTHOR_EMAIL": "t@t", "GIT_COMMITTER_NAME": "t",
           "GIT_COMMITTER_EMAIL": "t@t", "DVC_NO_ANALYTICS": "1"}

    def sh(*cmd, cwd):
        r = subprocess.run(cmd, cwd=cwd, env=env, capture_output=True, text=True)
        assert r.returncode == 0, f"{' '.join(cmd)}:\n{r.stdout}\n{r.stderr}"

    producer, consumer = tmp_path / "producer", tmp_path / "consumer"
    for repo in (producer, consumer):
        repo.mkdir()
        sh("git", "init", "-q", cwd=repo)
        sh("dvc", "init", "-q", cwd=repo)
    shutil.copytree(local / "test", producer / "shards" / "test")
    sh("dvc", "add", "shards/test", cwd=producer)
    sh("dvc", "remote", "add", "-d", "store", "s3://more-data/dvc", cwd=producer)
    sh("dvc", "remote", "modify", "store", "endpointurl", s3["FSSPEC_S3_ENDPOINT_URL"], cwd=producer)
    sh("git", "add", "-A", cwd=producer)
    sh("git", "commit", "-qm", "shards", cwd=producer)
    sh("dvc", "push", cwd=producer)
    assert s3["fs"].ls("more-data/dvc")
    shutil.rmtree(producer / ".dvc" / "cache")          # the import must come from the store
    sh("dvc", "import", str(producer), "shards/test", "-o", "imported", cwd=consumer)
    assert files(consumer / "imported") == files(local / "test")


# ---------------------------------------------------------------- a store that fails
def through(s3, proxy, **settings):
    """The store's environment with the endpoint behind ``proxy`` and short timeouts."""
    env = {k: v for k, v in s3.items() if k != "fs"}
    config = {"read_timeout": 1, "connect_timeout": 1, **settings}
    env.update(FSSPEC_S3_ENDPOINT_URL=proxy.url, AWS_ENDPOINT_URL=proxy.url, FSSPEC_S3_CONFIG_KWARGS=json.dumps(config))
    return {**env, "fs": s3["fs"]}


@pytest.mark.parametrize("writer", ["driver", "workers"])
@pytest.mark.parametrize("fault", FAULTS)
def test_a_build_through_a_failing_store_retries_and_equals_a_clean_build(s3, data, local, tmp_path, writer, fault):
    # each stall costs the read timeout and each 503 a backoff: fewer of those
    rate = {"stall": 0.08, "slowdown": 0.12}.get(fault, 0.2)
    proxy = FaultProxy(s3["AWS_ENDPOINT_URL"], faults=[fault], rate=rate, seed=7, stall_s=1.5)
    try:
        url = f"s3://more-data/faults-{fault}-{writer}"
        r = cli(through(s3, proxy), *render(data, url, "--write-shards", writer), cwd=tmp_path)
    finally:
        proxy.close()
    assert r.returncode == 0, r.stderr[-3000:]
    assert proxy.injected[fault] >= 2, (proxy.injected, proxy.requests)   # the faults did happen
    print(f"{fault}, {writer}: {proxy.injected[fault]} faults in {proxy.requests} requests")
    assert files(fetch(f"{url}/test", tmp_path / "copy")) == files(local / "test")


@pytest.mark.parametrize("writer", ["driver", "workers"])
def test_faults_past_the_retries_stop_the_build_cleanly_and_a_rerun_resumes(s3, data, local, tmp_path, writer):
    fs, url = s3["fs"], f"s3://more-data/budget-{writer}"
    name = "views-00001-of-00005.parquet"
    proxy = FaultProxy(s3["AWS_ENDPOINT_URL"], faults=["slowdown"], rate=0.0, target=name)
    try:
        r = cli(through(s3, proxy, retries={"max_attempts": 1}),
                *render(data, url, "--write-shards", writer), cwd=tmp_path)
    finally:
        proxy.close()
    assert r.returncode != 0
    assert f"{url}/test/{name}: upload failed" in r.stderr, r.stderr[-3000:]   # the store and the object
    assert "SlowDown" in r.stderr or "Service Unavailable" in r.stderr, r.stderr[-3000:]   # and why
    fs.invalidate_cache()
    assert not fs.exists(f"{url[5:]}/test/{name}")            # nothing half there under the name
    assert not fs.exists(f"{url[5:]}/test/manifest.json")     # unfinished, and says so
    assert fs.exists(f"{url[5:]}/test/views-00000-of-00005.parquet")
    bucket = fs.split_path(url)[0]
    assert not fs.call_s3("list_multipart_uploads", Bucket=bucket).get("Uploads")   # none left open
    r = cli(s3, *render(data, url, "--write-shards", writer), cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    assert int(re.search(r"(\d+) in shards kept", r.stderr).group(1)) >= 2, r.stderr   # not redone
    assert files(fetch(f"{url}/test", tmp_path / "copy")) == files(local / "test")


def test_verify_on_the_store_finds_a_missing_and_a_corrupted_object(s3, data, local, monkeypatch):
    monkeypatch.chdir(data)
    url = "s3://more-data/damaged"
    assert CliRunner().invoke(app, render(data, url)).exit_code == 0
    fs = s3["fs"]
    fs.rm_file(f"{url[5:]}/test/objects-00002-of-00005.parquet")
    blob = bytearray(fs.cat_file(f"{url[5:]}/test/views-00003-of-00005.parquet"))
    blob[len(blob) // 2] ^= 0xFF
    fs.pipe_file(f"{url[5:]}/test/views-00003-of-00005.parquet", bytes(blob))
    r = CliRunner().invoke(app, ["verify", "--quick", f"{url}/test"])
    assert r.exit_code == 1, r.output
    assert f"{url}/test/objects-00002-of-00005.parquet" in r.output, r.output
    assert f"{url}/test/views-00003-of-00005.parquet: sha256 differs" in r.output, r.output
