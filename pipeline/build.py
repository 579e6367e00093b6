"""Building one split's shards: parallel, resumable, deterministic.

:func:`render_split` runs the per-object path over a split's manifest entries
with joblib (workers stay alive across objects and keep their renderer),
writes shard ``k`` as soon as its objects are done, and writes
``manifest.json`` last. A rerun keeps every finished shard written with the
same settings, code and inputs (its metadata says so) and redoes the rest, so
an interrupted build resumes where it stopped. Finished objects of unfinished
shards are kept too (``OUT/<split>/.partial-<config>/``, removed when the split
is done), so no finished object is redone. Results are gathered in input order, so the bytes
written do not depend on the number of jobs.
"""

from __future__ import annotations

import hashlib
import json
import os
import shutil
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from .dataset import Entry, safe_join
from .depth import png_bytes
from .errors import DatasetError, MeshError
from .rig import Rig
from .shards import (FORMATS, SCHEMA_VERSION, read_shard_meta, shard_names, shard_record, write_json,
                     write_shard)

# The modules whose code shapes the shards: their hash is part of the config,
# and dvc.yaml's render stage lists the same files as deps.
RENDER_CODE = ("build.py", "dataset.py", "depth.py", "entropy.py", "jit.py", "meshio.py", "normalize.py",
               "process.py", "render.py", "rig.py", "shards.py", "voxelize.py")


@dataclass(frozen=True)
class RenderSettings:
    """Every knob that shapes the data of a split."""

    grid: int = 50
    pad: int = 3
    fill: bool = False
    normalize: str = "cube"
    rig: Rig = field(default_factory=Rig)
    renderer: str = "open3d"
    shard_size: int = 64
    format: str = "parquet"

    def __post_init__(self):
        if self.format not in FORMATS:
            raise ValueError(f"unknown shard format {self.format!r}; choose from {', '.join(FORMATS)}")
        from .render import RENDERERS

        if self.renderer not in RENDERERS:
            raise ValueError(f"unknown renderer {self.renderer!r}; choose one of {', '.join(RENDERERS)}")
        if self.shard_size < 1:
            raise ValueError("shard_size must be at least 1")
        from .normalize import MODES

        if self.normalize not in MODES:
            raise ValueError(f"unknown normalization {self.normalize!r}; choose one of {', '.join(MODES)}")
        if self.grid < 1 or self.pad < 0:
            raise ValueError("grid must be positive and pad non-negative")

    def params(self) -> dict:
        """The flat params record stored in manifests and shard metadata."""
        d = {k: v for k, v in asdict(self).items() if k != "rig"}
        d.update(asdict(self.rig))
        return d


def code_fingerprint() -> str:
    """Hash of the code that shapes the shards, blind to comments, docstrings and layout
    (the syntax tree), so that editing prose does not invalidate finished shards."""
    here = Path(__file__).resolve().parent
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


def config_hash(settings: RenderSettings, classes: list[str]) -> str:
    blob = json.dumps({"schema": SCHEMA_VERSION, "params": settings.params(), "classes": classes,
                       "code": code_fingerprint()}, sort_keys=True)
    return hashlib.sha256(blob.encode()).hexdigest()[:16]


# ---------------------------------------------------------------- worker side
_RENDERERS: dict = {}


def _renderer(settings: RenderSettings, threads: int):
    from .render import make_renderer

    key = (settings.renderer, settings.rig, threads)
    if key not in _RENDERERS:
        _keep_worker_alive()
        kw = {"threads": threads} if settings.renderer == "open3d" else {}
        _RENDERERS[key] = make_renderer(settings.renderer, settings.rig, **kw)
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


def process_entry(root: str, entry: dict, settings: RenderSettings, threads: int = 1,
                  data: bytes | None = None) -> dict:
    """Worker task: one manifest entry -> an object row (with PNGs) or a reject.

    ``data``: the mesh file's bytes, shipped with the task (remote workers that
    cannot read the dataset root); otherwise the worker reads ``root/path``.
    """
    import hashlib

    from .meshio import _read_bytes, load_mesh
    from .process import process_mesh

    ident = {"object_id": entry["object_id"], "source": entry["path"]}
    if entry.get("error"):
        return {**ident, "reject": entry["error"]}
    try:
        path = safe_join(root, entry["path"])
        if data is None:
            data = _read_bytes(path)
        if hashlib.sha256(data).hexdigest() != entry["sha256"]:
            return {**ident, "reject": "file changed since the manifest was made (sha256 differs)"}
        v, f = load_mesh(path, data=data)
        obj = process_mesh(v, f, _renderer(settings, threads), grid=settings.grid, pad=settings.pad,
                           fill=settings.fill, normalize_mode=settings.normalize)
    except MeshError as e:
        return {**ident, "reject": e.reason}
    except (OSError, DatasetError) as e:
        return {**ident, "reject": f"cannot read file: {e}"}
    except Exception as e:  # a bug or a backend failure on this mesh: keep going, say what happened
        return {**ident, "reject": f"unexpected {type(e).__name__}: {e}"}
    return {
        **ident,
        "class_name": entry["class_name"], "label": int(entry["label"]), "split": entry["split"],
        "source_sha256": entry["sha256"],
        "voxels": np.packbits(obj.voxels.ravel()).tobytes(),
        "entropy": obj.entropy.astype(np.float32),
        "png": [png_bytes(img) for img in obj.depth],
    }


# ---------------------------------------------------------------- driver side
def render_split(root: str | Path, entries: list[Entry | dict], classes: list[str], out: str | Path, split: str,
                 settings: RenderSettings, jobs: int = 0, progress: bool = True, scheduler: str | None = None,
                 ship_meshes: bool = True) -> dict:
    """Render one split's entries into ``out`` (= ``OUT/<split>``); return the manifest written.

    ``jobs``: worker processes (0 = all cores, 1 = in this process). ``scheduler``:
    the address of a Dask distributed scheduler (``tcp://host:port``): the
    per-object work then runs on that cluster through joblib's dask backend, with
    the mesh bytes shipped in each task (``ship_meshes``) or read by the workers
    from ``root`` (a path they share). Shards are written here either way, in the
    same order, so the output is byte-identical to a local build.
    """
    import contextlib

    from joblib import Parallel, delayed, parallel_config
    from tqdm.auto import tqdm

    entries = [e.to_dict() if isinstance(e, Entry) else dict(e) for e in entries]
    if not entries:
        raise DatasetError(f"split {split!r} has no input files")
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    jobs = jobs or os.cpu_count() or 1
    threads = max(1, (os.cpu_count() or 1) // jobs)
    cfg = config_hash(settings, classes)
    size = settings.shard_size
    count = (len(entries) + size - 1) // size
    chunks = [entries[k * size:(k + 1) * size] for k in range(count)]
    grid_n = settings.grid + 2 * settings.pad
    base_meta = {"config": cfg, "split": split, "n_azimuths": settings.rig.n_azimuths,
                 "image_size": settings.rig.image_size, "voxel_bytes": (grid_n ** 3 + 7) // 8}

    def chunk_meta(k):
        return {**base_meta, "inputs": [[e["object_id"], e["sha256"]] for e in chunks[k]]}

    # Keep finished shards of this very config; remove everything else we own.
    done: dict[int, dict] = {}
    keep = set()
    for k in range(count):
        names = shard_names(k, count, settings.format)
        metas = [read_shard_meta(out / n) if (out / n).is_file() else None for n in names]
        want = chunk_meta(k)
        if all(m is not None and all(m.get(x) == want[x] for x in want) for m in metas):
            done[k] = metas[1]
            keep.update(names)
    partial = out / f".partial-{cfg}"  # finished objects of unfinished shards
    for p in out.iterdir():
        if p.is_file() and p.name not in keep and (p.name.startswith((".", "objects-", "views-"))
                                                   or p.name == "manifest.json"):
            p.unlink()
        elif p.is_dir() and p.name.startswith(".partial-") and p != partial:
            shutil.rmtree(p, ignore_errors=True)
    partial.mkdir(exist_ok=True)

    todo = [k for k in range(count) if k not in done]
    cached = {}
    for k in todo:
        for i, e in enumerate(chunks[k]):
            r = _load_partial(partial / f"{k:05d}-{i:05d}.npz", e)
            if r is not None:
                cached[k, i] = r
    n_todo = sum(len(chunks[k]) for k in todo) - len(cached)
    ctx = contextlib.ExitStack()
    if scheduler:
        client = _dask_client(scheduler)
        ctx.callback(client.close)
        ctx.enter_context(parallel_config(backend="dask", wait_for_workers_timeout=60))
        jobs, threads = -1, 1

    def read(e):
        if not (scheduler and ship_meshes) or e.get("error"):
            return None
        from .meshio import _read_bytes

        try:
            return _read_bytes(safe_join(root, e["path"]))
        except (MeshError, DatasetError):
            return None  # the worker tries the path and reports why it cannot

    tasks = (delayed(process_entry)(str(root), e, settings, threads, read(e))
             for k in todo for i, e in enumerate(chunks[k]) if (k, i) not in cached)
    with ctx:
        results = Parallel(n_jobs=jobs, return_as="generator")(tasks) if n_todo else iter(())
        m = _collect(results, cached, partial, todo, chunks, chunk_meta, done, out, count, settings, entries, split,
                     cfg, classes, n_todo, progress, tqdm)
    shutil.rmtree(partial, ignore_errors=True)
    return m


def _save_partial(path: Path, r: dict) -> None:
    """One finished object of an unfinished shard, so that a rerun need not redo it."""
    meta = {k: v for k, v in r.items() if k not in ("voxels", "entropy", "png")}
    arrays = {"meta": np.array(json.dumps(meta))}
    if "png" in r:
        arrays.update(voxels=np.frombuffer(r["voxels"], np.uint8), entropy=r["entropy"],
                      png=np.frombuffer(b"".join(r["png"]), np.uint8),
                      png_sizes=np.array([len(p) for p in r["png"]], np.int64))
    tmp = path.with_name(f".{path.name}.tmp")
    with open(tmp, "wb") as f:
        np.savez(f, **arrays)
    os.replace(tmp, path)


def _load_partial(path: Path, entry: dict) -> dict | None:
    if not path.is_file():
        return None
    try:
        with np.load(path, allow_pickle=False) as z:
            r = json.loads(str(z["meta"]))
            if r.get("object_id") != entry["object_id"] or r.get("source_sha256", entry["sha256"]) != entry["sha256"]:
                return None
            if "reject" not in r:
                ends = np.cumsum(z["png_sizes"])
                buf = z["png"].tobytes()
                r.update(voxels=z["voxels"].tobytes(), entropy=z["entropy"].astype(np.float32),
                         png=[buf[a:b] for a, b in zip(np.r_[0, ends[:-1]], ends)])
            return r
    except Exception:  # a damaged leftover: just redo that object
        return None


def _dask_client(address: str):
    try:
        from distributed import Client
    except ImportError:
        raise DatasetError("the dask backend needs dask.distributed: pip install 'more-data[dask]'") from None
    try:
        return Client(address, timeout="10s")
    except OSError as e:
        raise DatasetError(f"cannot reach the Dask scheduler at {address}: {e}") from None


def _collect(results, cached, partial, todo, chunks, chunk_meta, done, out, count, settings, entries, split, cfg,
             classes, n_todo, progress, tqdm):
    pending = sum(len(chunks[k]) for k in todo)
    bar = tqdm(total=len(entries), initial=len(entries) - pending, desc=f"render {split}", unit="obj",
               disable=not progress or None, dynamic_ncols=True)
    try:
        for k in todo:
            rows, rejects = [], []
            for i in range(len(chunks[k])):
                r = cached.get((k, i))
                if r is None:
                    r = next(results)
                    _save_partial(partial / f"{k:05d}-{i:05d}.npz", r)
                (rejects if "reject" in r else rows).append(r)
                bar.update(1)
            meta = {**chunk_meta(k), "rejects": [{x: r[x] for x in ("object_id", "source", "reject")}
                                                 for r in rejects], "rows": len(rows)}
            write_shard(out, k, count, settings.format, rows, meta, settings.rig.n_views)
            done[k] = meta
            for p in partial.glob(f"{k:05d}-*.npz"):
                p.unlink()
    finally:
        bar.close()
        if hasattr(results, "close"):
            results.close()

    shards, rejects, n_obj = [], [], 0
    for k in range(count):
        shards.append({**shard_record(out, k, count, settings.format), "rows": done[k]["rows"]})
        rejects += [{"object_id": r["object_id"], "source": r["source"], "reason": r["reject"]}
                    for r in done[k]["rejects"]]
        n_obj += done[k]["rows"]
    manifest = {
        "schema_version": SCHEMA_VERSION,
        "format": settings.format,
        "split": split,
        "config": cfg,
        "params": settings.params(),
        "classes": list(classes),
        "counts": {"inputs": len(entries), "objects": n_obj, "views": n_obj * settings.rig.n_views,
                   "rejected": len(rejects)},
        "shards": shards,
        "rejects": rejects,
    }
    write_json(out / "manifest.json", manifest)
    return manifest
