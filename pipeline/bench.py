"""Benchmarks that print their figures (never timed tests).

:func:`step_times` times each step of the per-object path, for the production
path and for a straightforward baseline side by side (per-view full-image ray
casts, the numpy voxelizer, numpy 8-bit encoding and entropy, Pillow PNG);
:func:`end_to_end` times a real ``render_split`` with worker processes and
reports their peak memory.
"""

from __future__ import annotations

import io
import os
import platform
import resource
import statistics
import tempfile
import time
from pathlib import Path

import numpy as np

from .depth import encode_depth, encode_depth_counts, png_bytes
from .entropy import entropy_from_counts, view_entropies
from .meshio import load_mesh
from .normalize import normalize
from .render import make_renderer
from .rig import Rig
from .voxelize import voxelize

STEPS = ("load", "normalize", "voxelize", "render", "encode+entropy", "png", "total")


def machine() -> str:
    cpu = platform.processor() or platform.machine()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    return f"{cpu}, {os.cpu_count()} cpus, {platform.system()} {platform.machine()}"


class _BaselineRenderer:
    """The straightforward way: one Open3D ray cast of all 224x224 rays per view."""

    def __init__(self, rig: Rig):
        from .render import Open3DRenderer

        self._full = Open3DRenderer(rig, threads=1, crop=False)

    def __call__(self, v, f):
        o3d = self._full._o3d
        scene = o3d.t.geometry.RaycastingScene(nthreads=1)
        scene.add_triangles(o3d.core.Tensor(np.asarray(v, np.float32)), o3d.core.Tensor(np.asarray(f, np.uint32)))
        out = np.empty(self._full._rays.shape[:3], np.float32)
        for i, rays in enumerate(self._full._rays):
            t = scene.cast_rays(o3d.core.Tensor(rays), nthreads=1)["t_hit"].numpy()
            out[i] = np.where(np.isfinite(t), t, 0.0)
        return out


def _pil_png(img):
    from PIL import Image

    b = io.BytesIO()
    Image.fromarray(img).save(b, format="PNG")
    return b.getvalue()


def step_times(files: list[Path], renderer: str = "open3d", baseline: bool = True) -> dict[str, dict[str, list]]:
    """ms per object for each step: ``{"fast": {step: [ms...]}, "baseline": {...}}``."""
    rig = Rig()
    fast_r = make_renderer(renderer, rig, **({"threads": 1} if renderer == "open3d" else {}))
    paths = {"fast": (fast_r, "numba", True)}
    if baseline:
        paths["baseline"] = (_BaselineRenderer(rig), "numpy", False)
    import trimesh

    box = trimesh.creation.box((0.5, 0.4, 0.3))
    results = {}
    for name, (r, vox_method, fused) in paths.items():
        r(box.vertices, box.faces)  # warm-up: contexts, compiled kernels
        voxelize(box.vertices, box.faces, method=vox_method)
        encode_depth_counts(np.ones((1, 4, 4), np.float32))
        times = {k: [] for k in STEPS}
        for p in files:
            t = [time.perf_counter()]
            v, f = load_mesh(p)
            t.append(time.perf_counter())
            n, _ = normalize(v, f)
            t.append(time.perf_counter())
            voxelize(n, f, method=vox_method)
            t.append(time.perf_counter())
            d = r(n, f)
            t.append(time.perf_counter())
            if fused:
                u, h = encode_depth_counts(d)
                entropy_from_counts(h)
            else:
                u = encode_depth(d)
                view_entropies(u)
            t.append(time.perf_counter())
            for img in u:
                png_bytes(img) if fused else _pil_png(img)
            t.append(time.perf_counter())
            for k, a, b in zip(STEPS[:-1], t[:-1], t[1:]):
                times[k].append((b - a) * 1000)
            times["total"].append((t[-1] - t[0]) * 1000)
        results[name] = times
    return results


def _peak_rss_mb() -> float:
    time.sleep(0.2)  # let every worker pick up one of these tasks
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024


def end_to_end(root: Path, split: str, jobs: int, renderer: str = "open3d", limit: int | None = None) -> dict:
    """A real render_split into a temp folder: wall time, objects/s, peak RSS per worker."""
    from joblib import Parallel, delayed

    from .build import render_split
    from .config import DataSpec
    from .dataset import scan

    classes, entries = scan(root, split)
    entries = entries[:limit] if limit else entries
    settings = DataSpec(renderer=renderer)
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        m = render_split(root, entries, classes, Path(tmp) / split, split, settings, jobs=jobs, progress=False)
        wall = time.perf_counter() - t0
    rss = Parallel(n_jobs=jobs)(delayed(_peak_rss_mb)() for _ in range(4 * jobs)) if jobs > 1 else [_peak_rss_mb()]
    return {"objects": m["counts"]["objects"], "rejected": m["counts"]["rejected"], "wall_s": wall,
            "objects_per_s": m["counts"]["objects"] / wall, "peak_rss_mb_per_worker": max(rss), "jobs": jobs}


def report(files: list[Path], root: Path, split: str, jobs: int, renderer: str, baseline: bool = True,
           limit: int | None = None, echo=print) -> None:
    echo(f"machine: {machine()}")
    echo(f"meshes: {len(files)} from {root} (split {split}), renderer {renderer}")
    st = step_times(files, renderer, baseline)
    cols = list(st)
    echo(f"\nms per object, one process ({' | '.join(cols)}: median, mean)")
    echo(f"{'step':<16}" + "".join(f"{c + ' med':>14}{c + ' mean':>15}" for c in cols))
    for k in STEPS:
        echo(f"{k:<16}" + "".join(f"{statistics.median(st[c][k]):>14.1f}{statistics.mean(st[c][k]):>15.1f}"
                                  for c in cols))
    if baseline:
        ratio = sum(st["baseline"]["total"]) / sum(st["fast"]["total"])
        echo(f"speed-up of the per-object path over the baseline, same run: {ratio:.1f}x")
    echo(f"\nend to end (render_split with --jobs {jobs}: read, normalize, voxelize, render, encode, entropy, PNG, "
         f"shard write):")
    for label in ("cold (workers start, import, compile)", "warm (workers already running)"):
        e = end_to_end(root, split, jobs, renderer, limit)
        echo(f"  {label}: {e['objects']} objects in {e['wall_s']:.2f} s = {e['objects_per_s']:.1f} objects/s; "
             f"peak memory per worker {e['peak_rss_mb_per_worker']:.0f} MB")
