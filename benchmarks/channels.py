"""What the optional channels cost: the per-object path (load, normalize, voxelize, render,
8-bit encode, entropy, every channel, PNG encode) with the default channels (the paper's
8-bit depth alone), with ``rgb`` beside it (antialiased, the default, point-sampled, and lit by
``four-suns`` through the glTF BRDF), and with every channel (``rgb`` and the others), per mesh
in one process, then an end-to-end ``render_split`` of each.

    python benchmarks/channels.py ../shared/modelnet-sample/ModelNet10 --split train --jobs 2
    python benchmarks/channels.py TEXTURED --split train     # a <class>/<split>/ tree of .glb, .obj + .mtl ...
    python benchmarks/channels.py --textured --no-split       # the textured assets of benchmarks/rgb_peer.py

The per-object figures load each mesh anew every time (its textures decoded once per load); the
builds are taken in turn within each repeat, the best of the repeats kept.
"""

import argparse
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from pipeline.config import DataSpec  # noqa: E402
from pipeline.data.build import render_split  # noqa: E402
from pipeline.data.dataset import scan  # noqa: E402
from pipeline.data.tasks import process_entry  # noqa: E402
from pipeline.geometry.channels import CHANNELS  # noqa: E402
from pipeline.geometry.rig import Rig  # noqa: E402


def per_object(root: Path, entries, specs: dict, repeats: int) -> dict:
    """{spec name: (objects,) the best of ``repeats`` runs of the worker's whole task per mesh,
    ms}: the specs taken in turn within each repeat, so that a machine that speeds up or slows
    down over the run moves every build alike."""
    for spec in specs.values():
        process_entry(str(root), entries[0].to_dict(), spec)       # compile and warm the renderer
    best = {name: np.full(len(entries), np.inf) for name in specs}
    for _ in range(repeats):
        for name, spec in specs.items():
            for i, e in enumerate(entries):
                t = time.perf_counter()
                process_entry(str(root), e.to_dict(), spec)
                best[name][i] = min(best[name][i], (time.perf_counter() - t) * 1e3)
    return best


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("root", type=Path, nargs="?", help="a <class>/<split>/ tree (or --textured)")
    ap.add_argument("--textured", action="store_true", help="the textured assets of benchmarks/rgb_peer.py, one "
                                                            "copy each (split test)")
    ap.add_argument("--split", default="train")
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--rig", default="grid", help="views.rig (grid, circle-12, dodecahedron-20, a camera file)")
    ap.add_argument("--no-split", action="store_true", help="the per-object table only")
    a = ap.parse_args()
    scratch = tempfile.TemporaryDirectory()
    if a.textured:
        from rgb_peer import make_tree, textured_set
        corpus = Path(__file__).resolve().parents[2] / "shared" / "corpus" / "trimesh-models"
        a.root, a.split = Path(scratch.name) / "tree", "test"
        make_tree(textured_set(corpus, [], Path(scratch.name) / "made"), a.root, 1)
    elif a.root is None:
        ap.error("give a ROOT or --textured")
    classes, entries = scan(a.root, a.split)
    entries = [e for e in entries if not e.error]
    specs = {"default (depth)": DataSpec(rig=Rig(rig=a.rig)),
             "depth + rgb": DataSpec(rig=Rig(rig=a.rig), channels=("depth", "rgb")),
             "depth + rgb, point-sampled": DataSpec(rig=Rig(rig=a.rig), channels=("depth", "rgb"), antialias=False),
             "depth + rgb, four-suns": DataSpec(rig=Rig(rig=a.rig), channels=("depth", "rgb"),
                                                rgb_shading="four-suns"),
             "all channels": DataSpec(rig=Rig(rig=a.rig), channels=CHANNELS)}
    print(f"{len(entries)} meshes of {a.root} ({a.split}), rig {a.rig}, {Rig(rig=a.rig).n_views} views of "
          f"{Rig().image_size} px; channels: {', '.join(CHANNELS)}")
    times = per_object(a.root, entries, specs, a.repeats)
    print("\n| ms per object, one process | median | mean |")
    print("|---|---|---|")
    for name, t in times.items():
        print(f"| {name} | {np.median(t):.1f} | {t.mean():.1f} |")
    base = times["default (depth)"]
    for name in ("depth + rgb", "depth + rgb, point-sampled", "depth + rgb, four-suns", "all channels"):
        ratio = times[name] / base
        print(f"| {name} / default, per mesh | {np.median(ratio):.2f}x (max {ratio.max():.2f}x) | "
              f"{times[name].sum() / base.sum():.2f}x (of the sums) |")
    # the lit rgb's own cost against the unlit one's: each less the depth build
    own_lit, own_unlit = times["depth + rgb, four-suns"] - base, times["depth + rgb"] - base
    ratio = own_lit / np.maximum(own_unlit, 1e-9)
    print(f"| rgb's own cost, four-suns / none, per mesh | {np.median(ratio):.2f}x (max {ratio.max():.2f}x) | "
          f"{own_lit.sum() / own_unlit.sum():.2f}x (of the sums) |")
    print(f"| whole task, four-suns / none, per mesh | {np.median(times['depth + rgb, four-suns'] / times['depth + rgb']):.2f}x | "
          f"{times['depth + rgb, four-suns'].sum() / times['depth + rgb'].sum():.2f}x (of the sums) |")
    print("\nrgb's own cost, four-suns / none: " + ", ".join(f"{Path(e.path).stem} {r:.2f}x"
                                                          for e, r in zip(entries, ratio)))
    if a.no_split:
        return
    print(f"\nrender_split --jobs {a.jobs}, fresh workers, start-up included:")
    for name, spec in specs.items():
        with tempfile.TemporaryDirectory() as tmp:
            t = time.perf_counter()
            render_split(a.root, entries, classes, Path(tmp) / a.split, a.split, spec, jobs=a.jobs, progress=False)
            dt = time.perf_counter() - t
            size = sum(p.stat().st_size for p in (Path(tmp) / a.split).glob("*.parquet"))
        print(f"  {name}: {len(entries) / dt:.1f} objects/s ({dt:.2f} s), {size / len(entries) / 1e3:.0f} kB "
              f"per object on disk")


if __name__ == "__main__":
    main()
