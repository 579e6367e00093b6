"""How many objects per second the render driver can take before it, not the cluster, is the limit.

    python benchmarks/driver.py [ROOT] [--objects 2000] [--workers 2]

Renders a few real meshes once (ROOT, default the ModelNet sample), then feeds the driver
precomputed object rows as fast as a cluster could, two ways, and prints objects/s and MB/s
of each while the shards are written:

- ``write``: rows handed to :class:`pipeline.data.shards.ShardWriter` in this process (the
  driver's own ceiling: Parquet encoding, compression, files);
- ``cluster``: a Dask ``LocalCluster`` (loopback, ``--workers`` processes) whose tasks return
  the cached rows, gathered in input order as ``render_split`` does and written (the
  ceiling with the transfer of every object's PNGs to the driver).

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
from pipeline.data.build import process_entry  # noqa: E402
from pipeline.data.dataset import scan  # noqa: E402
from pipeline.data.shards import ObjectRow, ShardWriter  # noqa: E402


def cached_row(i: int, rows: list) -> ObjectRow:
    """Worker task: the i-th precomputed row (renamed), as fast as a worker could answer."""
    r = rows[i % len(rows)]
    return replace(r, object_id=f"{r.object_id}-{i:06d}")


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
            print(f"cluster: {n / s:8.1f} objects/s  {size / 2 ** 20 / s:7.1f} MB/s written  ({s:.1f} s)")


if __name__ == "__main__":
    main()
