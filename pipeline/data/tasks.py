"""The worker's side of a build: one manifest entry -> an object row or a reject
(:func:`process_entry`), and, with ``write_shards: workers``, one whole shard rendered and
written by the worker (:class:`ShardTask`, :func:`render_shard`, :class:`ShardDone`).
:func:`write_objects` is the one way a shard is written, by the driver or a worker."""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..config import DataSpec
from ..core.errors import DatasetError, MeshError, SourceChangedError
from ..geometry.depth import png_stack
from ..geometry.meshio import source_turn
from .dataset import read_manifest_mesh
from .objects import ObjectCache
from .shards import ObjectRow, Reject, ShardWriter, shard_names, shard_record
from .store import SplitUpload, is_url


_RENDERERS: dict = {}


def cutouts_possible(path: str) -> bool:
    """Whether the mesh's format can hold ``MASK`` materials (glTF), whose holes every channel
    shows: its colour is then read for the depth too."""
    return path.lower().endswith((".glb", ".gltf"))


def _renderer(spec: DataSpec, threads: int):
    from ..geometry.render import make_renderer

    key = (spec.renderer, spec.rig, threads)
    if key not in _RENDERERS:
        _keep_worker_alive()
        kw = {"threads": threads} if spec.renderer == "open3d" else {}
        _RENDERERS[key] = make_renderer(spec.renderer, spec.rig, **kw)
    return _RENDERERS[key]


def _keep_worker_alive() -> None:
    """Stop joblib's loky from recycling this worker as a "memory leak".

    loky restarts a worker whose memory grew 300 MB past its size after its
    first task; a worker holding a renderer (precomputed rays, a GL context)
    and compiled kernels grows that much by design, and restarting it would
    redo all that set-up every few objects.
    """
    try:
        from joblib.externals.loky import process_executor

        process_executor._MAX_MEMORY_LEAK_SIZE = max(process_executor._MAX_MEMORY_LEAK_SIZE, 8 << 30)
    except (ImportError, AttributeError):  # another joblib: nothing to adjust
        pass


def turn4(turn: np.ndarray | None) -> np.ndarray:
    """(4, 4) of a (3, 3) turn (None: the identity)."""
    out = np.eye(4)
    if turn is not None:
        out[:3, :3] = turn
    return out


def process_entry(root: str, entry: dict, spec: DataSpec, threads: int = 1,
                  data: bytes | None = None) -> ObjectRow | Reject:
    """Worker task: one manifest entry -> an object row (with PNGs) or a reject.

    ``data``: the mesh file's bytes, shipped with the task (remote workers that
    cannot read the dataset root); otherwise the worker reads ``root/path``.
    """
    from .process import process_mesh

    def reject(reason: str) -> Reject:
        return Reject(entry["object_id"], entry["path"], reason)

    if entry.get("error"):
        return reject(entry["error"])
    try:
        path, v, f, *look = read_manifest_mesh(root, entry["path"], entry["sha256"], data,
                                               appearance="rgb" in spec.channels or cutouts_possible(entry["path"]),
                                               up=entry.get("up"), strict=spec.strict)
        obj = process_mesh(v, f, _renderer(spec, threads), spec, sample_key=entry["sha256"],
                           appearance=look[0] if look else None)
    except MeshError as e:
        return reject(e.reason)
    except SourceChangedError:
        return reject("file changed since the manifest was made (sha256 differs)")
    except (OSError, DatasetError) as e:
        return reject(f"cannot read file: {e}")
    except Exception as e:  # a bug or a backend failure on this mesh: keep going, say what happened
        return reject(f"unexpected {type(e).__name__}: {e}")
    return ObjectRow(object_id=entry["object_id"], class_name=entry["class_name"], label=int(entry["label"]),
                     split=entry["split"], source=entry["path"], source_sha256=entry["sha256"],
                     voxels=np.packbits(obj.voxels.ravel()).tobytes(), entropy=obj.entropy.astype(np.float32),
                     norm_scale=float(obj.transform[0, 0]), norm_offset=obj.transform[:3, 3].astype(np.float64),
                     png=png_stack(obj.depth), depth_near=obj.near, depth_far=obj.far,
                     channels={c: png_stack(images, fast=True) for c, images in obj.channels.items()},
                     points=obj.points, source_to_unit=obj.transform @ turn4(source_turn(path, entry.get("up") or "z")),
                     missing_materials=list(look[0].fallbacks) if look else [],
                     unread_material=list(look[0].unread) if look else [])


def shard_meta(chunk_meta: dict, rejects: list[Reject], rows: int, fallbacks: list[dict] | None = None) -> dict:
    """A shard's metadata: its inputs' (:meth:`RenderPlan.chunk_meta`), rejects and rows, and
    the objects rendered with a default material (``{object_id, source, missing}``; the key
    only when there are some)."""
    meta = {**chunk_meta, "rejects": [{"object_id": r.object_id, "source": r.source, "reject": r.reason}
                                      for r in rejects], "rows": rows}
    return {**meta, "missing_materials": fallbacks} if fallbacks else meta


def write_objects(out: Path, k: int, count: int, spec: DataSpec, chunk_meta: dict,
                  objects: Iterable[ObjectRow | Reject]) -> dict:
    """Write shard ``k`` of ``count`` into ``out`` from its objects, in input order (rows for
    the accepted ones, the rejects in its metadata); return the metadata."""
    writer = ShardWriter(out, k, count, spec.format, spec.rig, spec.channels, spec.points)
    try:
        rows, rejects, fallbacks = 0, [], []
        for r in objects:
            if isinstance(r, Reject):
                rejects.append(r)
            else:
                writer.add(r)
                rows += 1
                if r.missing_materials:
                    fallbacks.append({"object_id": r.object_id, "source": r.source, "missing": r.missing_materials})
        meta = shard_meta(chunk_meta, rejects, rows, fallbacks)
        writer.close(meta)
    except BaseException:
        writer.abort()
        raise
    return meta


@dataclass
class ShardTask:
    """One shard for a worker to render and write (``write_shards: workers``)."""

    root: str                       # the dataset root, as the worker sees it
    index: int
    count: int
    entries: list[dict]             # the shard's manifest entries, in order
    spec: DataSpec
    meta: dict                      # the shard's inputs (:meth:`RenderPlan.chunk_meta`)
    target: str                     # the split's folder: a path the worker sees, or a store URL
    threads: int = 1
    data: list | None = None        # the meshes' bytes (shipped), in entry order
    cache: str | None = None        # an object cache folder the worker sees


@dataclass
class ShardDone:
    """What a worker's :func:`render_shard` sends back: no objects, only the record."""

    index: int
    meta: dict
    record: dict                    # the manifest record: file names and sha256s
    rendered: int                   # objects rendered (the others came from the object cache)


def render_shard(task: ShardTask) -> ShardDone:
    """Worker task: render one shard's objects and write the shard to ``task.target`` (a
    store gets it from a temp folder of the worker's)."""
    import tempfile

    cache = ObjectCache(task.cache, task.spec) if task.cache else None
    rendered = 0

    def objects():
        nonlocal rendered
        for i, e in enumerate(task.entries):
            r = cache.get(e) if cache is not None else None
            if r is None:
                r = process_entry(task.root, e, task.spec, task.threads, task.data[i] if task.data else None)
                rendered += 1
                if cache is not None:
                    cache.put(r, e)
            yield r

    def write(folder: Path) -> ShardDone:
        meta = write_objects(folder, task.index, task.count, task.spec, task.meta, objects())
        return ShardDone(task.index, meta, shard_record(folder, task.index, task.count, task.spec.format), rendered)

    if not is_url(task.target):
        return write(Path(task.target))
    with tempfile.TemporaryDirectory(prefix="more-data-shard-") as tmp:
        done = write(Path(tmp))
        upload = SplitUpload(task.target)
        for name in shard_names(task.index, task.count, task.spec.format):
            upload.put(Path(tmp) / name)
    return done
