"""Training throughput of the view classifier's designs, side by side (prints views/s).

    python benchmarks/classifier_designs.py [--designs 32x56,24x56,32x48] [--precision bf16] [--seconds 15]

Each design is ``WIDTHxSIZE``: the ``convnet`` backbone at that width
(``train_classifier.width``) on views of that size (``train_classifier.input_size``).
Each trains on random batches of 64 views (forward, both heads' cross-entropy, backward,
fused Adam step, channels-last: the profile's training step) for ``--seconds`` after
five warm-up steps; the multiply-adds per view are counted over the convolutions and
linear layers. Random views cost what real ones do: the arithmetic does not look at
the pixels.

To see a CPU without native bf16 on one that has it, run with ``--precision fp32`` under
``ATEN_CPU_CAPABILITY=avx2 ONEDNN_MAX_CPU_ISA=AVX2`` (docs/cli.md#experiment).
"""

from __future__ import annotations

import argparse
import itertools
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import torch  # noqa: E402
from torch import nn  # noqa: E402

from pipeline.bench import machine  # noqa: E402
from pipeline.learn.models import ViewClassifier, autocast_dtype  # noqa: E402
from train_throughput import _timed  # noqa: E402


def multiply_adds(model: nn.Module, size: int) -> int:
    """Multiply-adds of one (1, 1, size, size) view through ``model``'s Conv2d and Linear layers."""
    total = 0

    def count(module, inputs, output):
        nonlocal total
        if isinstance(module, nn.Conv2d):
            k = module.kernel_size[0] * module.kernel_size[1] * module.in_channels // module.groups
            total += output.numel() * k
        else:
            total += module.in_features * module.out_features

    hooks = [m.register_forward_hook(count) for m in model.modules() if isinstance(m, (nn.Conv2d, nn.Linear))]
    with torch.no_grad():
        model.eval()(torch.zeros(1, 1, size, size))
    for h in hooks:
        h.remove()
    return total


def views_per_s(width: int, size: int, precision: str, seconds: float, batch: int = 64) -> float:
    """Training views/s of one design: :func:`train_throughput._timed`'s step on one random batch, repeated."""
    torch.manual_seed(0)
    model = ViewClassifier(10, 60, "convnet", width=width).to(memory_format=torch.channels_last)
    x = torch.rand(batch, 1, size, size).contiguous(memory_format=torch.channels_last)
    label, view = torch.randint(0, 10, (batch,)), torch.randint(0, 60, (batch,))
    return _timed(itertools.repeat((x, label, view)), model, seconds, warmup=5, precision=precision, fused=True)


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--designs", default="32x56,24x56,32x48", help="comma-separated WIDTHxSIZE (the profile: 32x56)")
    ap.add_argument("--precision", default="auto", choices=("auto", "bf16", "fp32"), help="as train_classifier.precision")
    ap.add_argument("--seconds", type=float, default=15.0, help="training time per design")
    a = ap.parse_args()
    dtype = autocast_dtype("cpu", a.precision)
    print(f"{machine()}; torch {torch.__version__}, {torch.get_num_threads()} threads, "
          f"CPU capability {torch.backends.cpu.get_cpu_capability()}, {'bf16' if dtype else 'fp32'}")
    base = None
    for design in a.designs.split(","):
        width, size = (int(v) for v in design.lower().split("x"))
        macs = multiply_adds(ViewClassifier(10, 60, "convnet", width=width), size)
        rate = views_per_s(width, size, a.precision, a.seconds)
        base = base or (macs, rate)
        print(f"width {width:3d}, {size}x{size}: {macs / 1e6:5.1f} M multiply-adds per view "
              f"({macs / base[0]:.2f}x), {rate:6.0f} views/s ({rate / base[1]:.2f}x)", flush=True)


if __name__ == "__main__":
    main()
