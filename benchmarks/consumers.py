"""Shard and row-group sizes of a build, and how fast other tools read it.

    python benchmarks/consumers.py OUT [--split test] [--wds DIR]

Prints, for every finished split under OUT: shards, their sizes (MB) and row-group sizes;
then, for ``--split``: duckdb's count over the views, Hugging Face ``datasets`` loading the
views (arrow cache) and streaming them, the WebDataset export (time, size) and reading it
back, and the PyTorch ShardStream with two DataLoader workers. Figures are wall-clock on
this machine, each measured once.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from pipeline.data.shards import SplitReader  # noqa: E402

MB = 1e6


def sizes(split: Path) -> None:
    import pyarrow.parquet as pq

    r = SplitReader(split)
    for kind in ("views", "objects"):
        files = r.files(kind)
        mb = [f.stat().st_size / MB for f in files]
        groups = [md.row_group(g) for md in (pq.ParquetFile(f).metadata for f in files)
                  for g in range(md.num_row_groups)]
        comp = [sum(g.column(c).total_compressed_size for c in range(g.num_columns)) / MB for g in groups]
        raw = [g.total_byte_size / MB for g in groups]
        print(f"  {kind:7s}: {len(files)} shard(s), {sum(mb):.1f} MB; shard MB min/median/max "
              f"{min(mb):.1f}/{statistics.median(mb):.1f}/{max(mb):.1f}; {len(groups)} row groups, "
              f"median {statistics.median(comp):.2f} MB on disk, {statistics.median(raw):.2f} MB uncompressed, "
              f"max {max(raw):.2f} MB")


def timed(label: str, fn):
    t = time.perf_counter()
    out = fn()
    dt = time.perf_counter() - t
    print(f"  {label}: {dt:.1f} s" + (f" ({out})" if out is not None else ""))
    return out


def readers(split: Path, wds_dir: Path | None) -> None:
    import os

    os.environ.setdefault("HF_DATASETS_OFFLINE", "1")
    r = SplitReader(split)
    n_views = r.manifest["counts"]["views"]

    import duckdb

    db = duckdb.connect()
    timed("duckdb count(*) over views-*.parquet",
          lambda: db.execute(f"SELECT count(*) FROM '{split}/views-*.parquet'").fetchone()[0])

    import datasets

    with tempfile.TemporaryDirectory() as cache:
        ds = timed("datasets.load_dataset(views) into a fresh arrow cache",
                   lambda: datasets.load_dataset(str(split), "views", split=split.name, cache_dir=cache))
        t = time.perf_counter()
        k = min(len(ds), 6000)
        for i in range(k):
            ds[i]["depth"].load()
        print(f"  datasets random-access rows with PNG decode: {k / (time.perf_counter() - t):.0f} rows/s")
    stream = datasets.load_dataset(str(split), "views", split=split.name, streaming=True)
    t = time.perf_counter()
    k = 0
    for row in stream:
        row["depth"].load()
        k += 1
        if k == 6000:
            break
    print(f"  datasets streaming with PNG decode: {k / (time.perf_counter() - t):.0f} rows/s")

    from pipeline.data.export import export_wds

    out = wds_dir or Path(tempfile.mkdtemp())
    m = timed(f"more-data export --format wds -> {out}", lambda: export_wds(split, out, progress=False)["samples"])
    tars = sorted(out.glob("*.tar*"))
    print(f"  webdataset: {len(tars)} tar(s), {sum(p.stat().st_size for p in tars) / MB:.1f} MB")
    import webdataset as wds

    t = time.perf_counter()
    k = sum(1 for _ in wds.WebDataset([str(p) for p in tars], shardshuffle=False).decode("l8"))
    dt = time.perf_counter() - t
    print(f"  webdataset read + decode: {k} samples in {dt:.1f} s ({k * r.n_views / dt:.0f} views/s)")
    del m

    from pipeline.learn.torchdata import ShardStream, loader

    t = time.perf_counter()
    k = sum(len(b[1]) for b in loader(ShardStream(split, "views", shuffle=2048), batch=256, workers=2))
    dt = time.perf_counter() - t
    print(f"  ShardStream views, 2 workers, shuffle 2048: {k} of {n_views} rows in {dt:.1f} s ({k / dt:.0f} rows/s)")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("out", type=Path)
    ap.add_argument("--split", default="test")
    ap.add_argument("--wds", type=Path, default=None, help="where to write the WebDataset export (default: a temp dir)")
    a = ap.parse_args()
    for split in sorted(p for p in a.out.iterdir() if (p / "manifest.json").is_file()):
        print(f"{split}:")
        sizes(split)
    print(f"{a.out / a.split}, readers:")
    readers(a.out / a.split, a.wds)


if __name__ == "__main__":
    main()
