"""How long each consumer layout's export of a split takes, beside copying the split's bytes.

    python benchmarks/layouts.py SPLITS... [--root MESHES] [--jobs N] [--points N] [--formats points ...]

Each SPLIT is a finished split folder (OUT/<split>); every format its build can serve is
exported once (mvcnn from a circle-12 build, viewgcn and rotationnet from a
dodecahedron-20 build, nerf and points from any; points copies the build's points column,
or samples the meshes of ``--root``), into a fresh
temporary folder, and timed beside two copies (``shutil.copytree``, warm page cache): of the
split itself, and of the export's own output (as many files as it wrote: the time of copying
its bytes). Prints objects, files, MB written, seconds and both ratios.
"""

from __future__ import annotations

import argparse
import shutil
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from pipeline.bench import machine  # noqa: E402
from pipeline.core.errors import DatasetError  # noqa: E402
from pipeline.data.layouts import FORMATS, ExportRequest, check_request, export_layout  # noqa: E402
from pipeline.data.shards import SplitReader  # noqa: E402


def folder_mb(path: Path) -> float:
    return sum(p.stat().st_size for p in path.rglob("*") if p.is_file()) / 1e6


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("splits", nargs="+", type=Path)
    ap.add_argument("--root", default=None, help="the source meshes' dataset root (for points)")
    ap.add_argument("--jobs", type=int, default=0)
    ap.add_argument("--points", type=int, default=None,
                    help="points per object (default: the build's points column, copied, else 10,000 sampled)")
    ap.add_argument("--channel", default="shaded")
    ap.add_argument("--formats", nargs="+", default=list(FORMATS), choices=list(FORMATS),
                    help="the formats to time (default: every one the build can serve)")
    a = ap.parse_args(argv)
    print(f"machine: {machine()}")
    print(f"{'split':28s} {'format':12s} {'objects':>7s} {'files':>7s} {'MB':>8s} {'seconds':>8s} {'x split':>8s} {'x files':>8s}")
    for split in a.splits:
        reader = SplitReader(split)
        with tempfile.TemporaryDirectory() as tmp:
            t0 = time.perf_counter()
            shutil.copytree(split, Path(tmp) / "copy")
            copy_s = time.perf_counter() - t0
            name = f"{split.parent.name}/{split.name}"
            print(f"{name:28s} {'(copy)':12s} {len(reader):7d} {'':>7s} {folder_mb(split):8.1f} {copy_s:8.2f}")
            for fmt in a.formats:
                req = ExportRequest(fmt, channel=a.channel, root=a.root, n_points=a.points,
                                    nerf_depth="metric_depth" in reader.channels, nerf_mask="mask" in reader.channels)
                try:
                    check_request(reader, req)
                except DatasetError:
                    continue
                out = Path(tmp) / fmt
                t0 = time.perf_counter()
                m = export_layout(split, out, req, jobs=a.jobs, progress=False)
                s = time.perf_counter() - t0
                t0 = time.perf_counter()
                shutil.copytree(out, Path(tmp) / f"{fmt}-copy")
                files_s = time.perf_counter() - t0
                print(f"{name:28s} {fmt:12s} {m['objects']:7d} {len(m['files']):7d} {folder_mb(out):8.1f} "
                      f"{s:8.2f} {s / copy_s:8.1f} {s / files_s:8.1f}")
                shutil.rmtree(out)
                shutil.rmtree(Path(tmp) / f"{fmt}-copy")


if __name__ == "__main__":
    main()
