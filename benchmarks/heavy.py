"""Huge meshes: time and peak memory of `more-data render` on them, alone and in a mixed split.

    python benchmarks/heavy.py [--subdivisions 8] [--sample ../shared/modelnet-sample/ModelNet10]
    python benchmarks/heavy.py --channel rgb --alone     # the sphere alone with the antialiased rgb

Writes an icosphere OFF (subdivisions 8: 1,310,720 triangles, 48 MB) and prints, each
measured once, with the summed RSS of the render's whole process tree sampled every 20 ms:

1. the sphere alone, ``--jobs 1`` (start-up and the scan included);
2. a mixed split, two such spheres among the sample's ModelNet10 test meshes, ``--jobs 2``,
   with the default ``render.solo_faces`` (large meshes one at a time, alone) and with
   it disabled (every mesh in the pool), for comparison.

``--channel`` adds an image channel to every run (repeatable, as ``more-data render``'s);
``--alone`` measures the first only.
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]


def write_sphere(path: Path, subdivisions: int) -> int:
    import trimesh

    m = trimesh.creation.icosphere(subdivisions=subdivisions)
    with open(path, "w") as f:
        f.write(f"OFF\n{len(m.vertices)} {len(m.faces)} 0\n")
        np.savetxt(f, m.vertices, fmt="%.6f")
        np.savetxt(f, np.c_[np.full(len(m.faces), 3), m.faces], fmt="%d")
    return len(m.faces)


def run(cmd: list[str]) -> tuple[float, float, int]:
    """``(seconds, peak summed RSS of the process tree in MB, exit code)``."""
    import psutil

    t = time.perf_counter()
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    ps, peak = psutil.Process(proc.pid), 0.0
    while proc.poll() is None:
        try:
            procs = [ps] + ps.children(recursive=True)
            peak = max(peak, sum(p.memory_info().rss for p in procs if p.is_running()) / 2 ** 20)
        except psutil.Error:
            pass
        time.sleep(0.02)
    if proc.returncode:
        print(proc.stderr.read(), file=sys.stderr)
    return time.perf_counter() - t, peak, proc.returncode


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--subdivisions", type=int, default=8)
    ap.add_argument("--sample", type=Path, default=ROOT.parent / "shared" / "modelnet-sample" / "ModelNet10")
    ap.add_argument("--channel", action="append", default=[], help="an image channel beside the depth")
    ap.add_argument("--alone", action="store_true", help="the sphere alone only")
    a = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        alone = tmp / "alone"
        (alone / "sphere" / "test").mkdir(parents=True)
        n = write_sphere(alone / "sphere" / "test" / "sphere_0001.off", a.subdivisions)
        size = (alone / "sphere" / "test" / "sphere_0001.off").stat().st_size / 1e6
        print(f"icosphere: {n} triangles, {size:.0f} MB OFF")
        channels = [x for c in a.channel for x in ("--channel", c)]
        base = [sys.executable, "-m", "pipeline", "render", "--split", "test", "-q", "--no-card", *channels,
                "--params", str(tmp / "none.yaml")]
        dt, peak, rc = run(base + ["--root", str(alone), "--out", str(tmp / "o1"), "--jobs", "1"])
        print(f"alone{', channels ' + ', '.join(a.channel) if a.channel else ''}, --jobs 1: {dt:.1f} s, "
              f"peak {peak:.0f} MB (exit {rc})")
        if a.alone:
            return

        mixed = tmp / "mixed"
        meshes = sorted(a.sample.glob("*/test/*.off"))
        for p in meshes:
            d = mixed / p.parent.parent.name / "test"
            d.mkdir(parents=True, exist_ok=True)
            (d / p.name).symlink_to(p.resolve())
        d = mixed / "sphere" / "test"
        d.mkdir(parents=True)
        for k in (1, 2):
            (d / f"sphere_000{k}.off").symlink_to(alone / "sphere" / "test" / "sphere_0001.off")
        (tmp / "pool.yaml").write_text("render:\n  solo_faces: 1000000000\n")
        runs = (("large meshes alone (default)", tmp / "none.yaml"), ("all in the pool", tmp / "pool.yaml"))
        for label, params in runs:
            cmd = base[:-1] + [str(params), "--root", str(mixed), "--out", str(tmp / f"o-{params.stem}"), "--jobs", "2"]
            dt, peak, rc = run(cmd)
            print(f"mixed split ({len(meshes)} sample meshes + 2 spheres), --jobs 2, {label}: "
                  f"{dt:.1f} s, peak {peak:.0f} MB (exit {rc})")


if __name__ == "__main__":
    main()
