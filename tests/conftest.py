import os
from pathlib import Path

import numpy as np
import pytest

os.environ.setdefault("PYOPENGL_PLATFORM", "egl")
# pyrender's EGL context (Mesa's llvmpipe, with its own LLVM) and triton (torch's compiler, which
# torch imports with its first optimizer) cannot both load in one process in that order: the
# second LLVM crashes. The suite makes both, so torch's compiler stack comes first.
try:
    import torch._dynamo  # noqa: F401,E402
except ImportError:      # no torch: the training tests skip
    pass

ROOT = Path(__file__).resolve().parents[1]
SAMPLE = ROOT.parent / "shared" / "modelnet-sample"
MN10 = SAMPLE / "ModelNet10"
MN40 = SAMPLE / "ModelNet40"


def sample_files(pattern: str = "*/test/*.off", root: Path = MN10, every: int = 1) -> list[Path]:
    return sorted(root.glob(pattern))[::every]


@pytest.fixture(scope="session")
def modelnet10() -> Path:
    if not MN10.is_dir():
        pytest.skip(f"real ModelNet sample not found at {MN10} (it lives in the shared folder beside the repo)")
    return MN10


@pytest.fixture(scope="session")
def modelnet40() -> Path:
    if not MN40.is_dir():
        pytest.skip(f"real ModelNet sample not found at {MN40} (it lives in the shared folder beside the repo)")
    return MN40


@pytest.fixture(scope="session")
def rig():
    from pipeline import Rig

    return Rig()


@pytest.fixture(scope="session")
def open3d_renderer(rig):
    from pipeline import make_renderer

    return make_renderer("open3d", rig)


@pytest.fixture(scope="session")
def pyrender_renderer(rig):
    from pipeline import make_renderer

    return make_renderer("pyrender", rig)


def box_mesh(extents=(1.0, 0.6, 0.4), centre=(0.0, 0.0, 0.0)):
    import trimesh

    m = trimesh.creation.box(extents=extents)
    return np.asarray(m.vertices) + np.asarray(centre), np.asarray(m.faces)


@pytest.fixture(scope="session")
def trained_models(tmp_path_factory):
    """The four models (entropy, classifier, utility: its labels cross-fitted, shape) trained for
    one epoch on a tiny synthetic dataset (3 classes), with its shards and manifests:
    ``BASE/{shards,manifest,models,utility}``."""
    pytest.importorskip("torch", reason="the train extra is not installed")
    from pipeline import Rig
    from pipeline.data.build import render_split
    from pipeline.config import DataSpec
    from pipeline.data.dataset import scan
    from pipeline.core.fileio import write_json
    from pipeline.data.synthetic import write_dataset
    from pipeline.config import ClassifierConfig, EntropyConfig, UtilityLabelConfig, UtilityModelConfig
    from pipeline.learn.crossfit import train_utility, utility_labels
    from pipeline.learn.train import train_classifier, train_entropy

    base = tmp_path_factory.mktemp("e2e")
    root = base / "root"
    write_dataset(root, per_split={"train": 2, "test": 1}, classes=["chair", "monitor", "table"])
    s = DataSpec(rig=Rig(image_size=64), shard_size=4, points=0)
    (base / "manifest").mkdir()
    for split in ("train", "test"):
        classes, entries = scan(root, split)
        render_split(root, entries, classes, base / "shards" / split, split, s, jobs=1, progress=False)
        write_json(base / "manifest" / f"{split}.json",
                   {"root": "../root", "split": split, "classes": classes, "entries": [e.to_dict() for e in entries]})
    quiet = lambda *_: None  # noqa: E731
    train_entropy(base / "shards/train", base / "shards/test", base / "models/entropy",
                  EntropyConfig(epochs=1, batch=4, workers=0), log=quiet)
    cls_cfg = ClassifierConfig(epochs=1, input_size=32, batch=16, lr=1e-3)
    train_classifier(base / "shards/train", base / "shards/test", base / "models/classifier", cls_cfg, log=quiet)
    utility_labels(base / "shards/train", base / "utility", cls_cfg, UtilityLabelConfig(folds=2, epochs=1), log=quiet)
    train_utility(base / "shards/train", base / "utility/labels.parquet", base / "models/utility",
                  UtilityModelConfig(epochs=1, batch=4, workers=0), log=quiet)
    from pipeline.config import ShapeConfig
    from pipeline.learn.shape import train_shape

    train_shape(base / "shards/train", base / "shards/test", base / "manifest/train.json", base / "utility/labels.parquet",
                base / "models/shape", ShapeConfig(epochs=1, batch=4, width=2, hidden=16, jobs=1), base / "turns",
                progress=False, log=quiet)
    return base


@pytest.fixture(scope="session")
def oracle_data(tmp_path_factory):
    """One synthetic test mesh per class (chair, monitor, table) rendered at 64 px with
    ``normalize: yaw``: ``(base, meshes {class: (v, f)}, data params)``; ``base`` holds
    ``shards/test`` and ``manifest/test.json`` as the DVC stages write them."""
    from pipeline import Rig
    from pipeline.data.build import render_split
    from pipeline.config import DataSpec, FrameConfig
    from pipeline.data.dataset import scan
    from pipeline.geometry.meshio import load_mesh
    from pipeline.core.fileio import write_json
    from pipeline.data.synthetic import write_dataset

    base = tmp_path_factory.mktemp("oracle")
    root = base / "root"
    write_dataset(root, per_split={"test": 1}, classes=["chair", "monitor", "table"])
    s = DataSpec(rig=Rig(image_size=64), shard_size=2, frame=FrameConfig("yaw"))
    classes, entries = scan(root, "test")
    man = render_split(root, entries, classes, base / "shards" / "test", "test", s, jobs=1, progress=False)
    (base / "manifest").mkdir()
    write_json(base / "manifest" / "test.json",
               {"root": "../root", "split": "test", "classes": classes, "entries": [e.to_dict() for e in entries]})
    meshes = {e.class_name: load_mesh(root / e.path) for e in entries}
    return base, meshes, man["params"]


def synthetic_shards(tmp_path_factory, per_split: dict, image_size: int, shard_size: int = 4):
    """Train and test shards of the embedded synthetic meshes (chair, monitor, table) at ``image_size``."""
    from pipeline import Rig
    from pipeline.config import DataSpec
    from pipeline.data.build import render_split
    from pipeline.data.dataset import scan
    from pipeline.data.synthetic import write_dataset

    root = tmp_path_factory.mktemp("root")
    write_dataset(root, per_split=per_split, classes=["chair", "monitor", "table"])
    out = tmp_path_factory.mktemp("shards")
    spec = DataSpec(rig=Rig(image_size=image_size), shard_size=shard_size)
    for split in ("train", "test"):
        classes, entries = scan(root, split)
        render_split(root, entries, classes, out / split, split, spec, jobs=1, progress=False)
    return out
