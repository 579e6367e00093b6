"""Classifier training throughput, old path beside new, in one run (prints views/s).

    python benchmarks/train_throughput.py data/shards/train [--seconds 60] [--size 64]

* old: the path before the view cache — views streamed from the shards by DataLoader
  workers that PNG-decode every 224x224 view, resized with antialiasing in the training
  process at every step, MobileNetV2 (the embedded default's settings: 64², batch 32,
  2 workers);
* cache + mobilenet_v2: the same network fed from the view cache (decoded and resized once);
* cache + convnet: the small CPU backbone, channels-last, fed from the view cache
  (the real-data profile's settings).

* cache + convnet, bf16: the same with ``torch.autocast("cpu", dtype=torch.bfloat16)``
  (``train_classifier.precision: auto`` on a CPU with native bf16), fused Adam.

Then the entropy network (``--entropy-batch`` objects of the split per step, 30 s each):

* old: PyTorch's Conv3d -> ReLU -> AvgPool3d layers, fp32, Adam (foreach);
* new: the sparse kernel (:mod:`pipeline.learn.sparseconv`), fused Adam, fp32 and bf16 autocast.

Each path trains for ``--seconds`` after a few warm-up steps; views/s counts training
views (forward, backward, optimizer step). The view cache is built first if needed
(its one-off build time is printed too). ``--skip-old-loader`` leaves out the first two
rows (the pre-cache paths).
"""

from __future__ import annotations

import argparse
import os
import platform
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import numpy as np  # noqa: E402
import torch  # noqa: E402
from torch import nn  # noqa: E402

from pipeline.learn.models import EntropyNet, ViewClassifier, autocast, bf16_supported, preprocess_views  # noqa: E402
from pipeline.data.shards import SplitReader  # noqa: E402
from pipeline.learn.torchdata import ShardStream, loader  # noqa: E402
from pipeline.learn.train import epoch_views  # noqa: E402
from pipeline.learn.viewcache import load_view_cache  # noqa: E402


def _step(model, opt, x, label, view, precision="fp32"):
    with autocast("cpu", precision):
        lc, lv = model(x)
    loss = nn.functional.cross_entropy(lc.float(), label) + nn.functional.cross_entropy(lv.float(), view)
    opt.zero_grad(set_to_none=True)
    loss.backward()
    opt.step()


def _timed(batches, model, seconds: float, warmup: int = 3, precision: str = "fp32", fused: bool = False,
           step=_step) -> float:
    opt = torch.optim.Adam(model.parameters(), lr=1e-3, **({"fused": True} if fused else {}))
    model.train()
    n, t0 = 0, None
    for i, (x, label, view) in enumerate(batches):
        step(model, opt, x, label, view, precision)
        if i + 1 == warmup:
            t0 = time.perf_counter()
        elif i + 1 > warmup:
            n += len(label)
            if time.perf_counter() - t0 >= seconds:
                break
    return n / (time.perf_counter() - t0)


def old_batches(split: Path, size: int, batch: int, workers: int):
    ds = ShardStream(split, "views", shuffle=2048, seed=0, columns=["object_id", "label", "view", "depth"])
    while True:
        for img, label, view in loader(ds, batch, workers):
            x = img.float().div_(255.0).unsqueeze(1)
            x = nn.functional.interpolate(x, size=(size, size), mode="bilinear", align_corners=False, antialias=True)
            yield x, label, view


def cache_batches(images: np.ndarray, labels: np.ndarray, batch: int, k: int):
    rng = np.random.default_rng(0)
    lab = torch.from_numpy(labels)
    while True:
        obj, view = epoch_views(len(images), images.shape[1], k, rng)
        for b in range(0, len(obj), batch):
            o, v = obj[b:b + batch], view[b:b + batch]
            yield preprocess_views(images[o, v]), lab[o], torch.from_numpy(v)


def entropy_batches(split: Path, batch: int, n_objects: int = 256):
    """The split's first ``n_objects`` voxel grids and entropy maps, cycled in batches."""
    reader = SplitReader(split)
    vox, ent = [], []
    for o in reader.objects(columns=["object_id", "voxels", "entropy"]):
        vox.append(np.asarray(o["voxels"], np.float32))
        ent.append(np.asarray(o["entropy"], np.float32))
        if len(vox) == n_objects:
            break
    x, y = torch.from_numpy(np.stack(vox)[:, None]), torch.from_numpy(np.stack(ent))
    while True:
        for b in range(0, len(x) - batch + 1, batch):
            yield x[b:b + batch], y[b:b + batch], None


def _entropy_step(model, opt, x, y, _, precision):
    with autocast("cpu", precision):
        out = model(x)
    loss = nn.functional.l1_loss(out.float(), y)
    opt.zero_grad(set_to_none=True)
    loss.backward()
    opt.step()


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("split", type=Path, help="a built split folder, e.g. data/shards/train")
    ap.add_argument("--seconds", type=float, default=60.0, help="training time per path")
    ap.add_argument("--size", type=int, default=64, help="classifier input size")
    ap.add_argument("--width", type=int, default=32, help="convnet width")
    ap.add_argument("--batch", type=int, default=64, help="batch size of the cached paths")
    ap.add_argument("--cache", type=Path, default=Path(".cache/views"), help="view cache folder")
    ap.add_argument("--entropy-batch", type=int, default=16, help="objects per entropy-model step")
    ap.add_argument("--skip-old-loader", action="store_true", help="leave out the pre-cache paths")
    args = ap.parse_args()
    torch.manual_seed(0)
    reader = SplitReader(args.split)
    n_classes = len(reader.classes)
    cpu = next((ln.split(":", 1)[1].strip() for ln in open("/proc/cpuinfo") if ln.startswith("model name")),
               platform.processor()) if os.path.exists("/proc/cpuinfo") else platform.processor()
    print(f"machine: {cpu}, {os.cpu_count()} cores, torch {torch.__version__} ({torch.get_num_threads()} threads)")
    print(f"split: {args.split} ({len(reader)} objects, {len(reader) * reader.n_views} views)")
    t0 = time.perf_counter()
    cache = load_view_cache(args.split, args.size, args.cache, log=lambda m: print(" ", m))
    print(f"view cache at {args.size}x{args.size}: ready in {time.perf_counter() - t0:.1f} s "
          f"({cache.images.nbytes / 1e6:.0f} MB)")
    print(f"native bf16: {'yes' if bf16_supported() else 'no (the bf16 rows run fp32)'}")
    rows = []
    if not args.skip_old_loader:
        old = _timed(old_batches(args.split, args.size, 32, 2), ViewClassifier(n_classes, reader.n_views),
                     args.seconds)
        rows.append(("old: shards -> 2 DataLoader workers (PNG decode) -> resize -> mobilenet_v2, batch 32", old))
        m = ViewClassifier(n_classes, reader.n_views).to(memory_format=torch.channels_last)
        rows.append((f"cache -> mobilenet_v2, batch {args.batch}",
                     _timed(cache_batches(cache.images, cache.labels, args.batch, 20), m, args.seconds)))
    for precision, fused in (("fp32", False), ("bf16", True)):
        torch.manual_seed(0)
        m = ViewClassifier(n_classes, reader.n_views, "convnet", width=args.width).to(
            memory_format=torch.channels_last)
        rows.append((f"cache -> convnet (width {args.width}), batch {args.batch}, {precision}"
                     + (", fused Adam" if fused else ""),
                     _timed(cache_batches(cache.images, cache.labels, args.batch, 20), m, args.seconds,
                            precision=precision, fused=fused)))
    print(f"\nclassifier training throughput at {args.size}x{args.size}, {args.seconds:g} s per path:")
    for name, vps in rows:
        print(f"  {vps:8.1f} views/s  {vps / rows[0][1]:5.2f}x  {name}", flush=True)

    rows = []
    for name, fused_conv, precision in (("old: torch Conv3d/ReLU/AvgPool3d layers, fp32, Adam", False, "fp32"),
                                        ("new: sparse kernel, fp32, fused Adam", True, "fp32"),
                                        ("new: sparse kernel, bf16, fused Adam", True, "bf16")):
        torch.manual_seed(0)
        m = EntropyNet(reader.grid_size, reader.n_views)
        m.fused = fused_conv
        rate = _timed(entropy_batches(args.split, args.entropy_batch), m, args.seconds, warmup=2,
                      precision=precision, fused=fused_conv, step=_entropy_step)
        rows.append((name, rate))
    print(f"\nentropy-model training throughput, batch {args.entropy_batch}, {args.seconds:g} s per path:")
    for name, ops in rows:
        print(f"  {ops:8.1f} objects/s  {ops / rows[0][1]:5.2f}x  {name}", flush=True)


if __name__ == "__main__":
    main()
