"""Exact resume: every training stage killed after an epoch and started again writes the
same bytes as a run never stopped; without the random streams restored it does not."""

import hashlib
import os
import signal
import subprocess
import sys
from dataclasses import replace

import pytest

torch = pytest.importorskip("torch", reason="the train extra (torch, torchvision) is not installed")

from pipeline.config import ClassifierConfig, EntropyConfig, UtilityLabelConfig  # noqa: E402
from pipeline.learn import rngstate  # noqa: E402
from pipeline.learn.crossfit import train_utility, utility_labels  # noqa: E402
from pipeline.learn.train import train_classifier, train_entropy  # noqa: E402

from .conftest import ROOT, synthetic_shards  # noqa: E402

# dropout on, more than one epoch after the kill: every random stream matters
ENTROPY = EntropyConfig(epochs=3, batch=4, lr=1e-3, filters=4, hidden=32, conv_dropout=0.25, fc_dropout=0.5,
                        workers=0)
CLASSIFIER = ClassifierConfig(backbone="convnet", width=8, epochs=3, input_size=32, batch=16, lr=1e-3,
                              precision="fp32", aug_shift=0.1, aug_erase=0.5, views_per_object=12)
FOLDS = UtilityLabelConfig(folds=2, epochs=3, input_size=32)


@pytest.fixture(scope="module")
def shards(tmp_path_factory):
    return synthetic_shards(tmp_path_factory, {"train": 4, "test": 1}, image_size=48)


class Killed(BaseException):
    """Stands for a SIGKILL right after an epoch's checkpoint (in-process, to keep it fast)."""


def killed_after(epoch: int):
    def log(msg: str):
        if f" epoch {epoch}/" in msg:
            raise Killed
    return log


def digest(path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def outputs(folder) -> dict:
    return {p.name: digest(p) for p in sorted(folder.iterdir()) if p.is_file()}


TRAINERS = {
    "entropy": lambda s, out, ck, log: train_entropy(s / "train", s / "test", out, ENTROPY, checkpoint=ck, log=log),
    "classifier": lambda s, out, ck, log: train_classifier(s / "train", s / "test", out, CLASSIFIER, checkpoint=ck,
                                                           cache_dir=s.parent / "views", log=log),
    "fraction": lambda s, out, ck, log: train_classifier(s / "train", s / "test", out,
                                                         replace(CLASSIFIER, train_fraction=0.5), checkpoint=ck,
                                                         cache_dir=s.parent / "views", log=log),
}


def run_interrupted(train, shards, out, ck, kill_epoch: int):
    with pytest.raises(Killed):
        train(shards, out, ck, killed_after(kill_epoch))
    assert ck.is_file()
    said = []
    train(shards, out, ck, said.append)
    assert any(f"resuming after epoch {kill_epoch}" in line for line in said), said


@pytest.mark.parametrize("kind", sorted(TRAINERS))
def test_a_training_killed_after_an_epoch_resumes_to_the_same_bytes(shards, tmp_path, kind):
    train = TRAINERS[kind]
    train(shards, tmp_path / "whole", tmp_path / "whole.pt", lambda m: None)
    whole = outputs(tmp_path / "whole")
    for kill_epoch in (1, 2):
        out = tmp_path / f"killed{kill_epoch}"
        run_interrupted(train, shards, out, tmp_path / f"killed{kill_epoch}.pt", kill_epoch)
        assert outputs(out) == whole, f"killed after epoch {kill_epoch}"


def test_without_the_random_streams_restored_a_resumed_run_differs(shards, tmp_path, monkeypatch):
    """The negative control: the same kill and resume, the checkpoint's random streams ignored."""
    train = TRAINERS["entropy"]
    train(shards, tmp_path / "whole", tmp_path / "whole.pt", lambda m: None)
    monkeypatch.setattr(rngstate, "restore", lambda state: None)
    run_interrupted(train, shards, tmp_path / "killed", tmp_path / "killed.pt", 1)
    assert digest(tmp_path / "killed" / "model.pt") != digest(tmp_path / "whole" / "model.pt")


def test_the_utility_folds_and_model_resume_to_the_same_bytes(shards, tmp_path):
    def labels(out, ck, log):
        return utility_labels(shards / "train", out, CLASSIFIER, FOLDS, checkpoints=ck,
                              cache_dir=shards.parent / "views", log=log)

    labels(tmp_path / "whole", tmp_path / "ck-whole", lambda m: None)
    with pytest.raises(Killed):   # the second fold's classifier killed after its second epoch
        seen = []

        def log(msg):
            seen.append(msg)
            if "fold 1/2 labelled" in " ".join(seen) and " epoch 2/" in msg:
                raise Killed
        labels(tmp_path / "killed", tmp_path / "ck-killed", log)
    labels(tmp_path / "killed", tmp_path / "ck-killed", lambda m: None)
    for k in (0, 1):
        assert outputs(tmp_path / "killed" / "folds" / str(k)) == outputs(tmp_path / "whole" / "folds" / str(k))
    assert digest(tmp_path / "killed" / "labels.parquet") == digest(tmp_path / "whole" / "labels.parquet")

    def utility(_shards, out, ck, log):
        return train_utility(shards / "train", tmp_path / "whole" / "labels.parquet", out, ENTROPY, checkpoint=ck,
                             log=log)

    utility(shards, tmp_path / "u-whole", tmp_path / "u-whole.pt", lambda m: None)
    run_interrupted(utility, shards, tmp_path / "u-killed", tmp_path / "u-killed.pt", 2)
    assert outputs(tmp_path / "u-killed") == outputs(tmp_path / "u-whole")


KILL_SCRIPT = """
import os, signal, sys
from pipeline.config import EntropyConfig
from pipeline.learn.train import train_entropy
cfg = EntropyConfig(epochs=3, batch=4, lr=1e-3, filters=4, hidden=32, workers=0)
kill = int(sys.argv[4])
def log(msg):
    if kill and f" epoch {kill}/" in msg:
        os.kill(os.getpid(), signal.SIGKILL)
train_entropy(sys.argv[1], sys.argv[2], sys.argv[3], cfg, checkpoint=sys.argv[3] + ".pt", log=log)
"""


def test_a_real_sigkill_after_an_epoch_resumes_to_the_same_bytes(shards, tmp_path):
    """A process killed with SIGKILL right after its first epoch's checkpoint, then started again."""
    def run(out, kill):
        return subprocess.run([sys.executable, "-c", KILL_SCRIPT, str(shards / "train"), str(shards / "test"),
                               str(out), str(kill)], cwd=ROOT, capture_output=True, text=True,
                              env={**os.environ, "PYTHONPATH": str(ROOT)})

    assert run(tmp_path / "whole", 0).returncode == 0
    r = run(tmp_path / "killed", 1)
    assert r.returncode == -signal.SIGKILL, r.stderr
    assert not (tmp_path / "killed" / "model.pt").exists()
    r = run(tmp_path / "killed", 0)
    assert r.returncode == 0, r.stderr
    assert outputs(tmp_path / "killed") == outputs(tmp_path / "whole")
