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

import os
import shutil
from collections.abc import Callable
from pathlib import Path

from ..config import DataSpec, RenderConfig
from ..core.errors import DatasetError, DiskFullError, MeshError
from ..core.fileio import write_json
from .card import write_split_card
from .cluster import dask_client
from .dataset import Entry, Prepared, safe_join
from .fingerprint import library_versions
from .lock import split_lock
from .objects import ObjectCache
from .plan import RenderPlan, plan_split, solo_entries, space_needed
from .shards import SCHEMA_VERSION, shard_names
from .store import SplitUpload, is_url
from .tasks import ShardTask, process_entry, render_shard, write_objects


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
            client = dask_client(scheduler, log)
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
        for x in m.get("missing_materials", []):
            log(f"warning: {x['object_id']} ({x['source']}): {'; '.join(x['missing'])}; "
                f"rendered with the default material (render.strict: true rejects it)")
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
    shards, rejects, fallbacks, n_obj = [], [], [], 0
    for k in range(plan.count):
        shards.append({**plan.record(k), "rows": plan.done[k]["rows"]})
        rejects += [{"object_id": r["object_id"], "source": r["source"], "reason": r["reject"]}
                    for r in plan.done[k]["rejects"]]
        fallbacks += plan.done[k].get("missing_materials", [])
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
        **({"missing_materials": fallbacks} if fallbacks else {}),   # objects given the default material
    }
    write_split_card(out, manifest, plan.open_shard)
    write_json(out / "manifest.json", manifest)
    return manifest
