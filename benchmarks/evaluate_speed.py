"""The end-to-end part of ``evaluate`` on the first N test objects: one object at a time,
batched in one process, and batched in worker processes, in one run (prints seconds per
test object).

    python benchmarks/evaluate_speed.py [--objects 64] [--models data/models]

* per object: the networks run on one object at a time (its 60 canonical views, its
  entropy map; then its turned and noisy meshes, one ``predict_many`` each), meshes
  prepared and rendered one after the other;
* batched: 32 objects' views and maps per network call, the variants of 16 objects per
  ``predict_many``, meshes voxelized and rendered on every core, in this process;
* workers (what ``evaluate`` runs): the same batches of variants in one worker process per
  core, each with its own copy of the networks on one core.

The variants are the real-data profile's (4 discrete + 4 continuous turns, 5 noise
levels). All paths give the same predictions (checked here). First, the two inference
steps every view goes through: the classifier in the default memory layout beside
channels-last (as it trained, and as it is loaded), and the resize to its input size in
numpy beside the compiled block mean.
"""

from __future__ import annotations

import argparse
import copy
import os
import platform
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from pipeline.core.heap import retain_freed_memory  # noqa: E402
from pipeline.learn import infer  # noqa: E402
from pipeline.config import EvalConfig, load_config  # noqa: E402
from pipeline.data.dataset import read_prepared  # noqa: E402
from pipeline.learn.end_to_end import predict_variants  # noqa: E402
from pipeline.learn.records import object_records  # noqa: E402
from pipeline.learn.infer import NetworkPredictor  # noqa: E402
from pipeline.data.shards import SplitReader  # noqa: E402


PATHS = ("per object", "batched", "workers")


def run(reader, pred, sources, root, cfg, n, path: str):
    serial = infer._threaded
    if path == "per object":
        infer._threaded = lambda fn, items: [fn(x) for x in items]
    try:
        t0 = time.perf_counter()
        recs = object_records(reader, pred, sources, n, log=lambda m: None, batch=1 if path == "per object" else 32)
        t1 = time.perf_counter()
        here = copy.copy(pred)
        if path != "workers":
            here.made_with = None    # not to be made again in worker processes: this one
        var = predict_variants(recs, root, here, cfg, log=lambda m: None, batch=1 if path == "per object" else 16)
        t2 = time.perf_counter()
    finally:
        infer._threaded = serial
    return recs, var, t1 - t0, t2 - t1


def inference_rates(pred, n: int = 2048) -> None:
    """Views/s of the classifier in both memory layouts, and of the resize both ways."""
    import numpy as np
    import torch

    from pipeline.learn.models import classify_views
    from pipeline.learn.viewcache import resize_views

    size, precision = pred.card["input_size"], pred.card["params"].get("precision", "fp32")
    small = np.random.default_rng(0).integers(0, 256, (n, size, size), dtype=np.uint8)
    model = pred.classifier
    for name, fmt in (("default layout", torch.contiguous_format), ("channels-last", torch.channels_last)):
        model.to(memory_format=fmt)
        classify_views(model, small[:256], precision=precision)
        t = time.perf_counter()
        classify_views(model, small, precision=precision)
        print(f"classifier ({precision}), {name}: {n / (time.perf_counter() - t):,.0f} views/s")
    model.to(memory_format=torch.channels_last)
    big = np.random.default_rng(1).integers(0, 256, (n, 224, 224), dtype=np.uint8)
    resize_views(big[:2], size)
    f = 224 // size
    t = time.perf_counter()
    want = ((big.reshape(n, size, f, size, f).sum(axis=(2, 4), dtype=np.uint32) + f * f // 2) // (f * f))
    t_np = time.perf_counter() - t
    t = time.perf_counter()
    got = resize_views(big, size)
    t_kernel = time.perf_counter() - t
    print(f"resize 224 -> {size}: numpy {n / t_np:,.0f} views/s, compiled block mean {n / t_kernel:,.0f} views/s "
          f"(the same bytes: {np.array_equal(got, want.astype(np.uint8))})")


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--objects", type=int, default=64, help="the first N test objects (4 batches of 16 at 64)")
    ap.add_argument("--models", type=Path, default=Path("data/models"))
    ap.add_argument("--test", type=Path, default=Path("data/shards/test"))
    ap.add_argument("--manifest", type=Path, default=Path("data/manifest/test.json"))
    a = ap.parse_args()
    cpu = next((ln.split(":", 1)[1].strip() for ln in open("/proc/cpuinfo") if ln.startswith("model name")),
               platform.processor()) if os.path.exists("/proc/cpuinfo") else platform.processor()
    print(f"machine: {cpu}, {os.cpu_count()} cores")
    retain_freed_memory()   # as the stage does
    reader = SplitReader(a.test)
    pred = NetworkPredictor(a.models, renderer=reader.manifest["params"]["renderer"], selection=load_config().select)
    inference_rates(pred)
    prepared = read_prepared(a.manifest)
    root, sources = prepared.root, prepared.sources()
    cfg = EvalConfig(rotations=[0, 3, 6, 9], continuous_turns=4)
    rows = {}
    for path in PATHS:
        recs, var, t_rec, t_var = run(reader, pred, sources, root, cfg, a.objects, path)
        rows[path] = (recs, var, t_rec, t_var)
        n = len(recs)
        print(f"  {path:10s}: canonical views {t_rec / n:.3f} s/object, "
              f"{len(var[0])} variants {t_var / n:.3f} s/object, total {(t_rec + t_var) / n:.3f} s/object "
              f"(x {len(reader)} test objects: {(t_rec + t_var) / n * len(reader) / 60:.1f} min)", flush=True)
    answers = {path: [[r.to_json() for _, _, r in v] for v in rows[path][1]] for path in PATHS}
    print(f"the same predictions on every path: {all(answers[p] == answers[PATHS[0]] for p in PATHS)}")
    total = {path: sum(rows[path][2:]) for path in PATHS}
    print("speed-up against one object at a time: " + ", ".join(
        f"{path} {total['per object'] / total[path]:.2f}x" for path in PATHS[1:]))

if __name__ == "__main__":
    main()
