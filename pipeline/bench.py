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

from .geometry.depth import encode_depth, encode_depth_counts, png_bytes
from .geometry.entropy import entropy_from_counts, view_entropies
from .geometry.meshio import load_mesh
from .geometry.normalize import normalize
from .geometry.render import make_renderer
from .geometry.rig import Rig
from .geometry.voxelize import voxelize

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
        from .geometry.render import Open3DRenderer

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


def step_times(files: list[Path], renderers: tuple[str, ...] = ("raster", "open3d", "pyrender"),
               baseline: bool = True) -> dict[str, dict[str, list]]:
    """ms per object for each step, per depth path: ``{renderer: {step: [ms...]}, "baseline": ...}``.

    Every path but the baseline uses the production voxelizer, encoding and PNG writer, so
    the columns differ by the depth backend only; a backend that cannot start here (pyrender
    without EGL) is left out with a note."""
    rig = Rig()
    paths = {}
    for name in renderers:
        try:
            paths[name] = (make_renderer(name, rig, **({"threads": 1} if name == "open3d" else {})), "numba", True)
        except Exception as e:   # e.g. no EGL display for pyrender
            print(f"note: {name} is left out: {type(e).__name__}: {e}")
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
    """This process's peak resident memory (VmHWM: reset by exec, unlike ru_maxrss, which a
    worker inherits from the process that forked it)."""
    time.sleep(0.2)  # let every worker pick up one of these tasks
    for line in Path("/proc/self/status").read_text().splitlines():
        if line.startswith("VmHWM:"):
            return int(line.split()[1]) / 1024
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024


def end_to_end(root: Path, split: str, jobs: int, renderer: str = "raster", limit: int | None = None) -> dict:
    """A real render_split into a temp folder with fresh workers: wall time, objects/s, peak RSS
    per worker."""
    from joblib import Parallel, delayed
    from joblib.externals.loky import get_reusable_executor

    from .config import DataSpec
    from .data.build import render_split
    from .data.dataset import scan

    classes, entries = scan(root, split)
    entries = entries[:limit] if limit else entries
    settings = DataSpec(renderer=renderer)
    get_reusable_executor().shutdown(wait=True)   # fresh workers: their peak memory is this run's
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        m = render_split(root, entries, classes, Path(tmp) / split, split, settings, jobs=jobs, progress=False)
        wall = time.perf_counter() - t0
    rss = Parallel(n_jobs=jobs)(delayed(_peak_rss_mb)() for _ in range(4 * jobs)) if jobs > 1 else [_peak_rss_mb()]
    return {"objects": m["counts"]["objects"], "rejected": m["counts"]["rejected"], "wall_s": wall,
            "objects_per_s": m["counts"]["objects"] / wall, "peak_rss_mb_per_worker": max(rss), "jobs": jobs}


def report(files: list[Path], root: Path, split: str, jobs: int, renderers: tuple[str, ...], baseline: bool = True,
           limit: int | None = None, echo=print) -> None:
    echo(f"machine: {machine()}")
    echo(f"meshes: {len(files)} from {root} (split {split}); depth paths {', '.join(renderers)}")
    st = step_times(files, renderers, baseline)
    cols = list(st)
    echo(f"\nms per object, one process ({' | '.join(cols)}: median, mean)")
    echo(f"{'step':<16}" + "".join(f"{c + ' med':>16}{c + ' mean':>16}" for c in cols))
    for k in STEPS:
        echo(f"{k:<16}" + "".join(f"{statistics.median(st[c][k]):>16.1f}{statistics.mean(st[c][k]):>16.1f}"
                                  for c in cols))
    first = cols[0]
    for c in cols[1:]:
        ratio = sum(st[c]["total"]) / sum(st[first]["total"])
        echo(f"per-object path, {first} against {c}, same run: {ratio:.1f}x faster")
    echo(f"\nend to end (render_split with --jobs {jobs}, fresh workers: read, normalize, voxelize, render, encode, "
         f"entropy, PNG, shard write):")
    for r in [c for c in cols if c != "baseline"]:
        for label in ("cold (workers start, import, compile)", "warm (compiled kernels cached)"):
            e = end_to_end(root, split, jobs, r, limit)
            echo(f"  {r}, {label}: {e['objects']} objects in {e['wall_s']:.2f} s = {e['objects_per_s']:.1f} "
                 f"objects/s; peak memory per worker {e['peak_rss_mb_per_worker']:.0f} MB")
