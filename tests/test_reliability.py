"""Bad input among good, crashes mid-run, property-based tests."""

import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from pipeline import MeshError, find_peaks, image_entropy, parse_off
from pipeline.data.synthetic import write_dataset


TRI = b"OFF\n3 1 0\n0 0 0\n1 0 0\n0 1 0\n3 0 1 2\n"
CORPUS = {
    "truncated": (b"OFF\n8 12 0\n0 0 0\n1 0 0\n", "truncated"),
    "wrong_counts": (b"OFF\n3 5 0\n0 0 0\n1 0 0\n0 1 0\n3 0 1 2\n", "truncated"),
    "non_numeric": (b"OFF\n3 1 0\n0 zero 0\n1 0 0\n0 1 0\n3 0 1 2\n", "three numbers"),
    "nan_vertex": (b"OFF\n3 1 0\nnan 0 0\n1 0 0\n0 1 0\n3 0 1 2\n", "non-finite"),
    "inf_vertex": (b"OFF\n3 1 0\n0 inf 0\n1 0 0\n0 1 0\n3 0 1 2\n", "non-finite"),
    "index_out_of_range": (b"OFF\n3 1 0\n0 0 0\n1 0 0\n0 1 0\n3 0 1 3\n", "out of range"),
    "empty": (b"", "missing OFF header"),
    "no_faces": (b"OFF\n3 0 0\n0 0 0\n1 0 0\n0 1 0\n", "empty mesh"),
    "degenerate_triangle": (b"OFF\n3 1 0\n0 0 0\n1 1 1\n2 2 2\n3 0 1 2\n", "zero surface area"),
    "zero_extent": (b"OFF\n3 1 0\n5 5 5\n5 5 5\n5 5 5\n3 0 1 2\n", "zero extent"),
    "billions": (b"OFF\n4000000000 4000000000 0\n0 0 0\n", "truncated"),
    "garbage": (os.urandom(0) + bytes(range(256)) * 8, "binary"),
}


def make_corpus(root):
    d = root / "chair" / "test"
    for name, (data, _) in CORPUS.items():
        (d / f"bad_{name}.off").write_bytes(data)
    (d / "bad_directory.off").mkdir()  # unreadable as a file
    os.symlink(d / "bad_loop_b.off", d / "bad_loop_a.off")
    os.symlink(d / "bad_loop_a.off", d / "bad_loop_b.off")
    try:
        (d / os.fsdecode(b"bad_latin1_\xe9.off")).write_bytes(TRI)
    except (OSError, UnicodeError):  # a file system that refuses such names
        pass


def test_bad_input_corpus_is_rejected_with_reasons_and_the_rest_is_built(tmp_path):
    root = tmp_path / "root"
    write_dataset(root, per_split={"train": 0, "test": 2}, classes=["chair", "table"])
    make_corpus(root)
    out = tmp_path / "out"
    cmd = [sys.executable, "-m", "pipeline", "render", "--split", "test", "--root", str(root), "--out", str(out),
           "--jobs", "2", "-q", "--params", str(tmp_path / "none.yaml")]
    r = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    import json

    m = json.loads((out / "test" / "manifest.json").read_text())
    reasons = {x["object_id"]: x["reason"] for x in m["rejects"]}
    for name, (_, why) in CORPUS.items():
        assert why in reasons[f"bad_{name}"], (name, reasons.get(f"bad_{name}"))
    assert "cannot read" in reasons["bad_directory"]
    assert "cannot read" in reasons["bad_loop_a"] and "cannot read" in reasons["bad_loop_b"]
    latin = [k for k in reasons if k.startswith("bad_latin1_")]
    if latin:
        assert "UTF-8" in reasons[latin[0]]
    assert m["counts"]["objects"] == 4  # the four good meshes
    assert subprocess.run(cmd + ["--strict"], capture_output=True, timeout=300).returncode == 2
    assert subprocess.run([sys.executable, "-m", "pipeline", "verify", str(out)], capture_output=True).returncode == 0


def _render_cmd(root, out, tmp_path):
    params = tmp_path / "params.yaml"
    params.write_text("render:\n  shard_size: 2\n")
    return [sys.executable, "-m", "pipeline", "render", "--split", "test", "--root", str(root), "--out", str(out),
            "--jobs", "1", "-q", "--params", str(params)]


def test_sigkill_at_any_moment_then_rerun_gives_the_uninterrupted_bytes(tmp_path):
    root = tmp_path / "root"
    write_dataset(root, per_split={"train": 0, "test": 3}, classes=["bed", "chair", "desk", "sofa"])
    clean = tmp_path / "clean"
    subprocess.run(_render_cmd(root, clean, tmp_path), check=True, timeout=300)
    want = {p.name: p.read_bytes() for p in (clean / "test").iterdir()}
    assert len(want) == 2 + 2 * 6   # manifest, card, 6 shard pairs
    # kill before any output, just after the first shard file lands, and mid-way
    for when in ("start", 1, 5):
        out = tmp_path / f"killed-{when}"
        split = out / "test"
        proc = subprocess.Popen(_render_cmd(root, out, tmp_path), stdout=subprocess.DEVNULL,
                                stderr=subprocess.DEVNULL)
        deadline = time.time() + 120
        while time.time() < deadline and proc.poll() is None:
            n = len(list(split.glob("*.parquet"))) if split.exists() else 0
            if when == "start" and time.time() > deadline - 119.5 or when != "start" and n >= when:
                break
            time.sleep(0.005)
        proc.send_signal(signal.SIGKILL)
        proc.wait()
        if split.exists() and not (split / "manifest.json").exists():
            # nothing a reader could take for a finished split
            from pipeline.core.errors import DatasetError
            from pipeline.data.shards import SplitReader

            with pytest.raises(DatasetError):
                SplitReader(split)
        subprocess.run(_render_cmd(root, out, tmp_path), check=True, timeout=300)
        got = {p.name: p.read_bytes() for p in split.iterdir()}
        assert got == want, f"killed at {when}"


# ---------------------------------------------------------------- properties
@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.binary(max_size=300))
def test_off_parser_raises_only_mesh_error_on_any_bytes(data):
    try:
        parse_off(b"OFF\n" + data)
        parse_off(data)
    except MeshError:
        pass


off_line = st.lists(st.one_of(st.integers(-5, 10 ** 20).map(str), st.floats(allow_nan=True).map(repr),
                              st.sampled_from(["nan", "inf", "-", "3", "#", "OFF", ""])), max_size=6).map(" ".join)


@settings(max_examples=300, deadline=None)
@given(st.lists(off_line, max_size=12))
def test_off_parser_raises_only_mesh_error_on_token_soup(lines):
    from pipeline.geometry.meshio import validate

    try:
        v, f = parse_off(("OFF\n" + "\n".join(lines)).encode())
        validate(v, f)
    except MeshError:
        pass


@settings(max_examples=200, deadline=None)
@given(st.integers(1, 40), st.integers(1, 40), st.integers(0, 2 ** 32 - 1))
def test_entropy_bounds_and_pixel_order_invariance(h, w, seed):
    rng = np.random.default_rng(seed)
    img = rng.integers(0, rng.integers(1, 257), (h, w)).astype(np.uint8)
    e = image_entropy(img)
    assert 0.0 <= e <= min(8.0, np.log2(h * w)) + 1e-9
    shuffled = rng.permutation(img.ravel()).reshape(w, h)
    assert np.isclose(image_entropy(shuffled), e, atol=1e-12)


@settings(max_examples=200, deadline=None)
@given(st.integers(1, 6), st.integers(1, 13), st.integers(0, 2 ** 32 - 1), st.integers(1, 5))
def test_peak_finder_properties(n_r, n_a, seed, levels):
    rng = np.random.default_rng(seed)
    m = rng.integers(0, levels, (n_r, n_a)).astype(float)  # few levels: many plateaus
    peaks = find_peaks(m)
    assert peaks, "every map has at least one peak (its maximum)"
    assert m[peaks[0]] == m.max()
    vals = [m[p] for p in peaks]
    assert vals == sorted(vals, reverse=True)
    assert len(set(peaks)) == len(peaks)
    # rolling the map in azimuth rolls the peaks (wrap-around is seamless)
    rolled = find_peaks(np.roll(m, 1, axis=1))
    assert sorted(m[p] for p in peaks) == sorted(np.roll(m, 1, axis=1)[p] for p in rolled)
    assert len(rolled) == len(peaks)


def test_a_manifest_mesh_is_read_only_as_it_was_when_the_manifest_was_made(modelnet10, tmp_path):
    """One reader serves the render, the turned grids and the points export: the bytes the
    manifest's sha256 names, else a clear error naming the file (and a reject in the render)."""
    import hashlib
    import shutil

    from pipeline.config import DataSpec
    from pipeline.core.errors import DatasetError, SourceChangedError
    from pipeline.data.dataset import read_manifest_mesh
    from pipeline.data.tasks import process_entry
    from pipeline.geometry.meshio import load_mesh
    from pipeline.learn.turns import turn_grids

    src = sorted(modelnet10.glob("chair/test/*.off"))[0]
    (tmp_path / "chair").mkdir()
    shutil.copy(src, tmp_path / "chair" / src.name)
    rel = f"chair/{src.name}"
    sha = hashlib.sha256(src.read_bytes()).hexdigest()
    path, v, f = read_manifest_mesh(tmp_path, rel, sha)
    v0, f0 = load_mesh(src)
    assert path == tmp_path / rel and np.array_equal(v, v0) and np.array_equal(f, f0)
    with pytest.raises(DatasetError, match="not relative"):
        read_manifest_mesh(tmp_path, "../" + rel, sha)
    (tmp_path / rel).write_bytes(src.read_bytes() + b"\n")   # the file changed after the manifest
    with pytest.raises(SourceChangedError, match=f"{src.name}: the mesh changed since the manifest"):
        read_manifest_mesh(tmp_path, rel, sha)
    entry = {"object_id": "chair_x", "class_name": "chair", "label": 0, "split": "test", "path": rel, "sha256": sha}
    spec = DataSpec()
    reject = process_entry(str(tmp_path), entry, spec)
    assert reject.reason == "file changed since the manifest was made (sha256 differs)"
    with pytest.raises(SourceChangedError, match=src.name):
        turn_grids(tmp_path, [entry], spec, tmp_path / "turns", jobs=1, progress=False, log=lambda *_: None)
    assert not any((tmp_path / "turns").rglob("*.npz"))       # nothing cached for it
