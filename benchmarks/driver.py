"""How many objects per second the render driver can take before it, not the cluster, is the limit.

    python benchmarks/driver.py [ROOT] [--objects 2000] [--workers 2] [--render 96]

Renders a few real meshes once (ROOT, default the ModelNet sample), then feeds the driver
precomputed object rows as fast as a cluster could, two ways, and prints objects/s and MB/s
of each while the shards are written:

- ``write``: rows handed to :class:`pipeline.data.shards.ShardWriter` in this process (the
  driver's own ceiling: Parquet encoding, compression, files);
- ``cluster``: a Dask ``LocalCluster`` (loopback, ``--workers`` processes) whose tasks return
  the cached rows, gathered in input order as ``render_split`` does and written (the
  ceiling with the transfer of every object's PNGs to the driver);
- ``tasks``: the same cluster, each task writing a whole shard of ``--task-shard`` cached rows
  itself (:func:`pipeline.data.tasks.write_objects`) and sending back only its record, which
  the driver keeps as ``render.write_shards: workers`` does; the driver's CPU time per shard
  gives its ceiling at the default shard size.

Then it renders ``--render`` real test meshes of ROOT for real, with :func:`render_split` on
that cluster, once per ``render.write_shards`` (``driver``: every object comes back and the
driver writes the shards; ``workers``: a task renders and writes a whole shard, the driver
records it and writes the manifest), checks the two builds are the same bytes, and prints
the driver process's CPU time per object: one driver can take at most 1 / that objects/s.

Divide by the per-core render rate (``more-data bench``) for the worker cores one driver feeds.
"""

import argparse
import platform
import sys
import tempfile
import time
from dataclasses import replace
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from pipeline.config import DataSpec  # noqa: E402
from pipeline.data.build import render_split  # noqa: E402
from pipeline.data.plan import RenderPlan  # noqa: E402
from pipeline.data.tasks import ShardDone, process_entry, write_objects  # noqa: E402
from pipeline.data.dataset import scan  # noqa: E402
from pipeline.data.shards import ObjectRow, ShardWriter, shard_record  # noqa: E402


def cached_row(i: int, rows: list) -> ObjectRow:
    """Worker task: the i-th precomputed row (renamed), as fast as a worker could answer."""
    r = rows[i % len(rows)]
    return replace(r, object_id=f"{r.object_id}-{i:06d}")


def cached_shard(k: int, rows: list, per_shard: int, out: str, spec: DataSpec) -> ShardDone:
    """Worker task: shard ``k`` of ``per_shard`` precomputed rows, written by the worker; its record."""
    objects = (cached_row(k * per_shard + i, rows) for i in range(per_shard))
    meta = write_objects(Path(out), k, 10 ** 4, spec, {"n_azimuths": spec.rig.n_azimuths}, objects)
    return ShardDone(k, meta, shard_record(Path(out), k, 10 ** 4, spec.format), 0)


def write(rows_iter, out: Path, spec: DataSpec, per_shard: int) -> tuple[int, int]:
    """Write rows into shards of ``per_shard`` objects; (objects, bytes on disk)."""
    n, k, writer = 0, 0, None
    for r in rows_iter:
        if writer is None:
            writer = ShardWriter(out, k, 10 ** 4, "parquet", spec.rig.n_views, spec.rig.n_azimuths)
        writer.add(r)
        n += 1
        if n % per_shard == 0:
            writer.close({"n_azimuths": spec.rig.n_azimuths, "image_size": spec.rig.image_size})
            writer, k = None, k + 1
    if writer is not None:
        writer.close({"n_azimuths": spec.rig.n_azimuths, "image_size": spec.rig.image_size})
    return n, sum(p.stat().st_size for p in out.iterdir())


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("root", nargs="?", type=Path, default=Path("../shared/modelnet-sample/ModelNet10"))
    ap.add_argument("--objects", type=int, default=2000, help="rows to feed the driver")
    ap.add_argument("--workers", type=int, default=2, help="LocalCluster worker processes")
    ap.add_argument("--meshes", type=int, default=20, help="real meshes rendered once to make the rows")
    ap.add_argument("--render", type=int, default=96, help="real meshes rendered by render_split per writer")
    ap.add_argument("--shard-size", type=int, default=16, help="objects per shard of those builds")
    ap.add_argument("--task-shard", type=int, default=100, help="objects per shard a task writes (tasks)")
    a = ap.parse_args()
    spec = DataSpec()
    _, entries = scan(a.root, "test")
    rows = [r for r in (process_entry(str(a.root), e.to_dict(), spec) for e in entries[: a.meshes])
            if isinstance(r, ObjectRow)]
    mb = sum(len(p) for r in rows for p in r.png) / len(rows) / 2 ** 20
    print(f"{len(rows)} real objects rendered once ({mb:.2f} MB of PNGs each); {a.objects} rows per run; "
          f"{platform.processor() or platform.machine()}", flush=True)
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "write"
        out.mkdir()
        t = time.perf_counter()
        n, size = write((cached_row(i, rows) for i in range(a.objects)), out, spec, spec.objects_per_shard)
        s = time.perf_counter() - t
        print(f"write:   {n / s:8.1f} objects/s  {size / 2 ** 20 / s:7.1f} MB/s written  ({s:.1f} s)", flush=True)

        import distributed

        with distributed.LocalCluster(n_workers=a.workers, threads_per_worker=1, processes=True, host="127.0.0.1",
                                      dashboard_address=None) as cluster, distributed.Client(cluster) as client:
            held = client.scatter(rows, broadcast=True)   # every worker holds the rows: tasks carry an index
            out = Path(tmp) / "cluster"
            out.mkdir()
            t = time.perf_counter()
            futures = client.map(cached_row, range(a.objects), rows=held, pure=False)
            n, size = write((f.result() for f in futures), out, spec, spec.objects_per_shard)
            s = time.perf_counter() - t
            print(f"cluster: {n / s:8.1f} objects/s  {size / 2 ** 20 / s:7.1f} MB/s written  ({s:.1f} s)", flush=True)
            tasks(client, held, rows, a.objects // a.task_shard, a.task_shard, spec, Path(tmp))
            render_both(a.root, entries[: a.render], replace(spec, shard_size=a.shard_size),
                        cluster.scheduler_address, Path(tmp))


def tasks(client, held, rows: list, n_shards: int, per_shard: int, spec: DataSpec, tmp: Path) -> None:
    """Shards written by the workers, the driver keeping each one's record (as RenderPlan does)."""
    import distributed

    out = tmp / "tasks"
    out.mkdir()
    plan = RenderPlan(out, "test", spec, [], [], "bench", [[]] * n_shards)
    t, c = time.perf_counter(), time.process_time()
    futures = client.map(cached_shard, range(n_shards), rows=held, per_shard=per_shard, out=str(out), spec=spec,
                         pure=False)
    for f in distributed.as_completed(futures):
        done = f.result()
        plan.shard_written(done.index, done.meta, done.record)
    s, cpu = time.perf_counter() - t, time.process_time() - c
    n, size = n_shards * per_shard, sum(p.stat().st_size for p in out.glob("*.parquet"))
    per_shard_cpu = cpu / n_shards
    print(f"tasks:   {n / s:8.1f} objects/s  {size / 2 ** 20 / s:7.1f} MB/s written by the workers  ({s:.1f} s); "
          f"driver CPU {per_shard_cpu * 1e3:.1f} ms per shard, so at {spec.objects_per_shard} objects per shard one "
          f"driver takes at most {spec.objects_per_shard / per_shard_cpu:,.0f} objects/s", flush=True)


def render_both(root: Path, entries: list, spec: DataSpec, scheduler: str, tmp: Path) -> None:
    """render_split on the cluster, per writer, of a quarter of ``entries`` and of all of them:
    wall time and the driver's CPU time; the difference between the two sizes is the driver's
    CPU per added object (the fixed cost of a build, client, plan and manifest, drops out, and
    so does, measured first, what a connected driver burns per second while it waits)."""
    classes = sorted({e.class_name for e in entries})
    entries = [{**e.to_dict(), "label": classes.index(e.class_name)} for e in entries]
    for writer in ("driver", "workers"):   # warm the workers (compiled kernels, renderers) first
        render_split(root, entries[:4], classes, tmp / f"warm-{writer}", "test", spec, scheduler=scheduler,
                     write_shards=writer, progress=False)
    import distributed

    with distributed.Client(scheduler):   # what a connected, waiting driver burns per second
        c = time.process_time()
        time.sleep(5)
        idle = (time.process_time() - c) / 5
    print(f"render_split: a driver connected to the scheduler and waiting uses {idle * 1e3:.0f} ms of CPU per "
          f"second; that is taken off the figures below", flush=True)
    built, n, small = {}, len(entries), len(entries) // 4
    for writer, ship in (("driver", True), ("driver", False), ("workers", True), ("workers", False)):
        cpu, walls = {}, {}
        for size in (small, n):
            out = tmp / f"render-{writer}-{ship}-{size}"
            t, c = time.perf_counter(), time.process_time()
            render_split(root, entries[:size], classes, out, "test", spec, scheduler=scheduler, write_shards=writer,
                         ship_meshes=ship, progress=False)
            walls[size], cpu[size] = time.perf_counter() - t, time.process_time() - c
        wall = walls[n]
        built[writer, ship] = {p.name: p.read_bytes() for p in sorted(out.iterdir()) if p.is_file()}
        per = (cpu[n] - cpu[small] - idle * (walls[n] - walls[small])) / (n - small)
        how = f"{writer}, {'meshes shipped' if ship else 'shared root'}"
        ceiling = (f"{per * 1e3:.2f} ms per added object, so one driver takes at most {1 / per:,.0f} objects/s"
                   if per > 1e-4 else "under 0.1 ms per added object: too little to measure here")
        print(f"render_split ({how:24s}): {n} objects in {wall:.1f} s ({n / wall:.1f} objects/s on the cluster); "
              f"driver CPU {cpu[small]:.2f} s for {small} objects, {cpu[n]:.2f} s for {n}: {ceiling}", flush=True)
    same = all(b == built["driver", True] for b in built.values())
    print(f"the four builds are {'byte-identical' if same else 'DIFFERENT'} ({len(built['driver', True])} files)")
    if not same:
        raise SystemExit(1)


if __name__ == "__main__":
    main()
