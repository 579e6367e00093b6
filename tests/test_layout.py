"""The shape of the code: layers that import only downward, stages that run this checkout's
code with the deps dvc.yaml declares, and no path a stage is not given."""

import importlib.util
import os
import re
import shutil
import subprocess
import sys

import pytest
import yaml

from .conftest import ROOT


def _stage_deps():
    spec = importlib.util.spec_from_file_location("stage_deps", ROOT / "scripts" / "stage_deps.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


stage_deps = _stage_deps()

#: the layers, bottom first; a module may import its own layer and those below
LAYERS = ["core", "geometry", "config", "data", "learn", "apps"]


APPS = ("cli",)   # the packages of applications (beside the modules pipeline/*.py)


def layer(path):
    rel = path.relative_to(ROOT / "pipeline").parts
    return rel[0] if len(rel) > 1 and rel[0] not in APPS else "apps"


def test_pipeline_modules_import_only_their_layer_and_below():
    wrong = []
    for f in sorted((ROOT / "pipeline").rglob("*.py")):
        if f.name == "__init__.py" and f.parent == ROOT / "pipeline":
            continue   # the package's lazy table of public names
        for mod in stage_deps.imported_modules(f):
            g = stage_deps.module_file(mod)
            if g and g.is_relative_to(ROOT / "pipeline") and \
                    LAYERS.index(layer(g)) > LAYERS.index(layer(f)):
                wrong.append(f"{f.relative_to(ROOT)} ({layer(f)}) imports {mod} ({layer(g)})")
    assert not wrong, "\n".join(wrong)


def test_dvc_yaml_code_deps_are_the_import_closure_of_each_stage():
    text = (ROOT / "dvc.yaml").read_text()
    assert stage_deps.rewrite(text) == text, "run python scripts/stage_deps.py"
    stages = yaml.safe_load(text)["stages"]
    scripts = {re.search(r"python -m (stages\.\w+)", s.get("do", s)["cmd"]).group(1) for s in stages.values()}
    assert len(scripts) == len(list((ROOT / "stages").glob("[!_]*.py")))   # every stage module is in the DAG
    # an independent check of one closure: evaluate imports the dataset module, inside a function too
    evaluate = stages["evaluate"]["deps"]
    assert "pipeline/data/dataset.py" in evaluate and "pipeline/learn/plots.py" in evaluate


def test_the_deps_check_fails_when_a_stage_gains_an_import(tmp_path):
    for d in ("pipeline", "stages"):
        shutil.copytree(ROOT / d, tmp_path / d, ignore=shutil.ignore_patterns("__pycache__"))
    text = (ROOT / "dvc.yaml").read_text()
    assert stage_deps.rewrite(text, tmp_path) == text
    card = tmp_path / "stages" / "card.py"
    card.write_text(card.read_text().replace("def main(argv=None):", "def main(argv=None):\n"
                                             "    from pipeline.learn.pose import rotate_z  # noqa: F401"))
    new = stage_deps.rewrite(text, tmp_path)
    assert new != text
    assert "pipeline/learn/pose.py" in yaml.safe_load(new)["stages"]["card"]["deps"]


def test_stages_neither_edit_sys_path_nor_name_paths_of_their_own():
    for f in (ROOT / "stages").glob("*.py"):
        src = f.read_text()
        assert "sys.path" not in src, f
        assert not re.search(r"""["'](data|\.cache)/""", src), f"{f.name} names a path dvc.yaml should pass it"


def test_a_stage_runs_the_code_of_its_own_checkout(tmp_path):
    """Another checkout (this one, installed editable in the test environment) must not be
    what runs: `python -m stages.NAME` from the checkout's root puts its root first."""
    other = tmp_path / "other"
    for d in ("pipeline", "stages"):
        shutil.copytree(ROOT / d, other / d, ignore=shutil.ignore_patterns("__pycache__"))
    marker = "this-checkout-7f3a"
    init = other / "pipeline" / "__init__.py"
    init.write_text(init.read_text() + f"\nprint({marker!r})\n")
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    r = subprocess.run([sys.executable, "-m", "stages.card", "--help"], cwd=other, env=env,
                       capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    assert marker in r.stdout
    # and from anywhere else, `pipeline` is not the copy (the installed checkout, if any)
    r = subprocess.run([sys.executable, "-c", "import pipeline; print(pipeline.__file__)"], cwd=tmp_path,
                       env=env, capture_output=True, text=True)
    assert marker not in r.stdout
    if r.returncode == 0:
        assert not r.stdout.strip().startswith(str(other))


@pytest.mark.parametrize("name", ["Rig", "load_mesh", "SplitReader", "load_config", "read_prepared"])
def test_public_names_import_from_the_package(name):
    import pipeline

    assert getattr(pipeline, name) is not None and name in pipeline.__all__


def test_importing_the_package_loads_no_torch():
    r = subprocess.run([sys.executable, "-c", "import sys, pipeline; pipeline.Rig; pipeline.SplitReader; "
                        "print('torch' in sys.modules)"], cwd=ROOT, capture_output=True, text=True)
    assert r.returncode == 0 and r.stdout.strip() == "False", r.stderr
