"""What adding meshes to a built dataset costs: a clean build against a grown one.

    python benchmarks/growth.py ROOT [--split train] [--add 10] [--jobs 2] [--work DIR]

ROOT is a ModelNet-style folder (e.g. the full ModelNet10). The benchmark lists the split
(a listing file in --work, so no mesh is copied), then

1. builds the whole split without an object cache (the clean build, timed);
2. builds it without ``--add`` meshes (spread over the split) with an object cache;
3. adds them back and builds again with the cache (the growth, timed);

and prints both times, what the grown build's render log says it rendered, and whether
its shards equal the clean build's, byte for byte.
"""

import argparse
import csv
import platform
import shutil
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from pipeline.config import DataSpec  # noqa: E402
from pipeline.data.build import render_split  # noqa: E402
from pipeline.data.dataset import scan  # noqa: E402
from pipeline.data.listing import list_tree, read_listing  # noqa: E402


def files(d: Path) -> dict:
    return {p.name: p.read_bytes() for p in sorted(d.iterdir()) if p.is_file()}


def write_listing(path: Path, rows) -> Path:
    with open(path, "w", newline="", encoding="utf-8") as f:
        w = csv.writer(f)
        w.writerow(["path", "class", "split"])
        w.writerows(rows)
    return path


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("root", type=Path, help="a ModelNet-style folder")
    ap.add_argument("--split", default="train")
    ap.add_argument("--add", type=int, default=10, help="meshes to add")
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--work", type=Path, default=None, help="scratch folder (default: a temp folder)")
    a = ap.parse_args()
    work = a.work or Path(tempfile.mkdtemp(prefix="growth-"))
    work.mkdir(parents=True, exist_ok=True)
    root = a.root.resolve()
    _, paths = list_tree(root, a.split)
    rows = [(p.relative_to(root).as_posix(), p.parent.parent.name, a.split) for p in paths]
    step = max(1, len(rows) // a.add)
    added = set(range(step // 2, len(rows), step)[: a.add])
    spec = DataSpec()

    def build(listing_rows, out, cache, name):
        listing = write_listing(work / f"{name}.csv", listing_rows)
        # the listing lives in --work, its paths relative to ROOT: read it against ROOT
        listed = read_listing(root, listing)
        classes, entries = scan(root, a.split, jobs=a.jobs, listed=listed)
        logs = []
        t = time.perf_counter()
        render_split(root, entries, classes, out, a.split, spec, jobs=a.jobs, progress=False,
                     object_cache=cache, log=logs.append)
        return time.perf_counter() - t, logs[-1]

    print(f"{a.split}: {len(rows)} meshes under {root}; {platform.processor() or platform.machine()}, "
          f"--jobs {a.jobs}", flush=True)
    clean_s, clean_log = build(rows, work / "clean", None, "all")
    print(f"clean build:  {clean_s:7.1f} s  ({clean_log})", flush=True)
    cache = work / "objects"
    shutil.rmtree(cache, ignore_errors=True)
    first_s, first_log = build([r for i, r in enumerate(rows) if i not in added], work / "grown", cache, "fewer")
    print(f"build without {len(added)} meshes, filling the cache: {first_s:7.1f} s  ({first_log})", flush=True)
    grow_s, grow_log = build(rows, work / "grown", cache, "all")
    print(f"grown build (+{len(added)} meshes): {grow_s:7.1f} s  ({grow_log})", flush=True)
    same = files(work / "clean") == files(work / "grown")
    print(f"grown shards equal the clean build's, byte for byte: {same}")
    print(f"cost of adding {len(added)} meshes: {grow_s:.1f} s against {clean_s:.1f} s for a clean build "
          f"({clean_s / grow_s:.1f}x less)")
    if not a.work:
        shutil.rmtree(work, ignore_errors=True)
    sys.exit(0 if same else 1)


if __name__ == "__main__":
    main()
