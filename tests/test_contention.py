"""Two writers on one split, heavy meshes, a full disk (issue: contention and heavy input)."""

import errno
import json
import os
import shutil
import signal
import subprocess
import sys
import threading
import time

import numpy as np
import pytest

from pipeline.data.build import render_split
from pipeline.data.plan import solo_entries
from pipeline.config import DataSpec
from pipeline.data.dataset import scan
from pipeline.core.errors import DiskFullError
from pipeline.data.lock import LOCK_NAME, SplitLocked, split_lock
from pipeline.geometry.rig import Rig
from pipeline.data.shards import read_shard_meta
from pipeline.data.synthetic import write_dataset
from pipeline.data.verify import verify_split

from .conftest import sample_files

SPEC = DataSpec(shard_size=3, rig=Rig(image_size=96))


def files_bytes(d):
    return {p.name: p.read_bytes() for p in sorted(d.iterdir()) if p.is_file()}


@pytest.fixture(scope="module")
def root(tmp_path_factory):
    r = tmp_path_factory.mktemp("root")
    write_dataset(r, per_split={"train": 0, "test": 3}, classes=["bed", "chair", "desk", "sofa"])
    return r


@pytest.fixture(scope="module")
def clean(root, tmp_path_factory):
    """The uninterrupted build every other run must match, byte for byte."""
    out = tmp_path_factory.mktemp("clean") / "test"
    classes, entries = scan(root, "test")
    render_split(root, entries, classes, out, "test", SPEC, jobs=1, progress=False)
    return files_bytes(out)


# ---------------------------------------------------------------- one writer per split
def test_a_held_lock_stops_a_second_writer_at_once_naming_the_holder(root, tmp_path):
    classes, entries = scan(root, "test")
    out = tmp_path / "test"
    with split_lock(out):
        t = time.perf_counter()
        with pytest.raises(SplitLocked, match=rf"another render \(pid {os.getpid()} .* is writing {out}"):
            render_split(root, entries, classes, out, "test", SPEC, jobs=1, progress=False)
        assert time.perf_counter() - t < 1
        assert json.loads((out / LOCK_NAME).read_text())["pid"] == os.getpid()
    assert not (out / LOCK_NAME).exists()   # released and removed


def _render(root, out, *extra):
    params = out.parent / "params.yaml"
    params.write_text("render:\n  shard_size: 3\nviews:\n  image_size: 96\n")
    return subprocess.Popen([sys.executable, "-m", "pipeline", "render", "--split", "test", "--root", str(root),
                             "--out", str(out), "--jobs", "1", "-q", "--no-card", "--params", str(params), *extra],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def _wait_for_lock(split, proc, timeout=60):
    deadline = time.time() + timeout
    while time.time() < deadline:
        try:
            if json.loads((split / LOCK_NAME).read_text())["pid"] == proc.pid:
                return
        except (OSError, ValueError, KeyError):
            pass
        assert proc.poll() is None, proc.stderr.read()
        time.sleep(0.01)
    raise AssertionError("the first render never took the lock")


def _first_line(stream, timeout=60):
    """The first line a running process writes to ``stream`` after the params file it read
    (the CLI's first line), or "" after ``timeout`` seconds."""
    lines = []

    def read():
        line = stream.readline()
        while line.startswith("params: "):
            line = stream.readline()
        lines.append(line)

    reader = threading.Thread(target=read, daemon=True)
    reader.start()
    reader.join(timeout)
    return lines[0] if lines else ""


def test_second_render_started_during_the_first_stops_or_waits(root, clean, tmp_path):
    out = tmp_path / "out"
    first = _render(root, out)
    _wait_for_lock(out / "test", first)
    first.send_signal(signal.SIGSTOP)                # held (lock and all) until the queued render waits
    try:
        second = _render(root, out)                  # stops at once, naming the first
        _, err = second.communicate(timeout=60)
        assert second.returncode == 1
        assert f"another render (pid {first.pid}" in err and f"is writing {out / 'test'}" in err
        assert first.poll() is None, "the second render must not have disturbed the first"
        queued = _render(root, out, "--wait")         # waits, then resumes from the first's shards
        waiting = _first_line(queued.stderr)
        assert f"waiting for another render (pid {first.pid}" in waiting, waiting
        assert queued.poll() is None
    finally:
        first.send_signal(signal.SIGCONT)
    first.communicate(timeout=300)
    _, err = queued.communicate(timeout=300)
    assert first.returncode == 0 and queued.returncode == 0, err
    assert verify_split(out / "test") == []
    assert files_bytes(out / "test") == clean


def test_lock_of_a_killed_render_is_taken_over(root, clean, tmp_path):
    out = tmp_path / "out"
    first = _render(root, out)
    _wait_for_lock(out / "test", first)
    first.send_signal(signal.SIGKILL)
    first.wait()
    assert (out / "test" / LOCK_NAME).exists()       # left behind, but no longer locked
    again = _render(root, out)
    _, err = again.communicate(timeout=300)
    assert again.returncode == 0, err
    assert f"taking over the lock of another render (pid {first.pid}" in err
    assert files_bytes(out / "test") == clean


# ---------------------------------------------------------------- a full disk
def test_disk_full_stops_with_a_clear_error_keeps_what_is_done_and_resumes(root, clean, tmp_path, monkeypatch):
    import pipeline.core.fileio as fileio

    classes, entries = scan(root, "test")
    out = tmp_path / "test"
    calls = {"n": 0}
    real_fsync = os.fsync

    def fsync(fd):   # the 9th file written meets a full disk (after 1 shard and some partial objects)
        calls["n"] += 1
        if calls["n"] == 9:
            raise OSError(errno.ENOSPC, "No space left on device")
        real_fsync(fd)

    monkeypatch.setattr(fileio.os, "fsync", fsync)
    with pytest.raises(DiskFullError, match=rf"{out}: no space left on the device while writing .* free now\)"
                                            r"; about .* MB more are needed") as e:
        render_split(root, entries, classes, out, "test", SPEC, jobs=1, progress=False)
    assert e.value.need > 0
    monkeypatch.setattr(fileio.os, "fsync", real_fsync)
    assert not (out / "manifest.json").exists()
    assert not [p for p in out.rglob("*.tmp")]
    finished = [p for p in out.glob("*.parquet")]
    assert finished and all(read_shard_meta(p) is not None for p in finished)
    partial = list(out.glob(".partial-*/*.npz"))
    assert partial and all(np.load(p)["meta"] is not None for p in partial)
    render_split(root, entries, classes, out, "test", SPEC, jobs=1, progress=False)
    assert files_bytes(out) == clean


def _mount_tmpfs(path, size):
    path.mkdir(parents=True, exist_ok=True)
    r = subprocess.run(["mount", "-t", "tmpfs", "-o", f"size={size}", "tmpfs", str(path)], capture_output=True)
    return r.returncode == 0


def test_a_real_full_file_system(root, clean, tmp_path):
    if os.geteuid() != 0 or shutil.which("mount") is None:
        pytest.skip("mounting a small tmpfs needs root")
    disk = tmp_path / "disk"
    if not _mount_tmpfs(disk, "160k"):
        pytest.skip("this machine does not let us mount a tmpfs")
    try:
        out = disk / "out"
        r = _render(root, out)
        _, err = r.communicate(timeout=300)
        assert r.returncode == 1 and f"{out / 'test'}: no space left on the device" in err, err
        assert "more are needed" in err and not (out / "test" / "manifest.json").exists()
        subprocess.run(["mount", "-o", "remount,size=16m", str(disk)], check=True)
        r = _render(root, out)
        _, err = r.communicate(timeout=300)
        assert r.returncode == 0, err
        assert files_bytes(out / "test") == clean
    finally:
        subprocess.run(["umount", "-l", str(disk)], capture_output=True)


# ---------------------------------------------------------------- heavy meshes
def test_large_meshes_run_alone_and_the_bytes_do_not_change(root, clean, tmp_path):
    classes, entries = scan(root, "test")
    faces = sorted(e.n_faces for e in entries)
    limit = faces[len(faces) // 2]           # the larger half counts as "large" here
    missing = [(0, i, e.to_dict()) for i, e in enumerate(entries)]
    solo = solo_entries(missing, limit)
    assert solo and [m[2]["object_id"] for m in solo] == [e.object_id for e in entries if e.n_faces > limit]
    out = tmp_path / "test"
    render_split(root, entries, classes, out, "test", SPEC, jobs=2, progress=False, solo_faces=limit)
    assert files_bytes(out) == clean


def test_fast_off_path_equals_the_general_parser(monkeypatch):
    import pipeline.geometry.meshio as meshio

    files = sample_files("*/*/*.off")
    if not files:
        pytest.skip("real ModelNet sample not found")
    fast = 0
    for p in files:
        data = p.read_bytes()
        text = data.decode("ascii")
        got = meshio._parse_plain_off(text)
        with monkeypatch.context() as m:
            m.setattr(meshio, "_parse_plain_off", lambda _: None)
            want = meshio.parse_off(data, p)
        if got is not None:
            fast += 1
            assert np.array_equal(got[0], want[0]) and np.array_equal(got[1], want[1]), p
    assert fast >= len(files) // 2      # most ModelNet files take the fast path
    for bad in (b"OFF\n3 1 0\n0 0 0\n1 0 0\n0 1 0\n3 0 1 2 9\n", b"OFF\n3 1 0\n0 0 0\n1 0 0\n0 1 0\n4 0 1 2 0\n",
                b"OFF\n3 1\n0 0 0\n1 0 0\n0 1 0\n3 0 1 2.5\n", b"COFF\n3 1 0\n0 0 0\n1 0 0\n0 1 0\n3 0 1 2\n"):
        assert meshio._parse_plain_off(bad.decode()) is None      # left to the general parser
