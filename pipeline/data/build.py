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

With ``write_shards="workers"`` the unit of work is a shard instead of an object: each
task renders one shard's objects and writes the shard itself, into the split's folder or
straight to a store (:class:`ShardTask`, :func:`render_shard`), and the driver records each
finished shard and writes only the manifest, so it no longer carries every object's bytes.
The shards are the same bytes either way.
"""

from __future__ import annotations

import hashlib
import json
import os
import shutil
from collections.abc import Callable, Iterable
from dataclasses import asdict, dataclass, field, fields
from pathlib import Path

import numpy as np

from ..config import DataSpec, RenderConfig
from ..core.errors import DatasetError, DiskFullError, MeshError
from ..core.fileio import atomic_write, write_json
from ..geometry.depth import png_bytes
from .card import write_split_card
from .dataset import Entry, Prepared, safe_join
from .lock import LOCK_NAME, split_lock
from .shards import SCHEMA_VERSION, ObjectRow, Reject, ShardWriter, read_shard_meta, shard_names, shard_record
from .store import SplitUpload, is_url

# The modules whose code shapes the shards' bytes: their hash is part of the config (and of
# the object cache's key); the render stage's deps in dvc.yaml hold them (tests/test_dvc.py).
RENDER_CODE = ("data/build.py", "data/dataset.py", "data/process.py", "data/shards.py", "core/jit.py",
               "geometry/depth.py", "geometry/entropy.py", "geometry/meshio.py", "geometry/normalize.py",
               "geometry/raster.py", "geometry/render.py", "geometry/rig.py", "geometry/voxelize.py")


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
    """Versions of what shapes the bytes of a build: Python, numpy, numba, trimesh, scipy,
    Pillow and zlib (PNG), pyarrow, and the depth backend's (raster: numba, listed already;
    open3d; or pyrender, PyOpenGL and the Mesa drivers' Debian package). Recorded in the
    manifest, not part of the config hash."""
    import platform
    import subprocess
    import zlib
    from importlib import metadata

    def version(dist):
        try:
            return metadata.version(dist)
        except metadata.PackageNotFoundError:
            return "not installed"

    names = ["numpy", "numba", "trimesh", "scipy", "pillow", "pyarrow"]
    names += {"open3d": ["open3d"], "pyrender": ["pyrender", "PyOpenGL"]}.get(renderer, [])
    out = {"python": platform.python_version(), "zlib": zlib.ZLIB_RUNTIME_VERSION,
           **{n.lower(): version(n) for n in names}}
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


# ---------------------------------------------------------------- worker side
_RENDERERS: dict = {}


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


def process_entry(root: str, entry: dict, spec: DataSpec, threads: int = 1,
                  data: bytes | None = None) -> ObjectRow | Reject:
    """Worker task: one manifest entry -> an object row (with PNGs) or a reject.

    ``data``: the mesh file's bytes, shipped with the task (remote workers that
    cannot read the dataset root); otherwise the worker reads ``root/path``.
    """
    from ..geometry.meshio import load_mesh, read_bytes
    from .process import process_mesh

    def reject(reason: str) -> Reject:
        return Reject(entry["object_id"], entry["path"], reason)

    if entry.get("error"):
        return reject(entry["error"])
    try:
        path = safe_join(root, entry["path"])
        if data is None:
            data = read_bytes(path)
        if hashlib.sha256(data).hexdigest() != entry["sha256"]:
            return reject("file changed since the manifest was made (sha256 differs)")
        v, f = load_mesh(path, data=data)
        obj = process_mesh(v, f, _renderer(spec, threads), spec)
    except MeshError as e:
        return reject(e.reason)
    except (OSError, DatasetError) as e:
        return reject(f"cannot read file: {e}")
    except Exception as e:  # a bug or a backend failure on this mesh: keep going, say what happened
        return reject(f"unexpected {type(e).__name__}: {e}")
    return ObjectRow(object_id=entry["object_id"], class_name=entry["class_name"], label=int(entry["label"]),
                     split=entry["split"], source=entry["path"], source_sha256=entry["sha256"],
                     voxels=np.packbits(obj.voxels.ravel()).tobytes(), entropy=obj.entropy.astype(np.float32),
                     png=[png_bytes(img) for img in obj.depth])


# ---------------------------------------------------------------- driver side
@dataclass
class RenderPlan:
    """One split's build: its entries cut into shards, what a previous run already finished,
    and where everything goes."""

    out: Path
    split: str
    spec: DataSpec
    classes: list[str]
    entries: list[dict]
    config: str                     # config hash: params + classes + shaping code
    chunks: list[list[dict]]        # shard k's entries
    done: dict = field(default_factory=dict)     # k -> metadata of a finished shard
    cached: dict = field(default_factory=dict)   # (k, i) -> finished object of an unfinished shard
    cache: ObjectCache | None = None             # objects rendered by earlier builds, by content
    upload: SplitUpload | None = None            # the store the split goes to (out is its staging)
    records: dict = field(default_factory=dict)  # k -> manifest record of a finished shard not in out
    counts: dict = field(default_factory=lambda: {"rendered": 0, "object cache": 0, "partial": 0})

    def finished(self, k: int, i: int, r: ObjectRow | Reject) -> None:
        """A newly rendered object: saved as a partial object and in the object cache."""
        _save_partial(self.partial / f"{k:05d}-{i:05d}.npz", r)
        if self.cache is not None:
            self.cache.put(r)
        self.counts["rendered"] += 1

    def report(self) -> str:
        kept = sum(len(self.chunks[k]) for k in range(self.count)) - sum(self.counts.values())
        return (f"render {self.split}: {self.counts['rendered']} objects rendered, {self.counts['object cache']} "
                f"from the object cache, {self.counts['partial']} from an interrupted run, {kept} in shards kept")

    @property
    def count(self) -> int:
        return len(self.chunks)

    @property
    def partial(self) -> Path:
        """Finished objects of unfinished shards, one file each."""
        return self.out / f".partial-{self.config}"

    @property
    def records_dir(self) -> Path:
        """Manifest records of the shards workers wrote to the store, one file each."""
        return self.out / f".shards-{self.config}"

    @property
    def todo(self) -> list[int]:
        return [k for k in range(self.count) if k not in self.done]

    def shard_written(self, k: int, meta: dict, record: dict | None = None) -> None:
        """Shard ``k`` is finished (``record``: its manifest record, if it is not in ``out``)."""
        self.done[k] = meta
        if record is not None:
            self.records[k] = record
            self.save_record(k, meta, record)
        elif self.upload is not None:
            for name in shard_names(k, self.count, self.spec.format):
                self.upload.put(self.out / name)
        for p in self.partial.glob(f"{k:05d}-*.npz"):
            p.unlink()

    def save_record(self, k: int, meta: dict, record: dict) -> None:
        self.records_dir.mkdir(exist_ok=True)
        write_json(self.records_dir / f"{k:05d}.json", {"meta": meta, "record": record})

    def record(self, k: int) -> dict:
        """Shard ``k``'s manifest record: file names and sha256s."""
        return self.records.get(k) or shard_record(self.out, k, self.count, self.spec.format)

    def open_shard(self, name: str):
        """A shard file of this split, here or (written by a worker) in the store, opened for reading."""
        if (self.out / name).is_file() or self.upload is None:
            return open(self.out / name, "rb")
        return self.upload.fs.open(f"{self.upload.path}/{name}", "rb")

    def untouched(self, k: int) -> bool:
        """Whether no object of unfinished shard ``k`` is held here yet (from the object
        cache, an interrupted run or the large-mesh pass): such a shard can go to a worker whole."""
        return not any((k, i) in self.cached for i in range(len(self.chunks[k])))

    def chunk_meta(self, k: int) -> dict:
        grid_n = self.spec.voxels.size
        return {"config": self.config, "split": self.split, "n_azimuths": self.spec.rig.n_azimuths,
                "image_size": self.spec.rig.image_size, "voxel_bytes": (grid_n ** 3 + 7) // 8,
                "inputs": [[e["object_id"], e["sha256"]] for e in self.chunks[k]]}

    def missing(self) -> list[tuple[int, int, dict]]:
        """``(shard, index, entry)`` of every object still to compute, in order."""
        return [(k, i, e) for k in self.todo for i, e in enumerate(self.chunks[k]) if (k, i) not in self.cached]


def plan_split(entries: list[dict], classes: list[str], out: Path, split: str, spec: DataSpec,
               cache: ObjectCache | None = None, upload: SplitUpload | None = None) -> RenderPlan:
    """The plan of a build into ``out``: finished shards of this very config are kept (and
    their finished objects, and those of ``cache``), everything else this package wrote
    there is removed. With ``upload``, shards the store holds with this config and inputs
    (written there by workers) are finished too."""
    size = spec.objects_per_shard
    count = (len(entries) + size - 1) // size
    plan = RenderPlan(out, split, spec, list(classes), entries, config_hash(spec, classes),
                      [entries[k * size:(k + 1) * size] for k in range(count)], cache=cache, upload=upload)

    def matches(metas, want):
        return all(m is not None and all(m.get(x) == want[x] for x in want) for m in metas)

    keep = set()
    for k in range(count):
        names = shard_names(k, count, spec.format)
        metas = [read_shard_meta(out / n) if (out / n).is_file() else None for n in names]
        want = plan.chunk_meta(k)
        if matches(metas, want):
            plan.done[k] = metas[1]
            keep.update(names)
        elif upload is not None and matches(metas := [upload.shard_meta(n) for n in names], want):
            plan.done[k] = metas[1]
            plan.records[k] = _stored_record(plan, k, metas[1])
    for p in out.iterdir():
        ours = p.name.startswith((".", "objects-", "views-")) or p.name == "manifest.json"
        if p.is_file() and p.name not in keep and p.name != LOCK_NAME and ours:
            p.unlink()
        elif p.is_dir() and p.name.startswith((".partial-", ".shards-")) and p not in (plan.partial,
                                                                                      plan.records_dir):
            shutil.rmtree(p, ignore_errors=True)
    plan.partial.mkdir(exist_ok=True)
    for k in plan.todo:
        for i, e in enumerate(plan.chunks[k]):
            r = _load_partial(plan.partial / f"{k:05d}-{i:05d}.npz", e)
            src = "partial"
            if r is None and cache is not None:
                r, src = cache.get(e), "object cache"
            if r is not None:
                plan.cached[k, i] = r
                plan.counts[src] += 1
    return plan


def _stored_record(plan: RenderPlan, k: int, meta: dict) -> dict:
    """The manifest record of shard ``k``, which the store holds: from the record its worker's
    task left (if it is of this very shard), else by reading the files back."""
    path = plan.records_dir / f"{k:05d}.json"
    try:
        saved = json.loads(path.read_text())
        if saved["meta"] == meta:
            return saved["record"]
    except (OSError, ValueError, KeyError):
        pass
    record = shard_record(plan.out, k, plan.count, plan.spec.format, sha256=plan.upload.sha256)
    plan.save_record(k, meta, record)
    return record


def render_split(root: str | Path, entries: list[Entry | dict], classes: list[str], out: str | Path, split: str,
                 spec: DataSpec, jobs: int = 0, progress: bool = True, scheduler: str | None = None,
                 ship_meshes: bool = True, solo_faces: int = RenderConfig.solo_faces, wait: bool = False,
                 log: Callable[[str], None] = lambda _: None, object_cache: str | Path | None = None,
                 upload: SplitUpload | None = None, write_shards: str = RenderConfig.write_shards) -> dict:
    """Render one split's entries into ``out`` (= ``OUT/<split>``); return the manifest written.

    ``jobs``: worker processes (0 = all cores, 1 = in this process). ``solo_faces``: with
    more than one job, meshes of more triangles than this (by the manifest's ``n_faces``)
    are done first, one at a time in a single worker process with nothing else running
    (:func:`solo_entries`), so the peak memory is that of one large mesh or of ``jobs``
    ordinary ones, never of several large ones together. ``scheduler``:
    the address of a Dask distributed scheduler (``tls://host:port``): the
    per-object work then runs on that cluster through joblib's dask backend, with
    the mesh bytes shipped in each task (``ship_meshes``) or read by the workers
    from ``root`` (a path they share). The output is byte-identical to a local build.

    ``write_shards``: ``driver`` (tasks return objects, written here in input order) or
    ``workers`` (a task renders and writes a whole shard, into ``out``, which the workers
    must then see, or into the store of ``upload``; shards some of whose objects are held
    here already, from the object cache or an interrupted run, are still finished here).

    ``object_cache``: a folder of objects rendered before (:class:`ObjectCache`, shared by
    every build that names it): only meshes it lacks are rendered, and ``log`` says how many.
    ``upload``: the store the split goes to (``out`` is then its staging folder): each shard
    written here is uploaded at once, and the store's old manifest is removed before any
    shard is rewritten; the caller uploads the manifest (:meth:`SplitUpload.finish`).

    One writer at a time: the split's lock (:func:`pipeline.data.lock.split_lock`) is held
    throughout; if another process holds it, :class:`~pipeline.data.lock.SplitLocked` at once,
    or with ``wait`` after it is done (``log`` says so).
    """
    entries = [e.to_dict() if isinstance(e, Entry) else dict(e) for e in entries]
    if not entries:
        raise DatasetError(f"split {split!r} has no input files")
    import contextlib

    from joblib import Parallel, delayed, parallel_config

    RenderConfig(write_shards=write_shards)   # validates
    out = Path(out)
    with split_lock(out, wait=wait, log=log):
        jobs = jobs or os.cpu_count() or 1
        threads = max(1, (os.cpu_count() or 1) // jobs)
        cache = ObjectCache(object_cache, spec) if object_cache else None
        plan = plan_split(entries, classes, out, split, spec, cache, upload)
        if upload is not None and plan.todo:
            upload.retire()
        if jobs > 1 and not scheduler:
            _render_solo(plan, solo_entries(plan.missing(), solo_faces), str(root), progress)
        ctx = contextlib.ExitStack()
        if scheduler:
            client = _dask_client(scheduler, log)
            ctx.callback(client.close)
            ctx.enter_context(parallel_config(backend="dask", wait_for_workers_timeout=60))
            jobs, threads = -1, 1

        def read(e):
            if not (scheduler and ship_meshes) or e.get("error"):
                return None
            from ..geometry.meshio import read_bytes

            try:
                return read_bytes(safe_join(root, e["path"]))
            except (MeshError, DatasetError):
                return None  # the worker tries the path and reports why it cannot

        whole = [k for k in plan.todo if plan.untouched(k)] if write_shards == "workers" else []
        target = upload.url if upload is not None else str(out.resolve())
        shard_cache = str(Path(object_cache).resolve()) if object_cache and not scheduler else None
        shard_tasks = (delayed(render_shard)(ShardTask(
            str(root), k, plan.count, plan.chunks[k], spec, plan.chunk_meta(k), target, threads,
            [read(e) for e in plan.chunks[k]] if scheduler and ship_meshes else None, shard_cache)) for k in whole)
        with ctx:
            try:
                if whole:
                    _gather_shards(plan, Parallel(n_jobs=jobs, return_as="generator_unordered")(shard_tasks),
                                   progress)
                missing = plan.missing()
                tasks = (delayed(process_entry)(str(root), e, spec, threads, read(e)) for _, _, e in missing)
                results = Parallel(n_jobs=jobs, return_as="generator")(tasks) if missing else iter(())
                _collect(plan, results, progress)
            except DiskFullError as e:
                raise e.needing(space_needed(plan), plan.out) from None
        m = _write_manifest(plan)
        shutil.rmtree(plan.partial, ignore_errors=True)
        log(plan.report())
        return m


def build_split(prepared: Prepared, out: str | Path, spec: DataSpec, run: RenderConfig, limit: int | None = None,
                progress: bool = True, wait: bool = False, log: Callable[[str], None] = lambda _: None,
                object_cache: str | Path | None = None, staging: str | Path = ".cache/staging") -> dict:
    """:func:`render_split` of a split's input manifest (the first ``limit`` entries), the
    work spread as ``run`` says (``jobs``, ``backend``, ``scheduler``, ``ship_meshes``,
    ``solo_faces``, ``write_shards``), with an optional :class:`ObjectCache` folder; return
    the split's manifest.

    ``out`` may be a store URL (:mod:`pipeline.data.store`): the split is staged in a folder
    under ``staging`` and goes to the store shard by shard, its manifest last."""
    from .store import staging_dir

    if run.backend == "dask" and not run.scheduler:
        raise ValueError("render.backend dask needs a scheduler address tls://HOST:PORT (render.scheduler)")
    entries = prepared.entries[:limit] if limit else prepared.entries
    upload, local = None, out
    if is_url(out):
        upload, local = SplitUpload(str(out)), staging_dir(str(out), staging)
        log(f"render {prepared.split}: staging in {local}, uploading to {upload.url}")
    m = render_split(prepared.root, entries, prepared.classes, local, prepared.split, spec, jobs=run.jobs,
                     progress=progress, scheduler=run.scheduler if run.backend == "dask" else None,
                     ship_meshes=run.ship_meshes, solo_faces=run.solo_faces, wait=wait, log=log,
                     object_cache=object_cache, upload=upload, write_shards=run.write_shards)
    if upload is not None:
        upload.finish(Path(local), m)
    return m


def build_summary(m: dict, out: str | Path) -> str:
    """One line on a finished split: objects, views, shards, rejects."""
    c = m["counts"]
    line = f"{m['split']}: {c['objects']} objects, {c['views']} views in {len(m['shards'])} shard(s) under {out}"
    return line + (f"; {c['rejected']} input(s) rejected (reasons in {out}/manifest.json)" if c["rejected"] else "")


def space_needed(plan: RenderPlan) -> int:
    """Bytes the unfinished shards of ``plan`` still need, estimated from what is on disk:
    the mean size of an object in finished shards and partial objects, times the objects of
    unfinished shards, twice (partial object and shard exist together until the shard lands)."""
    done = [plan.out / n for k in plan.done for n in shard_names(k, plan.count, plan.spec.format)]
    partial = list(plan.partial.glob("*.npz"))
    n_done = sum(plan.done[k]["rows"] for k in plan.done) + len(partial)
    size = sum(p.stat().st_size for p in done + partial if p.exists())
    per_object = size / n_done if n_done else 0
    left = sum(len(plan.chunks[k]) for k in range(plan.count) if k not in plan.done)
    return int(2 * per_object * left - sum(p.stat().st_size for p in partial))


def solo_entries(missing: list[tuple[int, int, dict]], solo_faces: int) -> list[tuple[int, int, dict]]:
    """The entries of ``missing`` too large to run beside others: more than ``solo_faces``
    triangles (entries without a count, or already rejected, are not)."""
    return [m for m in missing if not m[2].get("error") and (m[2].get("n_faces") or 0) > solo_faces]


def _render_solo(plan: RenderPlan, solo: list[tuple[int, int, dict]], root: str, progress: bool) -> None:
    """Compute ``solo`` one at a time in one fresh worker process (so this process does not
    keep the large meshes' memory), saving each as a finished partial object."""
    if not solo:
        return
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor

    from tqdm.auto import tqdm

    with ProcessPoolExecutor(max_workers=1, mp_context=multiprocessing.get_context("spawn")) as pool:
        for k, i, e in tqdm(solo, desc=f"render {plan.split}: large meshes, one at a time", unit="obj",
                            disable=not progress or None, dynamic_ncols=True):
            r = pool.submit(process_entry, root, e, plan.spec, os.cpu_count() or 1).result()
            plan.finished(k, i, r)
            plan.cached[k, i] = r


def _pack(r: ObjectRow) -> dict:
    """The arrays of an object's rendered content (voxels, entropy, PNGs) for ``np.savez``."""
    return {"voxels": np.frombuffer(r.voxels, np.uint8), "entropy": r.entropy,
            "png": np.frombuffer(b"".join(r.png), np.uint8), "png_sizes": np.array([len(p) for p in r.png], np.int64)}


def _unpack(z, **columns) -> ObjectRow:
    """An :class:`ObjectRow` from :func:`_pack`'s arrays and the other columns."""
    ends = np.cumsum(z["png_sizes"])
    buf = z["png"].tobytes()
    return ObjectRow(**columns, voxels=z["voxels"].tobytes(), entropy=z["entropy"].astype(np.float32),
                     png=[buf[a:b] for a, b in zip(np.r_[0, ends[:-1]], ends)])


def _save_partial(path: Path, r: ObjectRow | Reject) -> None:
    """One finished object of an unfinished shard, so that a rerun need not redo it."""
    if isinstance(r, Reject):
        arrays = {"meta": np.array(json.dumps({"reject": asdict(r)}))}
    else:
        meta = {f.name: getattr(r, f.name) for f in fields(r) if f.name not in ("voxels", "entropy", "png")}
        arrays = {"meta": np.array(json.dumps({"row": meta})), **_pack(r)}
    atomic_write(path, lambda f: np.savez(f, **arrays), durable=False)   # a damaged one is redone


def _load_partial(path: Path, entry: dict) -> ObjectRow | Reject | None:
    """A finished object saved by :func:`_save_partial` for this entry (None: none, another
    input, or damaged)."""
    if not path.is_file():
        return None
    try:
        with np.load(path, allow_pickle=False) as z:
            meta = json.loads(str(z["meta"]))
            if "reject" in meta:
                r = Reject(**meta["reject"])
                return r if r.object_id == entry["object_id"] else None
            m = meta["row"]
            if m["object_id"] != entry["object_id"] or m["source_sha256"] != entry["sha256"]:
                return None
            return _unpack(z, **m)
    except Exception:  # a damaged leftover: just redo that object
        return None


def object_config(spec: DataSpec) -> str:
    """Hash of what shapes one object's bytes: frame, voxels, rig, renderer and the shaping
    code (not the classes, ids, shard size or format)."""
    params = {k: v for k, v in spec.params().items() if k not in ("shard_size", "format")}
    blob = json.dumps({"schema": SCHEMA_VERSION, "params": params, "code": code_fingerprint()}, sort_keys=True)
    return hashlib.sha256(blob.encode()).hexdigest()[:16]


class ObjectCache:
    """Rendered objects by content, for every build and split that shares a folder: one file
    per mesh under ``root/<object_config>/``, named by the mesh file's sha256. A build with a
    cache renders only the meshes it has not rendered before with this config; an object's
    other columns (id, class, label, split, path) come from its manifest entry, so the rows,
    and the shards, are the bytes a build without the cache writes."""

    def __init__(self, root: str | Path, spec: DataSpec):
        self.dir = Path(root) / object_config(spec)

    def path(self, sha256: str) -> Path:
        return self.dir / sha256[:2] / f"{sha256}.npz"

    def get(self, entry: dict) -> ObjectRow | None:
        """The entry's object, if its mesh was rendered before (None: not, or a damaged file)."""
        if entry.get("error") or not self.path(entry["sha256"]).is_file():
            return None
        try:
            with np.load(self.path(entry["sha256"]), allow_pickle=False) as z:
                return _unpack(z, object_id=entry["object_id"], class_name=entry["class_name"],
                               label=int(entry["label"]), split=entry["split"], source=entry["path"],
                               source_sha256=entry["sha256"])
        except Exception:  # a damaged file: render it again
            return None

    def put(self, r: ObjectRow | Reject) -> None:
        if isinstance(r, ObjectRow):
            path = self.path(r.source_sha256)
            path.parent.mkdir(parents=True, exist_ok=True)
            atomic_write(path, lambda f: np.savez(f, **_pack(r)), durable=False)   # a damaged one is redone


LOOPBACK = ("127.", "localhost", "[::1]", "::1")


def insecure_scheduler(address: str) -> str | None:
    """Why ``address`` is unsafe to send work to (a ``tcp://`` scheduler off this machine), or None.

    A Dask scheduler reached over plain TCP runs whatever any client that reaches its port
    sends it, on every worker; ``tls://`` with certificates (mutual TLS) admits only holders
    of a certificate of the cluster's CA."""
    if not address.startswith("tcp://"):
        return None
    host = address[len("tcp://"):]
    if host.startswith(LOOPBACK):
        return None
    return (f"{address} is plain TCP: the scheduler and its workers run whatever code any client that "
            f"reaches the port sends, and the meshes and shards travel unencrypted. Use tls:// with "
            f"certificates (docs/scale-out.md).")


def _dask_client(address: str, log: Callable[[str], None] = lambda _: None):
    try:
        from distributed import Client
    except ImportError:
        raise DatasetError("the dask backend needs dask.distributed: pip install 'more-data[dask]'") from None
    why = insecure_scheduler(address)
    if why:
        import warnings

        warnings.warn(why, stacklevel=3)
        log(f"warning: {why}")
    try:
        return Client(address, timeout="10s")
    except OSError as e:
        raise DatasetError(f"cannot reach the Dask scheduler at {address}: {e}") from None
    except (TypeError, ValueError) as e:   # e.g. tls:// without certificates configured
        raise DatasetError(f"cannot connect to the Dask scheduler at {address}: {e} (a tls:// scheduler needs "
                           f"the distributed.comm.tls settings: docs/scale-out.md)") from None


def shard_meta(chunk_meta: dict, rejects: list[Reject], rows: int) -> dict:
    """A shard's metadata: its inputs' (:meth:`RenderPlan.chunk_meta`), rejects and rows."""
    return {**chunk_meta, "rejects": [{"object_id": r.object_id, "source": r.source, "reject": r.reason}
                                      for r in rejects], "rows": rows}


def write_objects(out: Path, k: int, count: int, spec: DataSpec, chunk_meta: dict,
                  objects: Iterable[ObjectRow | Reject]) -> dict:
    """Write shard ``k`` of ``count`` into ``out`` from its objects, in input order (rows for
    the accepted ones, the rejects in its metadata); return the metadata."""
    writer = ShardWriter(out, k, count, spec.format, spec.rig.n_views, spec.rig.n_azimuths)
    try:
        rows, rejects = 0, []
        for r in objects:
            if isinstance(r, Reject):
                rejects.append(r)
            else:
                writer.add(r)
                rows += 1
        meta = shard_meta(chunk_meta, rejects, rows)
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
                    cache.put(r)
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


def _gather_shards(plan: RenderPlan, results, progress: bool) -> None:
    """Record each shard a worker wrote, as it finishes (in any order)."""
    from tqdm.auto import tqdm

    todo = sum(len(plan.chunks[k]) for k in plan.todo if plan.untouched(k))
    bar = tqdm(total=todo, desc=f"render {plan.split}: shards written by the workers", unit="obj",
               disable=not progress or None, dynamic_ncols=True)
    try:
        for done in results:
            k = done.index
            if plan.upload is None and not all((plan.out / n).is_file() for n in shard_names(k, plan.count,
                                                                                           plan.spec.format)):
                raise DatasetError(f"{plan.out}: a worker wrote shard {k} into this folder on its own machine; "
                                   f"with render.write_shards: workers, give a store URL or a folder every "
                                   f"worker shares")
            plan.shard_written(k, done.meta, done.record if plan.upload is not None else None)
            plan.counts["rendered"] += done.rendered
            plan.counts["object cache"] += len(plan.chunks[k]) - done.rendered
            bar.update(len(plan.chunks[k]))
    finally:
        bar.close()
        if hasattr(results, "close"):
            results.close()


def _collect(plan: RenderPlan, results, progress: bool) -> None:
    """Write each unfinished shard as its objects arrive (in input order, one row group at a
    time)."""
    from tqdm.auto import tqdm

    pending = sum(len(plan.chunks[k]) for k in plan.todo)
    if not pending:
        return
    bar = tqdm(total=len(plan.entries), initial=len(plan.entries) - pending, desc=f"render {plan.split}",
               unit="obj", disable=not progress or None, dynamic_ncols=True)

    def arrivals(k):
        for i in range(len(plan.chunks[k])):
            r = plan.cached.pop((k, i), None)
            if r is None:
                r = next(results)
                plan.finished(k, i, r)
            bar.update(1)
            yield r

    try:
        for k in plan.todo:
            plan.shard_written(k, write_objects(plan.out, k, plan.count, plan.spec, plan.chunk_meta(k), arrivals(k)))
    finally:
        bar.close()
        if hasattr(results, "close"):
            results.close()


def _write_manifest(plan: RenderPlan) -> dict:
    """The split's manifest, from every shard's metadata and record, and its card; written last."""
    spec, out = plan.spec, plan.out
    shards, rejects, n_obj = [], [], 0
    for k in range(plan.count):
        shards.append({**plan.record(k), "rows": plan.done[k]["rows"]})
        rejects += [{"object_id": r["object_id"], "source": r["source"], "reason": r["reject"]}
                    for r in plan.done[k]["rejects"]]
        n_obj += plan.done[k]["rows"]
    manifest = {
        "schema_version": SCHEMA_VERSION,
        "format": spec.format,
        "split": plan.split,
        "config": plan.config,
        "params": spec.params(),
        "versions": library_versions(spec.renderer),
        "classes": list(plan.classes),
        "counts": {"inputs": len(plan.entries), "objects": n_obj, "views": n_obj * spec.rig.n_views,
                   "rejected": len(rejects)},
        "shards": shards,
        "rejects": rejects,
    }
    write_split_card(out, manifest, plan.open_shard)
    write_json(out / "manifest.json", manifest)
    return manifest
