"""Time `predict` on the CPU: one mesh at a time, adaptive (params.yaml's select: views
rendered one at a time until the stopping rule stops) and with all k views, and a batch of
10 (networks run once per batch).

    python benchmarks/predict.py [--models data/models] [MESH_FOLDER]

The paper reports 10 predictions in 0.048 s on an RTX 2070 (networks only, we assume);
this prints the whole path (normalize, voxelize, the selection model, choose the views,
render them, classifier, votes) and the networks alone.
"""

import argparse
from dataclasses import replace
import statistics
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import numpy as np  # noqa: E402

from pipeline.bench import machine  # noqa: E402
from pipeline.config import load_config  # noqa: E402
from pipeline.learn.infer import NetworkPredictor  # noqa: E402
from pipeline.geometry.meshio import load_mesh  # noqa: E402


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("meshes", nargs="?", type=Path, default=Path("data/synthetic"),
                    help="folder searched for .off files (default: the embedded dataset)")
    ap.add_argument("--models", type=Path, default=Path("data/models"))
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args()
    files = sorted(args.meshes.rglob("*.off"))[:: max(1, len(list(args.meshes.rglob("*.off"))) // 10)][:10]
    meshes = [load_mesh(p) for p in files]
    sel = load_config().select
    pred = NetworkPredictor(args.models, selection=sel)
    fixed = NetworkPredictor(args.models, selection=replace(sel, stop_class=0.0))
    pred.predict(*meshes[0])  # warm-up
    fixed.predict(*meshes[0])
    one, one_fixed, used = [], [], []
    for _ in range(args.repeats):
        for v, f in meshes:
            t = time.perf_counter()
            used.append(len(pred.predict(v, f).views_used))
            one.append(time.perf_counter() - t)
            t = time.perf_counter()
            fixed.predict(v, f)
            one_fixed.append(time.perf_counter() - t)
    batch = []
    for _ in range(args.repeats):
        t = time.perf_counter()
        pred.predict_many(meshes)
        batch.append(time.perf_counter() - t)
    g = pred.spec.voxels.grid + 2 * pred.spec.voxels.pad
    vox = np.zeros((10, g, g, g), bool)
    views = np.zeros((70, pred.rig.image_size, pred.rig.image_size), np.uint8)
    nets = []
    for _ in range(args.repeats):
        t = time.perf_counter()
        pred.entropy_maps(vox)
        pred.classify(views)
        nets.append(time.perf_counter() - t)
    print(f"machine: {machine()}; models {args.models}; {len(meshes)} meshes from {args.meshes}")
    print(f"one predict, whole path, adaptive (stop_class {sel.stop_class:g}, stop_yaw {sel.stop_yaw:g}, at most "
          f"{sel.k} views): median {1000 * statistics.median(one):.1f} ms, {np.mean(used):.1f} views rendered on average")
    print(f"one predict, whole path, all {sel.k} views: median {1000 * statistics.median(one_fixed):.1f} ms")
    print(f"batch of 10, whole path: median {1000 * statistics.median(batch):.1f} ms")
    print(f"batch of 10, networks only (10 entropy maps + 70 views classified): "
          f"median {1000 * statistics.median(nets):.1f} ms")


if __name__ == "__main__":
    main()
