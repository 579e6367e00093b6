"""Voxel grids of each mesh turned about +Z by every azimuth step of the rig (the shape
network's training copies), cached by the mesh file's sha256.

Turn ``s`` of a mesh is the normalized mesh turned counter-clockwise about +Z (seen from
above) by ``s * 360 / n_azimuths`` degrees (:func:`pipeline.learn.pose.rotate_z`), then
normalized and voxelized again as ``spec`` says (:func:`pipeline.data.process.prepare_mesh`):
exactly what ``evaluate`` and ``predict`` voxelize for a mesh turned by that angle. Turn 0
is the object's own grid. The grids are stored bit-packed, ``(n_azimuths, G³ / 8)`` uint8
(``np.packbits`` of the C-order grid), one file per mesh under
``ROOT/<turn config>/<sha[:2]>/<sha>.npz``; the turn config is a hash of the frame, the
voxels, the number of turns and the shaping code, so any change makes new files.
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

import numpy as np

from ..config import DataSpec
from ..core.fileio import atomic_write


def turned_grids(vertices: np.ndarray, faces: np.ndarray, spec: DataSpec) -> np.ndarray:
    """(n_azimuths, G, G, G) bool: the grids of the normalized mesh ``vertices`` turned by
    each azimuth step of ``spec.rig`` (module docstring).

    Where a quarter turn is a whole number q of steps (12 azimuths: q = 3), only turns 0..q-1
    are voxelized; turn ``s = k q + r`` is turn r's grid turned by k quarter turns on the grid
    (``np.rot90`` from x towards y: counter-clockwise seen from above), which is exact, since a
    quarter turn about +Z maps the bounding box, and so the normalization, onto itself."""
    from ..data.process import prepare_mesh
    from .pose import rotate_z

    n = spec.rig.n_azimuths
    step = 360.0 / n
    q = n // 4 if n % 4 == 0 else n
    base = [prepare_mesh(rotate_z(vertices, r * step), faces, spec)[1] for r in range(q)]
    return np.stack([np.rot90(base[s % q], s // q, axes=(0, 1)) for s in range(n)])


def pack_grids(grids: np.ndarray) -> np.ndarray:
    """(T, G, G, G) bool -> (T, G³ / 8) uint8, bit-packed in C order."""
    grids = np.asarray(grids, bool)
    return np.packbits(grids.reshape(len(grids), -1), axis=1)


def unpack_grids(packed: np.ndarray, grid: int) -> np.ndarray:
    """(T, G³ / 8) uint8 -> (T, G, G, G) bool (the inverse of :func:`pack_grids`)."""
    packed = np.asarray(packed, np.uint8)
    return np.unpackbits(packed, axis=-1, count=grid ** 3).reshape(*packed.shape[:-1], grid, grid, grid).astype(bool)


def turn_config(spec: DataSpec) -> str:
    """Hash of what shapes the turned grids: frame, voxels, number of turns and the shaping code
    (the shards' and this module's syntax trees)."""
    from ..data.fingerprint import code_fingerprint, source_fingerprint

    blob = json.dumps({"frame": spec.frame.normalize, "voxels": [spec.voxels.grid, spec.voxels.pad, spec.voxels.fill],
                       "turns": spec.rig.n_azimuths, "code": code_fingerprint(),
                       "turns_code": source_fingerprint(Path(__file__).read_text())}, sort_keys=True)
    return hashlib.sha256(blob.encode()).hexdigest()[:16]


class TurnCache:
    """The packed turned grids of meshes by content (one ``.npz`` per mesh sha256)."""

    def __init__(self, root: str | Path, spec: DataSpec):
        self.spec = spec
        self.dir = Path(root) / turn_config(spec)

    def path(self, sha256: str) -> Path:
        return self.dir / sha256[:2] / f"{sha256}.npz"

    def get(self, sha256: str) -> np.ndarray | None:
        """The packed grids of a mesh made before (None: not yet, or a damaged file: made again)."""
        try:
            with np.load(self.path(sha256), allow_pickle=False) as z:
                packed = z["packed"]
        except Exception:
            return None
        return packed if packed.shape[0] == self.spec.rig.n_azimuths else None

    def put(self, sha256: str, packed: np.ndarray) -> None:
        path = self.path(sha256)
        path.parent.mkdir(parents=True, exist_ok=True)
        atomic_write(path, lambda f: np.savez_compressed(f, packed=packed), durable=False)


def _make(root: Path, entry: dict, spec: DataSpec) -> np.ndarray:
    """One manifest entry's packed turned grids, from its mesh file (checked against its sha256)."""
    from ..data.dataset import read_manifest_mesh
    from ..geometry.normalize import normalize

    _, v, f = read_manifest_mesh(root, entry["path"], entry["sha256"], up=entry.get("up"))
    v, _ = normalize(v, f, spec.frame.normalize)
    return pack_grids(turned_grids(v, f, spec))


def turn_grids(root: str | Path, entries: list[dict], spec: DataSpec, cache_dir: str | Path, jobs: int = 0,
               progress: bool = True, log=print) -> dict[str, np.ndarray]:
    """{object_id: (n_azimuths, G³ / 8) packed grids} of manifest ``entries`` (meshes under
    ``root``), made where the cache lacks them (``jobs`` processes, 0: all cores) and cached."""
    import os

    from joblib import Parallel, delayed
    from tqdm.auto import tqdm

    cache = TurnCache(cache_dir, spec)
    out = {e["object_id"]: cache.get(e["sha256"]) for e in entries}
    todo = [e for e in entries if out[e["object_id"]] is None]
    log(f"turned grids: {len(entries) - len(todo)} of {len(entries)} objects cached, {len(todo)} to voxelize "
        f"at {spec.rig.n_azimuths} turns")
    if not todo:
        return out
    n_jobs = jobs or os.cpu_count() or 1
    results = Parallel(n_jobs=n_jobs, return_as="generator", batch_size=4)(
        delayed(_make)(Path(root), e, spec) for e in todo)
    with tqdm(total=len(todo), desc="turned grids", unit="obj", disable=not progress or None,
              dynamic_ncols=True) as bar:
        for e, packed in zip(todo, results):
            cache.put(e["sha256"], packed)
            out[e["object_id"]] = packed
            bar.update(1)
    return out
