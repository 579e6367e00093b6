"""The entropy network's sparse first layers (pipeline.learn.sparseconv) on real voxel grids:
milliseconds per grid of the forward pass with the mask the backward pass needs (training)
and without it (inference: validation, test, predict, evaluate), and of the backward pass.

    python benchmarks/sparse_inference.py data/shards/test --objects 64
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np

from pipeline.data.shards import SplitReader
from pipeline.learn.sparseconv import _kernels


def grids(split: Path, n: int) -> np.ndarray:
    """The first ``n`` voxel grids of a split -> (n, G, G, G) float32."""
    out = []
    for o in SplitReader(split).objects(columns=["object_id", "voxels"]):
        v = np.asarray(o["voxels"], np.float32)
        out.append(v.reshape((round(v.size ** (1 / 3)),) * 3))
        if len(out) == n:
            break
    return np.stack(out)


def timed(fn, n_objects: int, repeats: int = 3) -> float:
    """Best of ``repeats`` runs of ``fn()``, in ms per object."""
    best = min(_once(fn) for _ in range(repeats))
    return 1000 * best / n_objects


def _once(fn) -> float:
    t = time.perf_counter()
    fn()
    return time.perf_counter() - t


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("split", type=Path, help="a built split folder, e.g. data/shards/test")
    ap.add_argument("--objects", type=int, default=64, help="grids per call (one batch)")
    ap.add_argument("--filters", type=int, default=8, help="output channels of each branch")
    a = ap.parse_args()
    forward, backward = _kernels()
    x = grids(a.split, a.objects)
    print(f"{len(x)} grids of {x.shape[1]}^3, {100 * x.mean():.1f}% occupied")
    rng = np.random.default_rng(0)
    total = np.zeros(3)
    for k in (3, 5):
        w = rng.standard_normal((k, k, k, a.filters)).astype(np.float32) * 0.1
        b = np.zeros(a.filters, np.float32)
        n_pool = (x.shape[1] - k + 1) // 4
        forward(x[:2], w, b, 4, n_pool, True), forward(x[:2], w, b, 4, n_pool, False)   # compile
        pooled, mask = forward(x, w, b, 4, n_pool, True)
        grad = rng.standard_normal(pooled.shape).astype(np.float32)
        backward(x[:2], mask[:2], grad[:2], k, 4)
        ms = (timed(lambda: forward(x, w, b, 4, n_pool, True), len(x)),
              timed(lambda: forward(x, w, b, 4, n_pool, False), len(x)),
              timed(lambda: backward(x, mask, grad, k, 4), len(x)))
        total += ms
        print(f"{k}^3 branch: forward {ms[0]:.2f} ms/grid with the mask, {ms[1]:.2f} without; backward {ms[2]:.2f}")
    print(f"both branches: forward {total[0]:.2f} ms/grid with the mask (training), {total[1]:.2f} without "
          f"(inference); backward {total[2]:.2f}")


if __name__ == "__main__":
    main()
