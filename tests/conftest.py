import os
from pathlib import Path

import numpy as np
import pytest

os.environ.setdefault("PYOPENGL_PLATFORM", "egl")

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
