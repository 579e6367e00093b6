"""The classifier's input views, decoded and resized once per split (derived data).

The shards keep every view as a 224×224 PNG. Training at a small input size
would decode and resize each of them again at every epoch; instead a split is
decoded once into one uint8 array ``(n_objects, n_views, size, size)``, in the
split's object order and view order (view = 12·ring + azimuth), and kept on
disk beside the key it was made from:

* ``CACHE/<split>-<size>px-<key>.npy``  the array (``np.load(..., mmap_mode="r")``);
* ``CACHE/<split>-<size>px-<key>.json`` ``object_ids``, ``labels``, ``classes``,
  the key and what it hashes.

The key hashes the split's ``manifest.json`` (which holds every shard's
sha256, so any change of the data changes it), the size and
:data:`RESIZE_VERSION`: a cache is never stale, and a rebuild replaces older
caches of the same split and size. :func:`resize_views` is the one resize,
used for the cache and for live renders at prediction time alike.
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..core.errors import DatasetError
from ..core.jit import lazy_njit
from ..geometry.depth import png_decode

RESIZE_VERSION = 1  # bump when resize_views changes its output


def _block_mean_loop(depth, fy, fx, out):
    """``out[i, r, c]`` = the mean of block (r, c) of ``fy`` x ``fx`` pixels of ``depth[i]``,
    rounded half up, in integers."""
    n, size, size_x = out.shape
    area = fy * fx
    acc = np.zeros(size_x, np.uint32)
    for i in range(n):
        for r in range(size):
            acc[:] = 0
            for y in range(r * fy, r * fy + fy):
                for c in range(size_x):
                    s = np.uint32(0)
                    for x in range(c * fx, c * fx + fx):
                        s += depth[i, y, x]
                    acc[c] += s
            for c in range(size_x):
                out[i, r, c] = (acc[c] + area // 2) // area


_block_mean_kernel = lazy_njit(_block_mean_loop)


def resize_views(depth_u8: np.ndarray, size: int) -> np.ndarray:
    """(N, H, W) uint8 depth views -> (N, size, size) uint8, each pixel the mean of the
    source pixels it covers.

    Where ``size`` divides H and W (224 -> 112, 56, 32, 28, ...) that is the exact block
    mean, rounded half up (``(sum + n // 2) // n`` in integers); otherwise Pillow's BOX
    filter. Views already at ``size`` are returned unchanged.
    """
    depth_u8 = np.asarray(depth_u8)
    if depth_u8.dtype != np.uint8 or depth_u8.ndim != 3:
        raise ValueError(f"expected (N, H, W) uint8 views, got {depth_u8.dtype} {depth_u8.shape}")
    n, h, w = depth_u8.shape
    if (h, w) == (size, size):
        return depth_u8
    if h % size == 0 and w % size == 0:
        out = np.empty((n, size, size), np.uint8)
        _block_mean_kernel()(np.ascontiguousarray(depth_u8), h // size, w // size, out)
        return out
    from PIL import Image

    out = np.empty((n, size, size), np.uint8)
    for i, img in enumerate(depth_u8):
        out[i] = np.asarray(Image.fromarray(img).resize((size, size), Image.Resampling.BOX))
    return out


@dataclass
class ViewCache:
    """One split's views at the classifier's input size.

    ``images`` (n_objects, n_views, size, size) uint8; ``labels`` (n_objects,) int64;
    ``object_ids`` in the split's object order; ``classes`` the split's class names.
    """

    images: np.ndarray
    labels: np.ndarray
    object_ids: list[str]
    classes: list[str]
    size: int
    path: Path

    @property
    def n_views(self) -> int:
        return self.images.shape[1]


def cache_key(split_dir: str | Path, size: int) -> str:
    """16 hex digits: sha256 of the split's manifest.json bytes, the size and the resize version."""
    manifest = Path(split_dir) / "manifest.json"
    if not manifest.is_file():
        raise DatasetError(f"{split_dir}: no manifest.json (not a finished more-data split)")
    h = hashlib.sha256(manifest.read_bytes())
    h.update(f"|size={int(size)}|resize={RESIZE_VERSION}".encode())
    return h.hexdigest()[:16]


def _unit_views(split_dir: Path, units: list, sizes: tuple[int, ...]) -> tuple[list, list[str], np.ndarray, np.ndarray]:
    """Consecutive units of one shard file, decoded once and resized to each size:
    ``([(n_rows, size, size) per size], object ids, labels, views)``, one entry per row."""
    from ..data.shards import SplitReader

    reader = SplitReader(split_dir)
    imgs, ids, labels, views = [[] for _ in sizes], [], [], []
    for unit in units:
        batch = reader.read_unit(unit, ["object_id", "label", "view", "depth"])
        depth = batch["depth"]
        decoded = np.stack([png_decode(d) for d in depth]) if isinstance(depth, list) else np.asarray(depth)
        for out, size in zip(imgs, sizes):
            out.append(resize_views(decoded, size))
        ids += list(batch["object_id"])
        labels.append(np.asarray(batch["label"], np.int64))
        views.append(np.asarray(batch["view"], np.int64))
    return imgs, ids, labels, views


def _decode_split(split_dir: Path, sizes: tuple[int, ...], jobs: int) -> tuple[dict[int, np.ndarray], list[str], np.ndarray]:
    """Every view of the split, each PNG decoded once: ``({size: (n_obj, n_views, size, size)},
    object ids, labels)``. The units (Parquet row groups) are decoded in contiguous chunks by
    ``jobs`` processes (0: all cores), whatever the number of shard files."""
    import os

    from joblib import Parallel, delayed

    from ..data.shards import SplitReader

    reader = SplitReader(split_dir)
    n_views, n_jobs = reader.n_views, jobs or os.cpu_count() or 1
    tasks = []    # (file, units): a few chunks per job, none across two files
    for path in reader.files("views"):
        units = reader.file_units(path)
        per = max(1, -(-len(units) // (4 * n_jobs)))
        tasks += [(path, units[i:i + per]) for i in range(0, len(units), per)]
    parts = Parallel(n_jobs=n_jobs)(delayed(_unit_views)(split_dir, units, sizes) for _, units in tasks)
    ids, labels, images = [], [], {size: [] for size in sizes}
    for path in reader.files("views"):
        mine = [part for (p, _), part in zip(tasks, parts) if p == path]
        f_ids = [i for part in mine for i in part[1]]
        f_views = np.concatenate([v for part in mine for v in part[3]] or [np.zeros(0, np.int64)])
        n = len(f_ids) // n_views
        if len(f_ids) % n_views or not np.array_equal(f_views, np.tile(np.arange(n_views), n)):
            raise DatasetError(f"{path}: views are not {n_views} per object in view order")
        ids += f_ids[::n_views]
        labels += [lab for part in mine for lab in part[2]]
        for k, size in enumerate(sizes):
            images[size] += [im for part in mine for im in part[0][k]]
    labels = np.concatenate(labels)[::n_views] if labels else np.zeros(0, np.int64)
    return ({size: (np.concatenate(images[size]) if images[size] else np.zeros((0, size, size), np.uint8)
                    ).reshape(len(ids), n_views, size, size) for size in sizes}, ids, labels)


def load_view_cache(split_dir: str | Path, size: int, cache_dir: str | Path, jobs: int = 0,
                    log=print) -> ViewCache:
    """The split's views at ``size`` from ``cache_dir``, built first if absent or stale
    (:func:`load_view_caches` of one size)."""
    return load_view_caches(split_dir, [size], cache_dir, jobs, log)[int(size)]


def load_view_caches(split_dir: str | Path, sizes, cache_dir: str | Path, jobs: int = 0,
                     log=print) -> dict[int, ViewCache]:
    """``{size: ViewCache}``: the split's views at each size from ``cache_dir``; the sizes
    absent or stale are built first, from one decoding of the shards' PNGs.

    ``jobs`` decoding processes for a build (0: all cores). The arrays are read into memory.
    """
    import time

    from ..core.fileio import atomic_write, write_json
    from ..data.shards import SplitReader

    split_dir, cache_dir = Path(split_dir), Path(cache_dir)
    reader = SplitReader(split_dir)
    files = {}
    for size in dict.fromkeys(int(s) for s in sizes):
        key, stem = cache_key(split_dir, size), f"{reader.manifest['split']}-{size}px"
        files[size] = (key, stem, cache_dir / f"{stem}-{key}.npy", cache_dir / f"{stem}-{key}.json")
    missing = tuple(s for s, (_, _, npy, meta) in files.items() if not (npy.is_file() and meta.is_file()))
    if missing:
        t0 = time.time()
        shown = ", ".join(f"{s}x{s}" for s in missing)
        log(f"view cache: decoding {len(reader)} objects of {split_dir} at {shown} "
            f"({len(reader.manifest['shards'])} shards)")
        built, ids, labels = _decode_split(split_dir, missing, jobs)
        cache_dir.mkdir(parents=True, exist_ok=True)
        for size in missing:
            key, stem, npy, meta_path = files[size]
            for old in cache_dir.glob(f"{stem}-*"):   # older keys of this split and size
                old.unlink()
            atomic_write(npy, lambda f, a=built[size]: np.save(f, a, allow_pickle=False))
            write_json(meta_path, {"key": key, "split_dir": str(split_dir), "size": size,
                                   "resize_version": RESIZE_VERSION, "classes": reader.classes,
                                   "object_ids": ids, "labels": labels.tolist()})
            log(f"view cache: {built[size].shape[0] * built[size].shape[1]} views -> {npy}")
        log(f"view cache: {shown} built in {time.time() - t0:.1f} s")
    return {size: _read_cache(npy, meta_path, size) for size, (_, _, npy, meta_path) in files.items()}


def _read_cache(npy: Path, meta_path: Path, size: int) -> ViewCache:
    meta = json.loads(meta_path.read_text())
    images = np.load(npy, allow_pickle=False)
    if images.shape[0] != len(meta["object_ids"]) or images.shape[2:] != (size, size):
        raise DatasetError(f"{npy}: shape {images.shape} does not match its metadata; delete it to rebuild")
    return ViewCache(images=images, labels=np.asarray(meta["labels"], np.int64), object_ids=meta["object_ids"],
                     classes=meta["classes"], size=int(size), path=npy)
