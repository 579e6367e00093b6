"""The committed dvc.lock is what this code makes: the data stages of the embedded default,
rebuilt from nothing in a copy of the working tree, give the committed hashes."""

import os
import shutil
import subprocess
import sys

import pytest
import yaml

from .conftest import ROOT

# the stages whose bytes must not depend on the machine (docs/pipeline.md "Exact from nothing")
DATA_STAGES = ["synthesize", "prepare", "render@train", "render@test", "card", "verify"]


def outs(lock: dict, stage: str) -> list[dict]:
    entry = lock["stages"][stage]
    return [{k: o.get(k) for k in ("path", "md5", "size", "nfiles")}
            for o in entry.get("outs", []) + entry.get("metrics", [])]


def working_tree_copy(dest):
    """The tracked and not-ignored files of the working tree (so uncommitted code counts)."""
    names = subprocess.run(["git", "ls-files", "-co", "--exclude-standard", "-z"], cwd=ROOT, check=True,
                           capture_output=True).stdout.decode().split("\0")
    for name in filter(None, names):
        src = ROOT / name
        if src.is_file():
            (dest / name).parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(src, dest / name)
    subprocess.run(["git", "init", "-q"], cwd=dest, check=True)


def test_the_data_stages_rebuilt_from_nothing_give_the_committed_lock(tmp_path):
    if shutil.which("git") is None or not (ROOT / ".git").exists():
        pytest.skip("needs the project's git checkout")
    repo = tmp_path / "repo"
    working_tree_copy(repo)
    assert not (repo / ".cache").exists() and not (repo / "data" / "shards").exists()
    env = {**os.environ, "DVC_NO_ANALYTICS": "1", "PYTHONPATH": str(repo)}
    r = subprocess.run([sys.executable, "-m", "dvc", "repro", *DATA_STAGES], cwd=repo, env=env,
                       capture_output=True, text=True)
    assert r.returncode == 0, r.stdout[-3000:] + r.stderr[-3000:]
    committed = yaml.safe_load((ROOT / "dvc.lock").read_text())
    rebuilt = yaml.safe_load((repo / "dvc.lock").read_text())
    moved = {s: (outs(committed, s), outs(rebuilt, s)) for s in DATA_STAGES if outs(committed, s) != outs(rebuilt, s)}
    assert not moved, ("these data stages no longer give the committed dvc.lock (rerun `make repro` "
                       f"and commit its dvc.lock): {moved}")
