import json
import subprocess
import sys

from PIL import Image
from typer.testing import CliRunner

from pipeline.cli import app

runner = CliRunner()


def test_help_explains_every_command():
    r = runner.invoke(app, ["--help"])
    assert r.exit_code == 0
    for cmd in ("synth", "prepare", "render", "verify", "show"):
        assert cmd in r.output
        h = runner.invoke(app, [cmd, "--help"])
        assert h.exit_code == 0 and len(h.output) > 200


def test_console_script_is_installed():
    import shutil
    from pathlib import Path

    exe = shutil.which("more-data") or str(Path(sys.executable).parent / "more-data")
    out = subprocess.run([exe, "render", "--help"], capture_output=True, text=True)
    assert out.returncode == 0 and "--split" in out.stdout
    out = subprocess.run([sys.executable, "-m", "pipeline", "--help"], capture_output=True, text=True)
    assert out.returncode == 0 and "render" in out.stdout


def test_render_verify_show_on_real_modelnet(modelnet10, tmp_path):
    out = tmp_path / "shards"
    r = runner.invoke(app, ["render", "--split", "test", "--root", str(modelnet10), "--out", str(out),
                            "--limit", "4", "--jobs", "1", "-q", "--params", str(tmp_path / "none.yaml")])
    assert r.exit_code == 0, r.output
    m = json.loads((out / "test" / "manifest.json").read_text())
    assert m["counts"]["objects"] == 4 and m["classes"][0] == "bathtub" and len(m["classes"]) == 10
    v = runner.invoke(app, ["verify", str(out)])
    assert v.exit_code == 0 and "ok (4 objects, 240 views" in v.output
    png = tmp_path / "sheet.png"
    s = runner.invoke(app, ["show", "bathtub_0107", "--data", str(out), "-o", str(png)])
    assert s.exit_code == 0, s.output
    with Image.open(png) as im:
        assert im.size[0] > 1000 and im.size[1] > 200


def test_rejects_warn_and_strict_fails(tmp_path):
    root = tmp_path / "root"
    runner.invoke(app, ["synth", str(root), "--train", "0", "--test", "1"])
    (root / "chair" / "test" / "chair_0099.off").write_bytes(b"\x00\x01garbage")
    args = ["render", "--split", "test", "--root", str(root), "--out", str(tmp_path / "o"), "--jobs", "1", "-q",
            "--params", str(tmp_path / "none.yaml")]
    r = runner.invoke(app, args)
    assert r.exit_code == 0 and "1 input(s) rejected" in r.output and "binary data" in r.output
    assert runner.invoke(app, args + ["--strict"]).exit_code == 2
    assert (tmp_path / "o" / "test" / "manifest.json").exists()


def test_clear_errors(tmp_path):
    r = runner.invoke(app, ["render", "--split", "test", "--root", str(tmp_path / "nowhere"), "--out",
                            str(tmp_path / "o"), "--params", str(tmp_path / "none.yaml")])
    assert r.exit_code == 1 and "dataset root is not a folder" in r.output
    v = runner.invoke(app, ["verify", str(tmp_path)])
    assert v.exit_code == 1 and "not a more-data dataset" in v.output


def test_the_readme_python_example_works(modelnet10):
    import re

    from .conftest import ROOT

    block = re.search(r"In Python, the per-object path[^\n]*\n\n```python\n(.*?)```", (ROOT / "README.md").read_text(),
                      re.S).group(1)
    assert len(block.strip().splitlines()) == 4
    import os

    cwd = os.getcwd()
    try:
        os.chdir(ROOT)
        scope = {}
        exec(block, scope)
    finally:
        os.chdir(cwd)
    obj = scope["obj"]
    assert obj.voxels.shape == (56, 56, 56) and obj.depth.shape == (60, 224, 224) and obj.entropy.shape == (60,)
    from pipeline import entropy_map, find_peaks

    assert find_peaks(entropy_map(obj.entropy))[0] == divmod(int(obj.entropy.argmax()), 12)   # the highest peak


DATA_SECTIONS = ("dataset", "synthetic", "frame", "voxels", "views", "render")


def test_params_yaml_states_the_dataclass_default_of_every_setting():
    """One default per setting: each key of every params.yaml section is a field of its
    config dataclass with the value params.yaml gives it (so a build, a training or a
    prediction from a folder without params.yaml is the same as in the repository)."""
    import dataclasses

    import yaml

    from pipeline import config as C

    from .conftest import ROOT

    params = yaml.safe_load((ROOT / "params.yaml").read_text())
    assert set(params) == {f.name for f in dataclasses.fields(C.Config)}
    assert set(DATA_SECTIONS) <= set(params)
    defaults = C.Config()
    assert defaults.fractions == params["fractions"] and C.load_config(ROOT / "missing.yaml") == defaults
    for name in set(params) - {"fractions"}:
        default = getattr(defaults, name)
        cls = type(default)
        fields = {f.name for f in dataclasses.fields(cls)}
        # every key is a field; the fields params.yaml leaves out: the camera file's cameras (copied from the file)
        assert set(params[name]) <= fields and fields - set(params[name]) <= {"cameras"}, (name, set(params[name]) ^ fields)
        for key, value in params[name].items():
            have = getattr(default, key)
            have = list(have) if isinstance(have, tuple) else have
            assert have == value, f"{name}.{key}: the dataclass says {have!r}, params.yaml {value!r}"


def test_render_writes_the_same_bytes_in_the_repository_and_in_an_empty_folder(modelnet10, tmp_path, monkeypatch):
    import hashlib

    from .conftest import ROOT

    def build(cwd, out):
        monkeypatch.chdir(cwd)
        r = CliRunner().invoke(app, ["render", "--split", "test", "--root", str(modelnet10), "--out", str(out),
                                     "--limit", "3", "--jobs", "1", "--no-card", "-q"])
        assert r.exit_code == 0, r.output
        return r.output, {p.name: hashlib.sha256(p.read_bytes()).hexdigest() for p in sorted((out / "test").iterdir())}

    empty = tmp_path / "empty"
    empty.mkdir()
    said_here, here = build(ROOT, tmp_path / "here")
    said_there, there = build(empty, tmp_path / "there")
    assert f"params: {ROOT / 'params.yaml'}" in said_here and "params: none" in said_there
    assert here == there and len(here) >= 3
