#!/usr/bin/env bash
# GPU figures, for a machine with an NVIDIA GPU (a few minutes):
#   bash benchmarks/gpu.sh
# 1. pyrender's EGL depth path on the GPU (the sample's ModelNet10 test meshes, 60 views each),
#    beside the CPU raster path in the same run;
# 2. CUDA training steps of both models (random inputs of the real shapes, a fixed number of
#    steps), printing steps/s and samples/s. Prints the card first. Needs the train extra installed.
set -euo pipefail
cd "$(dirname "$0")/.."
export PYOPENGL_PLATFORM=egl
nvidia-smi --query-gpu=name,memory.total,driver_version --format=csv,noheader || echo "no nvidia-smi"
python - <<'PY'
import time, glob, numpy as np
from pipeline import Rig, load_mesh, make_renderer
from pipeline.geometry.normalize import normalize
files = sorted(glob.glob("../shared/modelnet-sample/ModelNet10/*/test/*.off")) or sorted(glob.glob("data/synthetic/*/test/*.off"))
meshes = []
for p in files:
    v, f = load_mesh(p)
    meshes.append((normalize(v, f)[0], f))
for name in ("pyrender", "raster"):
    r = make_renderer(name, Rig())
    r(*meshes[0])
    t = time.perf_counter()
    for v, f in meshes:
        r(v, f)
    dt = time.perf_counter() - t
    print(f"{name}: {len(meshes)} meshes x 60 views in {dt:.2f} s = {len(meshes) * 60 / dt:.0f} images/s")
PY
python - <<'PY'
import time, torch
from pipeline.learn.models import EntropyNet, ViewClassifier
assert torch.cuda.is_available(), "no CUDA device"
dev = torch.device("cuda")
print("device:", torch.cuda.get_device_name(0))
for name, model, x, loss in (
        ("entropy 3D CNN, batch 16", EntropyNet(), torch.rand(16, 1, 56, 56, 56), lambda out: out.square().mean()),
        ("mobilenet_v2 224 px, batch 32", ViewClassifier(10, 60, backbone="mobilenet_v2"),
         torch.rand(32, 1, 224, 224), lambda out: sum(o.square().mean() for o in out))):
    model, x = model.to(dev), x.to(dev)
    opt = torch.optim.Adam(model.parameters(), 1e-4)
    for step in range(60):
        if step == 10:
            torch.cuda.synchronize(); t = time.perf_counter()
        opt.zero_grad(); loss(model(x)).backward(); opt.step()
    torch.cuda.synchronize(); dt = time.perf_counter() - t
    print(f"{name}: {50 / dt:.1f} steps/s, {50 * len(x) / dt:.0f} samples/s (50 timed steps after 10 warm-up)")
PY
