"""The view classifier's training step with glibc's default heap beside the retained one
(:func:`pipeline.core.heap.retain_freed_memory`, what the model stages use): views/s,
page faults and kernel (system) time per run, each run in a fresh process.

    python benchmarks/heap.py [--steps 300] [--repeats 2] [--precision fp32]

The step is the real-data profile's: ``convnet`` (w = 32) on 56² views, batch 64,
channels-last, fused Adam, random views (a step's cost does not depend on the pixels).
The two heaps alternate, so a drift of the machine's speed hits both alike.
"""

from __future__ import annotations

import argparse
import json
import resource
import subprocess
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from pipeline.bench import machine  # noqa: E402


def run_steps(steps: int, precision: str, retained: bool) -> dict:
    """Train ``steps`` steps (after 10 to warm up) in this process -> its figures."""
    import torch

    from pipeline.core.heap import retain_freed_memory
    from pipeline.learn.models import ViewClassifier
    from train_throughput import _step   # the benchmarks' training step

    applied = retain_freed_memory() if retained else False

    torch.manual_seed(0)
    model = ViewClassifier(10, 60, "convnet", width=32).to(memory_format=torch.channels_last)
    model.train()
    opt = torch.optim.Adam(model.parameters(), lr=1e-3, fused=True)
    xs = [torch.rand(64, 1, 56, 56).contiguous(memory_format=torch.channels_last) for _ in range(4)]
    label, view = torch.randint(0, 10, (64,)), torch.randint(0, 60, (64,))

    def step(i):
        _step(model, opt, xs[i % len(xs)], label, view, precision)

    for i in range(10):
        step(i)
    r0, t0 = resource.getrusage(resource.RUSAGE_SELF), time.perf_counter()
    for i in range(steps):
        step(i)
    seconds, r1 = time.perf_counter() - t0, resource.getrusage(resource.RUSAGE_SELF)
    return {"retained": applied, "views_per_s": 64 * steps / seconds, "faults": r1.ru_minflt - r0.ru_minflt,
            "system_s": r1.ru_stime - r0.ru_stime, "user_s": r1.ru_utime - r0.ru_utime}


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--steps", type=int, default=300, help="timed training steps per run")
    ap.add_argument("--repeats", type=int, default=2, help="runs of each heap, alternating")
    ap.add_argument("--precision", default="fp32", choices=["fp32", "bf16"])
    ap.add_argument("--child", choices=["default", "retained"], help=argparse.SUPPRESS)
    a = ap.parse_args()
    if a.child:
        print(json.dumps(run_steps(a.steps, a.precision, a.child == "retained")))
        return
    print(machine())
    print(f"view classifier, 56², batch 64, {a.precision}, {a.steps} steps per run")
    rows = {"default": [], "retained": []}
    for _ in range(a.repeats):
        for heap in rows:
            out = subprocess.run([sys.executable, __file__, "--child", heap, "--steps", str(a.steps),
                                  "--precision", a.precision], check=True, capture_output=True, text=True)
            r = json.loads(out.stdout.strip().splitlines()[-1])
            rows[heap].append(r)
            print(f"  {heap:8s} heap: {r['views_per_s']:6.0f} views/s, {r['faults']:9d} page faults, "
                  f"system {r['system_s']:4.1f} s, user {r['user_s']:5.1f} s", flush=True)
    mean = {h: sum(r["views_per_s"] for r in rs) / len(rs) for h, rs in rows.items()}
    print(f"mean: default {mean['default']:.0f}, retained {mean['retained']:.0f} views/s "
          f"({100 * (mean['retained'] / mean['default'] - 1):+.1f} %)")


if __name__ == "__main__":
    main()
