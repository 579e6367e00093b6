"""Fingerprints of a build: the code that shapes the shards' bytes, the libraries that
produced them, and the config hashes of a split and of one object."""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

from ..config import DataSpec
from .shards import SCHEMA_VERSION


# The modules whose code shapes the shards' bytes: their hash is part of the config (and of
# the object cache's key); the render stage's deps in dvc.yaml hold them (tests/test_dvc.py).
RENDER_CODE = ("data/build.py", "data/dataset.py", "data/objects.py", "data/plan.py", "data/process.py",
               "data/shards.py", "data/tasks.py", "core/jit.py",
               "geometry/antialias.py", "geometry/attributes.py", "geometry/cameras.py", "geometry/channels.py",
               "geometry/color.py", "geometry/coverage.py", "geometry/depth.py",
               "geometry/entropy.py", "geometry/materials.py", "geometry/meshio.py",
               "geometry/normalize.py",
               "geometry/raster.py", "geometry/render.py", "geometry/rig.py", "geometry/screen.py", "geometry/shading.py",
               "geometry/srgb.py", "geometry/surface.py", "geometry/texture.py", "geometry/voxelize.py")


def code_fingerprint() -> str:
    """Hash of the code that shapes the shards, blind to comments, docstrings and layout
    (the syntax tree), so that editing prose does not invalidate finished shards."""
    here = Path(__file__).resolve().parents[1]   # pipeline/
    h = hashlib.sha256()
    for name in RENDER_CODE:
        h.update(name.encode() + b"\0" + source_fingerprint((here / name).read_text()).encode())
    return h.hexdigest()[:16]


def source_fingerprint(source: str) -> str:
    """The syntax tree of Python source, docstrings removed, as text."""
    import ast

    tree = ast.parse(source)
    for node in ast.walk(tree):
        body = getattr(node, "body", None)
        if isinstance(body, list) and body and isinstance(body[0], ast.Expr) and \
                isinstance(body[0].value, ast.Constant) and isinstance(body[0].value.value, str):
            node.body = body[1:] or [ast.Pass()]
    return ast.dump(tree, annotate_fields=False)


def library_versions(renderer: str) -> dict[str, str]:
    """Versions of the packages that shape the bytes of a build, all pinned by
    ``requirements.lock``: numpy, numba, trimesh, scipy, Pillow, pyarrow, isal (the channels'
    PNGs), and the depth backend's (raster: numba, listed already; open3d; or pyrender and
    PyOpenGL). Recorded in the manifest (the same on every machine set up from the lock),
    not part of the config hash. What the machine itself supplies is :func:`system_versions`."""
    from importlib import metadata

    def version(dist):
        try:
            return metadata.version(dist)
        except metadata.PackageNotFoundError:
            return "not installed"

    names = ["numpy", "numba", "trimesh", "scipy", "pillow", "pyarrow", "isal"]
    names += {"open3d": ["open3d"], "pyrender": ["pyrender", "PyOpenGL"]}.get(renderer, [])
    return {n.lower(): version(n) for n in names}


def system_versions(renderer: str) -> dict[str, str]:
    """What the machine supplies rather than the lock: the Python patch release, the zlib
    that deflates the 8-bit depth PNGs (the one system library that shapes the bytes: a zlib
    that writes another deflate stream, zlib-ng's for one, gives other bytes of the same
    pixels) and, for pyrender, the Mesa drivers'
    Debian package. Provenance of a run, logged by the render stage; kept out of the
    shards, so the same inputs give the same bytes on any machine set up from the lock."""
    import platform
    import subprocess
    import zlib

    out = {"python": platform.python_version(), "zlib": zlib.ZLIB_RUNTIME_VERSION}
    if renderer == "pyrender":
        try:
            out["mesa"] = subprocess.run(["dpkg-query", "-W", "-f", "${Version}", "libgl1-mesa-dri"],
                                         capture_output=True, text=True, timeout=10).stdout.strip() or "unknown"
        except (OSError, subprocess.SubprocessError):
            out["mesa"] = "unknown"
    return out


def config_hash(spec: DataSpec, classes: list[str]) -> str:
    blob = json.dumps({"schema": SCHEMA_VERSION, "params": spec.params(), "classes": classes,
                       "code": code_fingerprint()}, sort_keys=True)
    return hashlib.sha256(blob.encode()).hexdigest()[:16]


def object_config(spec: DataSpec) -> str:
    """Hash of what shapes one object's bytes: frame, voxels, rig, renderer and the shaping
    code (not the classes, ids, shard size or format)."""
    params = {k: v for k, v in spec.params().items() if k not in ("shard_size", "format")}
    blob = json.dumps({"schema": SCHEMA_VERSION, "params": params, "code": code_fingerprint()}, sort_keys=True)
    return hashlib.sha256(blob.encode()).hexdigest()[:16]
