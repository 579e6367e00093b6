"""The voxelizer on real meshes as `evaluate` sees them (normalized, turned about +Z):
milliseconds per mesh of the compiled loop and of the numpy reference, and whether both
give the same grids.

    python benchmarks/voxelize.py /path/to/ModelNet10 --meshes 100 --split test

Every 9th mesh of the split (sorted paths) is taken, so the classes mix. The script uses
only ``surface_voxels(..., method=...)``, so it runs unchanged on older commits of the
package (``PYTHONPATH=<checkout> python benchmarks/voxelize.py ...``).
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import numpy as np  # noqa: E402

from pipeline.bench import machine  # noqa: E402
from pipeline.geometry.meshio import load_mesh  # noqa: E402
from pipeline.geometry.normalize import normalize  # noqa: E402
from pipeline.geometry.voxelize import surface_voxels  # noqa: E402
from pipeline.learn.pose import rotate_z  # noqa: E402


def turned_meshes(root: Path, split: str, n: int, degrees: float) -> list[tuple[np.ndarray, np.ndarray]]:
    """Every 9th ``root/<class>/<split>/*.off`` (at most ``n``), normalized and turned."""
    files = sorted(root.glob(f"*/{split}/*.off"))[::9][:n]
    if not files:
        raise SystemExit(f"{root}: no */{split}/*.off meshes")
    out = []
    for f in files:
        v, faces = load_mesh(f)
        v, _ = normalize(v, faces)
        out.append((rotate_z(v, degrees), faces))
    return out


def per_mesh_ms(meshes, method: str) -> tuple[float, list[np.ndarray]]:
    t = time.perf_counter()
    grids = [surface_voxels(v, f, method=method) for v, f in meshes]
    return 1000 * (time.perf_counter() - t) / len(meshes), grids


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("root", type=Path, help="a ModelNet-style folder ROOT/<class>/<split>/*.off")
    ap.add_argument("--split", default="test")
    ap.add_argument("--meshes", type=int, default=100)
    ap.add_argument("--degrees", type=float, default=37.0, help="turn about +Z (evaluate's meshes are turned)")
    ap.add_argument("--reference", type=int, default=20, help="meshes also run through the numpy reference")
    a = ap.parse_args()
    meshes = turned_meshes(a.root, a.split, a.meshes, a.degrees)
    print(machine())
    surface_voxels(*meshes[0])   # compile (or load the cached kernel)
    ms, grids = per_mesh_ms(meshes, "numba")
    faces = np.median([len(f) for _, f in meshes])
    print(f"{len(meshes)} meshes of {a.root.name}/{a.split} (median {faces:.0f} faces), turned by {a.degrees}°")
    print(f"compiled loop: {ms:.1f} ms per mesh")
    ref_ms, ref = per_mesh_ms(meshes[:a.reference], "numpy")
    same = all(np.array_equal(g, r) for g, r in zip(grids, ref))
    print(f"numpy reference ({len(ref)} meshes): {ref_ms:.1f} ms per mesh; the same grids: {same}")


if __name__ == "__main__":
    main()
