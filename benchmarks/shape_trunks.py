"""What one trunk and two trunks cost: the shape network's training and inference throughput.

    python benchmarks/shape_trunks.py [--width 16] [--batch 32] [--steps 8]

Times training steps (forward, backward, Adam) and inference on batches of real-looking
grids (5% occupied) for ``trunks`` 1 and 2 in the precision ``auto`` picks on this CPU, and
prints objects per second, parameters and multiply-adds per object. Which of the two does
better is measured on validation objects by training both (docs/history.md).
"""

import argparse
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import torch  # noqa: E402

from pipeline.bench import machine  # noqa: E402
from pipeline.learn.models import ShapeNet, autocast, autocast_dtype  # noqa: E402


def multiply_adds(model: torch.nn.Module, grid: int = 56) -> int:
    """Multiply-adds of one forward pass of one object (convolutions and linear layers)."""
    total = 0

    def hook(m, inp, out):
        nonlocal total
        if isinstance(m, torch.nn.Conv3d):
            k = m.kernel_size
            total += out.numel() // out.shape[0] * m.in_channels * k[0] * k[1] * k[2]
        elif isinstance(m, torch.nn.Linear):
            total += m.in_features * m.out_features

    hooks = [m.register_forward_hook(hook) for m in model.modules()
             if isinstance(m, (torch.nn.Conv3d, torch.nn.Linear))]
    with torch.no_grad():
        model.eval()(torch.zeros(1, 1, grid, grid, grid))
    for h in hooks:
        h.remove()
    return total


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--width", type=int, default=16)
    ap.add_argument("--batch", type=int, default=32)
    ap.add_argument("--steps", type=int, default=8)
    a = ap.parse_args()
    torch.manual_seed(0)
    x = (torch.rand(a.batch, 1, 56, 56, 56) < 0.05).float()
    y = torch.randint(0, 10, (a.batch,))
    dtype = autocast_dtype("cpu", "auto")
    print(f"{machine()}; precision {dtype or 'fp32'}; width {a.width}, batch {a.batch}")
    print("trunks  params    M mult-adds/object  train objects/s  inference objects/s")
    for trunks in (1, 2):
        model = ShapeNet(10, trunks=trunks, width=a.width)
        macs = multiply_adds(model)
        opt = torch.optim.Adam(model.parameters(), 1e-3)
        model.train()
        for i in range(a.steps + 1):
            if i == 1:
                t = time.perf_counter()
            with autocast("cpu", "auto"):
                e, u, c, w = model(x)
                loss = torch.nn.functional.cross_entropy(c.float(), y) + e.float().abs().mean() + w.float().mean()
            opt.zero_grad()
            loss.backward()
            opt.step()
        train = a.batch * a.steps / (time.perf_counter() - t)
        model.eval()
        with torch.no_grad(), autocast("cpu", "auto"):
            model(x)
            t = time.perf_counter()
            for _ in range(a.steps):
                model(x)
        infer = a.batch * a.steps / (time.perf_counter() - t)
        params = sum(p.numel() for p in model.parameters())
        print(f"{trunks:6d} {params / 1e6:6.2f} M {macs / 1e6:14.1f} {train:16.0f} {infer:20.0f}")


if __name__ == "__main__":
    main()
