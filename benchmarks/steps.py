"""Per-step timing of the per-object data path on a folder of meshes.

    python benchmarks/steps.py ../shared/modelnet-sample/ModelNet10 --split test --renderer open3d

Prints median and mean milliseconds per object for each step (load, normalize,
voxelize, render, encode, entropy, png) and the total, single process.
"""

from __future__ import annotations

import argparse
import os
import platform
import statistics
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from pipeline import Rig, encode_depth, load_mesh, make_renderer, normalize, view_entropies, voxelize  # noqa: E402
from pipeline.depth import png_bytes  # noqa: E402


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("root", type=Path, help="folder searched recursively for .off files")
    ap.add_argument("--split", default=None, help="only files under a folder of this name (train/test)")
    ap.add_argument("--renderer", default="open3d", choices=["open3d", "pyrender"])
    ap.add_argument("--limit", type=int, default=None)
    ap.add_argument("--threads", type=int, default=1, help="Open3D ray-casting threads (default 1: one core)")
    args = ap.parse_args(argv)

    files = sorted(p for p in args.root.rglob("*.off") if args.split is None or args.split in p.parts)
    files = files[: args.limit] if args.limit else files
    if not files:
        sys.exit(f"no .off files under {args.root}")
    rig = Rig()
    kw = {"threads": args.threads} if args.renderer == "open3d" else {}
    renderer = make_renderer(args.renderer, rig, **kw)
    renderer(*box())  # warm-up: context creation, first-call costs
    steps = {k: [] for k in ("load", "normalize", "voxelize", "render", "encode", "entropy", "png", "total")}
    for p in files:
        t0 = time.perf_counter()
        v, f = load_mesh(p)
        t1 = time.perf_counter()
        n, _ = normalize(v, f)
        t2 = time.perf_counter()
        voxelize(n, f)
        t3 = time.perf_counter()
        d = renderer(n, f)
        t4 = time.perf_counter()
        u = encode_depth(d)
        t5 = time.perf_counter()
        view_entropies(u)
        t6 = time.perf_counter()
        for img in u:
            png_bytes(img)
        t7 = time.perf_counter()
        for k, a, b in zip(steps, (t0, t1, t2, t3, t4, t5, t6, t0), (t1, t2, t3, t4, t5, t6, t7, t7)):
            steps[k].append((b - a) * 1000)
    print(f"{len(files)} meshes from {args.root} (split {args.split or 'all'}), renderer {args.renderer}, "
          f"{platform.processor() or platform.machine()}, {os.cpu_count()} cpus, 1 process")
    print(f"{'step':<10} {'median ms':>10} {'mean ms':>10} {'max ms':>10}")
    for k, xs in steps.items():
        print(f"{k:<10} {statistics.median(xs):>10.1f} {statistics.mean(xs):>10.1f} {max(xs):>10.1f}")
    print(f"objects/s (one process): {1000 * len(files) / sum(steps['total']):.2f}")


def box():
    import trimesh

    m = trimesh.creation.box((0.5, 0.4, 0.3))
    return m.vertices, m.faces


if __name__ == "__main__":
    main()
