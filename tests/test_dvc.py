"""The DAG for real: dvc repro on a copy of this project, param changes, dvc import by a consumer."""

import json
import os
import shutil
import subprocess

import pytest
import yaml

from pipeline.data.fingerprint import RENDER_CODE
from pipeline.data.shards import SplitReader

from .conftest import ROOT

ENV = {**os.environ, "GIT_AUTHOR_NAME": "t", "GIT_AUTHOR_EMAIL": "t@t", "GIT_COMMITTER_NAME": "t",
       "GIT_COMMITTER_EMAIL": "t@t", "DVC_NO_ANALYTICS": "1"}


def sh(*cmd, cwd):
    r = subprocess.run(cmd, cwd=cwd, env=ENV, capture_output=True, text=True)
    assert r.returncode == 0, f"{' '.join(cmd)} failed:\n{r.stdout}\n{r.stderr}"
    return r.stdout


def set_params(repo, **changes):
    p = yaml.safe_load((repo / "params.yaml").read_text())
    for key, value in changes.items():
        section, name = key.split("__")
        p[section][name] = value
    (repo / "params.yaml").write_text(yaml.safe_dump(p))


def tiny_project(repo):
    """A copy of this project in ``repo`` with the params of a tiny run, reproduced from nothing."""
    for name in ("dvc.yaml", "params.yaml"):
        shutil.copy(ROOT / name, repo / name)
    for d in ("pipeline", "stages"):
        shutil.copytree(ROOT / d, repo / d, ignore=shutil.ignore_patterns("__pycache__"))
    (repo / ".gitignore").write_text("__pycache__/\n")
    sh("git", "init", "-q", cwd=repo)
    sh("dvc", "init", "-q", cwd=repo)
    set_params(repo, synthetic__train_per_class=1, synthetic__test_per_class=1, views__image_size=64,
               render__shard_size=4, train_entropy__epochs=1, train_entropy__batch=4,
               train_classifier__epochs=1, train_classifier__input_size=32, utility_labels__epochs=1,
               train_utility__epochs=1, train_utility__batch=4, train_shape__epochs=1, train_shape__batch=8,
               evaluate__max_objects=2, evaluate__rotations=[0, 6], evaluate__noise=[0.05],
               evaluate__continuous_turns=1, evaluate__curve_k=[1, 2])
    sh("dvc", "repro", cwd=repo)
    return repo


@pytest.fixture(scope="module")
def project(tmp_path_factory):
    if shutil.which("git") is None:
        pytest.skip("git is not installed")
    return tiny_project(tmp_path_factory.mktemp("project"))


def lock_outputs(repo) -> dict:
    """{stage: [(path, md5)]} of every output, metric and plot in the repo's dvc.lock."""
    lock = yaml.safe_load((repo / "dvc.lock").read_text())["stages"]
    return {s: sorted((o["path"], o["md5"]) for kind in ("outs", "metrics", "plots") for o in e.get(kind, []))
            for s, e in lock.items()}


def test_two_runs_from_nothing_give_the_same_bytes_at_every_stage(project, tmp_path):
    """Shards, card, models, metrics and plots' data: a second run from nothing (no caches, no
    checkpoints) writes every output of the DAG byte for byte as the first."""
    first = lock_outputs(project)
    assert len(first) == len(yaml.safe_load((project / "dvc.lock").read_text())["stages"]) >= 12
    second = lock_outputs(tiny_project(tmp_path))
    differ = {s: (first[s], second.get(s)) for s in first if first[s] != second.get(s)}
    assert not differ, differ


def changed_stages(repo):
    out = sh("dvc", "status", "--json", cwd=repo)
    return set(json.loads(out or "{}"))


def test_repro_builds_everything(project):
    for split, n in (("train", 10), ("test", 10)):
        r = SplitReader(project / "data" / "shards" / split)
        assert len(r) == n and r.manifest["params"]["image_size"] == 64
    metrics = json.loads((project / "data" / "metrics" / "dataset.json").read_text())
    assert metrics["test"]["problems"] == 0 and metrics["train"]["objects"] == 10
    shown = sh("dvc", "metrics", "show", "--json", cwd=project)
    assert "test_mae" in shown and "test_class_acc" in shown and "multi_view" in shown and "val_yaw_acc" in shown
    assert set(ev_shape := json.loads((project / "data" / "eval" / "metrics.json").read_text())["shape"]) >= {
        "shape", "views_all", "fused_all", "fused_adaptive", "maps"}, ev_shape
    ev = json.loads((project / "data" / "eval" / "metrics.json").read_text())
    assert "train_fraction" not in ev                      # Table 3 is a stage of its own
    t3 = json.loads((project / "data" / "table3" / "metrics.json").read_text())
    assert t3["ran"] is True
    assert set(t3["train_fraction"]) == set(t3["train_fraction_objects"]) == {"1", "0.3333", "0.1", "0.05"}
    full = json.loads((project / "data" / "models" / "classifier" / "metrics.json").read_text())
    assert t3["train_fraction"]["1"] == {"class_acc": full["test_class_acc"], "view_acc": full["test_view_acc"]}
    third = json.loads((project / "data" / "models" / "classifier-othird" / "metrics.json").read_text())
    assert t3["train_fraction_objects"]["0.3333"]["class_acc"] == third["test_class_acc"]
    assert (project / "data" / "table3" / "table3.png").read_bytes()[:4] == b"\x89PNG"
    views = {k: json.loads((project / "data" / "models" / f"classifier-{k}" / "metrics.json").read_text())
             for k in ("fthird", "ftwentieth", "othird")}
    assert views["fthird"]["subsample"] == "views" and views["othird"]["subsample"] == "objects"
    assert views["ftwentieth"]["train_views"] < views["fthird"]["train_views"]
    card = (project / "data" / "shards" / "README.md").read_text()   # the `card` stage
    assert "config_name: views" in card and "path: test/views-*.parquet" in card
    assert changed_stages(project) == set()


FRACTION_STAGES = {f"{stage}@{k}" for stage in ("train_fraction", "train_object_fraction")
                   for k in ("third", "tenth", "twentieth")}


def test_a_param_reruns_only_what_it_touches(project):
    set_params(project, render__jobs=1)  # how many workers never changes the data
    assert changed_stages(project) == set()
    set_params(project, views__yfov_deg=62.0)
    assert changed_stages(project) == {"render@train", "render@test"}
    set_params(project, views__yfov_deg=60.0)
    assert changed_stages(project) == set()
    set_params(project, train_entropy__lr=0.001)  # one model's knob: only that model
    assert changed_stages(project) == {"train_entropy"}
    set_params(project, train_entropy__lr=0.0005)
    set_params(project, evaluate__noise=[0.07])
    assert changed_stages(project) == {"evaluate"}
    set_params(project, evaluate__noise=[0.05])
    set_params(project, select__strategy="peaks")    # view selection: evaluation only
    assert changed_stages(project) == {"evaluate"}
    set_params(project, select__strategy="utility")
    set_params(project, frame__normalize="yaw")      # the frame shapes the data
    assert changed_stages(project) == {"render@train", "render@test"}
    set_params(project, frame__normalize="cube")
    set_params(project, train_classifier__train_fraction=0.5)
    assert changed_stages(project) == {"train_classifier"}
    set_params(project, train_classifier__train_fraction=1.0)
    set_params(project, train_classifier__subsample="objects")   # the fraction stages set their own
    assert changed_stages(project) == {"train_classifier"}
    set_params(project, train_classifier__subsample="views")
    set_params(project, train_classifier__lr=0.002)  # shared by the fraction and the fold models
    assert changed_stages(project) == {"train_classifier", "utility_labels"} | FRACTION_STAGES
    set_params(project, train_classifier__lr=0.001)
    set_params(project, train_classifier__epochs=2)  # the fold models have epochs of their own
    assert changed_stages(project) == {"train_classifier"} | FRACTION_STAGES
    set_params(project, train_classifier__epochs=1)
    set_params(project, fractions__tenth=0.2)        # one fraction: its two classifiers and Table 3
    assert changed_stages(project) == {"train_fraction@tenth", "train_object_fraction@tenth", "table3"}
    set_params(project, fractions__tenth=0.1)
    set_params(project, utility_labels__yaw_weight=0.25)
    assert changed_stages(project) == {"utility_labels"}
    set_params(project, utility_labels__yaw_weight=0.5)
    set_params(project, train_utility__lr=0.001)
    assert changed_stages(project) == {"train_utility"}
    set_params(project, train_utility__lr=0.0005)
    set_params(project, train_shape__width=4)
    assert changed_stages(project) == {"train_shape"}
    set_params(project, train_shape__width=8)
    set_params(project, train_shape__jobs=1)         # how many processes voxelize never changes the model
    assert changed_stages(project) == set()
    set_params(project, train_shape__jobs=0)
    set_params(project, select__shape_yaw=0.5)       # the prior's weights: evaluation only
    assert changed_stages(project) == {"evaluate"}
    set_params(project, select__shape_yaw=1.0)
    set_params(project, train_classifier__train_fraction=1.0)
    set_params(project, synthetic__seed=1)
    assert "synthesize" in changed_stages(project) and "render@test" not in changed_stages(project)
    set_params(project, synthetic__seed=0)


def test_render_stage_deps_hold_the_code_that_shapes_the_shards():
    stage = yaml.safe_load((ROOT / "dvc.yaml").read_text())["stages"]["render"]["do"]
    code = {d for d in stage["deps"] if d.startswith("pipeline/")}
    assert {f"pipeline/{m}" for m in RENDER_CODE} <= code     # the files whose hash is in the shards' config
    assert all((ROOT / "pipeline" / m).is_file() for m in RENDER_CODE)


def test_another_repository_imports_the_shards(project, tmp_path):
    remote = tmp_path / "remote"
    sh("dvc", "remote", "add", "-d", "local", str(remote), cwd=project)
    sh("git", "add", "-A", cwd=project)
    sh("git", "commit", "-qm", "dataset", cwd=project)
    sh("dvc", "push", "-q", cwd=project)
    consumer = tmp_path / "consumer"
    consumer.mkdir()
    sh("git", "init", "-q", cwd=consumer)
    sh("dvc", "init", "-q", cwd=consumer)
    (consumer / "shards").mkdir()
    sh("dvc", "import", str(project), "data/shards/test", "-o", "shards/test", cwd=consumer)
    assert (consumer / "shards" / "test.dvc").is_file()
    mine, theirs = SplitReader(project / "data/shards/test"), SplitReader(consumer / "shards/test")
    assert [o["object_id"] for o in theirs.objects()] == [o["object_id"] for o in mine.objects()]
    import pyarrow.parquet as pq

    t = pq.read_table(consumer / "shards/test" / theirs.manifest["shards"][0]["views"])
    assert t.num_rows == 4 * 60


def test_overrides_flatten_a_profile_into_dvc_sets(tmp_path):
    from pipeline.core.errors import DatasetError
    from pipeline.experiment import load_profile, overrides

    params = yaml.safe_load((ROOT / "params.yaml").read_text())
    prof = tmp_path / "p.yaml"
    prof.write_text("train_classifier:\n  backbone: convnet\n  weights: null\nevaluate:\n  rotations: [0, 6]\n")
    assert overrides(load_profile(prof, params)) == [
        "train_classifier.backbone=convnet", "train_classifier.weights=null", "evaluate.rotations=[0, 6]"]
    prof.write_text("train_classifier:\n  backbnoe: convnet\n")
    with pytest.raises(DatasetError, match="no key"):
        load_profile(prof, params)
    prof.write_text("nonsense:\n  a: 1\n")
    with pytest.raises(DatasetError, match="not in params.yaml"):
        load_profile(prof, params)
    # keys for one kind of CPU: laid over the rest on that kind only, checked on both
    prof.write_text("train_classifier:\n  epochs: 12\n  batch: 64\n"
                    "cpu:\n  bf16:\n    train_classifier:\n      precision: bf16\n"
                    "  fp32:\n    train_classifier:\n      precision: fp32\n      epochs: 8\n")
    assert overrides(load_profile(prof, params, "bf16")) == [
        "train_classifier.epochs=12", "train_classifier.batch=64", "train_classifier.precision=bf16"]
    assert overrides(load_profile(prof, params, "fp32")) == [
        "train_classifier.epochs=8", "train_classifier.batch=64", "train_classifier.precision=fp32"]
    with pytest.raises(DatasetError, match="unknown kind of CPU"):
        load_profile(prof, params, "fp16")
    prof.write_text("cpu:\n  fp32:\n    train_classifier:\n      epoch: 8\n")
    with pytest.raises(DatasetError, match="no key"):
        load_profile(prof, params, "bf16")                 # a typo fails on either kind of CPU
    prof.write_text("cpu:\n  avx2:\n    train_classifier:\n      epochs: 8\n")
    with pytest.raises(DatasetError, match="cpu: holds a mapping"):
        load_profile(prof, params)


def test_an_instruction_set_cap_makes_the_cpu_kind_fp32():
    from pipeline.experiment import cpu_kind, isa_limits

    native = cpu_kind({})                   # this machine's kind, from /proc/cpuinfo alone
    assert cpu_kind({"ONEDNN_MAX_CPU_ISA": "AVX2"}) == "fp32"
    assert cpu_kind({"ONEDNN_MAX_CPU_ISA": "avx512_core"}) == "fp32"   # AVX-512 without its bf16
    assert cpu_kind({"ONEDNN_MAX_CPU_ISA": "AVX512_CORE_AMX"}) == native
    assert cpu_kind({"ONEDNN_MAX_CPU_ISA": "ALL"}) == native
    amx = {"avx2", "avx512f", "avx512_bf16", "amx_bf16"}        # the same on any machine: given flags
    assert cpu_kind({}, amx) == "bf16" and cpu_kind({}, {"avx2", "fma"}) == "fp32"
    assert cpu_kind({"ONEDNN_MAX_CPU_ISA": "AVX2"}, amx) == "fp32"
    assert cpu_kind({"ONEDNN_MAX_CPU_ISA": "AVX512_CORE_AMX"}, amx) == "bf16"
    assert cpu_kind({"ONEDNN_MAX_CPU_ISA": "AVX512_CORE_AMX"}, {"avx2"}) == "fp32"
    assert isa_limits({"ATEN_CPU_CAPABILITY": "avx2", "PATH": "/bin", "NUMBA_CPU_NAME": ""}) == \
        {"ATEN_CPU_CAPABILITY": "avx2"}


def test_the_shipped_profiles_name_only_real_params():
    from pipeline.experiment import load_profile

    params = yaml.safe_load((ROOT / "params.yaml").read_text())
    for prof in sorted((ROOT / "profiles").glob("*.yaml")):
        assert load_profile(prof, params), prof


def test_experiment_runs_the_dag_as_a_dvc_experiment(project, tmp_path):
    """`more-data experiment ROOT --profile P` = one `dvc exp run`, listed by `dvc exp show`,
    outputs in the workspace where the default DAG writes them, stage times recorded."""
    sh("git", "add", "-A", cwd=project)
    sh("git", "commit", "-qm", "baseline", "--allow-empty", cwd=project)
    prof = tmp_path / "tiny.yaml"
    prof.write_text("train_classifier:\n  backbone: convnet\n  width: 4\n  schedule: onecycle\n"
                    "  views_per_object: 10\n")
    root = project / "data" / "synthetic"
    out = sh("python3", "-m", "pipeline", "experiment", str(root), "--profile", str(prof), "--name", "tiny-cnn",
             cwd=project)
    assert "stage wall times" in out
    times = json.loads((project / "data" / "experiment-times.json").read_text())
    assert "train_classifier" in times["stages"] and "evaluate" in times["stages"], out
    assert times["total_s"] >= sum(times["stages"].values()) - 1
    # where the time goes inside the stages: their `time <phase>: <s> s` lines, per stage
    assert {"classifier setup (view caches)", "classifier training epochs", "classifier validation",
            "classifier test"} <= set(times["phases"]["train_classifier"]), times["phases"]
    assert "turned and noisy meshes (end to end)" in times["phases"]["evaluate"]
    assert times["profile_cpu"] == times["cpu"] in ("bf16", "fp32")
    assert (project / "data" / "experiment-times.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert "is empty" not in out                                # no empty package files (dvc warns of each)
    card = json.loads((project / "data" / "models" / "classifier" / "card.json").read_text())
    assert card["backbone"] == "convnet" and card["params"]["width"] == 4
    ev = json.loads((project / "data" / "eval" / "metrics.json").read_text())
    assert set(ev["multi_view"]["best"]) == {"class_acc", "pose_acc", "ring_agreement", "class_acc_majority",
                                             "class_acc_logprob"}
    assert ev["multi_view"]["best"]["class_acc"] == ev["multi_view"]["best"]["class_acc_logprob"]  # the default
    assert set(ev["continuous_yaw"]) >= {"median_yaw_error_deg", "within_15", "within_30"}
    shown = json.loads(sh("dvc", "exp", "show", "--json", cwd=project))
    assert "tiny-cnn" in json.dumps(shown)
    # Table 3 is not part of the default run: its classifiers wait (their params changed), and it says so
    assert times["table3"].startswith("not run") and "Table 3: not run" in out
    assert not any(s.startswith(("train_fraction", "train_object_fraction", "table3")) for s in times["stages"])
    assert {"train_fraction@third", "table3"} <= changed_stages(project)
    out = sh("python3", "-m", "pipeline", "experiment", str(root), "--profile", str(prof), "--table3", cwd=project)
    times = json.loads((project / "data" / "experiment-times.json").read_text())
    assert times["table3"] is True and "Table 3: not run" not in out
    assert {"train_fraction@third", "train_object_fraction@twentieth", "table3"} <= set(times["stages"])
    assert "Stage 'train_classifier' didn't change, skipping" in out   # the system's stages are done already
    assert times["status"]["train_classifier"] == "up to date" and "train_classifier" not in times["stages"]
    assert times["status"]["table3"] == "ran"
    t3 = json.loads((project / "data" / "table3" / "metrics.json").read_text())
    width4 = json.loads((project / "data" / "models" / "classifier" / "metrics.json").read_text())
    assert t3["train_fraction"]["1"]["class_acc"] == width4["test_class_acc"]


def test_the_experiment_record_says_how_dvc_treated_each_stage(tmp_path, monkeypatch):
    """A resumed experiment: one stage run, one from DVC's run cache, one up to date; the record
    says which, and only the stage that ran has a wall time. DVC's own lines, from a stand-in
    ``dvc`` on PATH."""
    from pipeline.experiment import run_experiment, stage_status

    assert stage_status("Running stage 'train_classifier':") == ("train_classifier", "ran")
    assert stage_status("Stage 'render@test' is cached - skipping run, checking out outputs") == \
        ("render@test", "run cache")
    assert stage_status("Stage 'prepare' didn't change, skipping") == ("prepare", "up to date")
    assert stage_status("Updating lock file 'dvc.lock'") is None
    fake = tmp_path / "bin" / "dvc"
    fake.parent.mkdir()
    fake.write_text("#!/bin/sh\necho \"Stage 'prepare' didn't change, skipping\"\n"
                    "echo \"Stage 'render@test' is cached - skipping run, checking out outputs\"\n"
                    "sleep 0.3\necho \"Running stage 'evaluate':\"\necho 'time evaluate setup: 0.1 s'\nsleep 0.3\n")
    fake.chmod(0o755)
    monkeypatch.setenv("PATH", f"{fake.parent}:{os.environ['PATH']}")
    rec = run_experiment([], None, ["evaluate"], echo=lambda _: None, times_path=tmp_path / "times.json")
    assert rec["status"] == {"prepare": "up to date", "render@test": "run cache", "evaluate": "ran"}
    assert set(rec["stages"]) == {"evaluate"} and 0.2 <= rec["stages"]["evaluate"] <= rec["total_s"]
    assert json.loads((tmp_path / "times.json").read_text())["status"] == rec["status"]
