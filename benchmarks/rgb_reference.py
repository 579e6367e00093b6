"""The point-sampled rgb channel (``render.antialias: false``) beside an independent renderer,
on real coloured meshes: every view of each mesh rendered by the raster (``render_rgb``) and by pyrender's OpenGL flat shader (unlit) with
the same cameras, and how they agree.

    python benchmarks/rgb_reference.py MESH_OR_FOLDER... [--size 224] [--rig grid]

Prints per mesh: its triangles, textures (size), then over all views and for the worst view:
the mean absolute difference (8-bit units, R, G, B) and the fraction of pixels whose three
differences are all <= 8, on the pixels one pixel inside both silhouettes, and the fraction of
pixels where both masks agree (of those pyrender's 4x multisampling covers fully or not at
all); the thresholds of the test suite: MAE <= 2 and >= 99 % within 8. pyrender filters the
stored sRGB texels, the raster linear light (glTF's rule); they differ most where a minified
texture's sample blends texels of far-apart colours.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from pipeline.geometry.color import render_rgb, rgb_agreement  # noqa: E402
from pipeline.geometry.meshio import load_mesh  # noqa: E402
from pipeline.geometry.normalize import normalize  # noqa: E402
from pipeline.geometry.render import make_renderer  # noqa: E402
from pipeline.geometry.rig import Rig  # noqa: E402

MESHES = (".glb", ".gltf", ".obj", ".ply", ".off")


def meshes(paths: list[Path]) -> list[Path]:
    out = []
    for p in paths:
        out += sorted(q for q in p.rglob("*") if q.suffix.lower() in MESHES) if p.is_dir() else [p]
    return out


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("paths", type=Path, nargs="+")
    ap.add_argument("--size", type=int, default=224, help="image size (views.image_size)")
    ap.add_argument("--rig", default="grid")
    a = ap.parse_args()
    rig = Rig(rig=a.rig, image_size=a.size)
    raster, gl = make_renderer("raster", rig), make_renderer("pyrender", rig)
    print(f"{rig.n_views} views of {a.size} px ({a.rig} rig), unlit (render.rgb_shading: none)\n")
    print("| mesh | triangles | textures | MAE | within 8 | worst view: MAE, within 8 | masks agree | meets |")
    print("|---|---|---|---|---|---|---|---|")
    for path in meshes(a.paths):
        v, f, look = load_mesh(path, appearance=True)
        if not look.colored:     # the default grey under the headlight: no unlit reference to compare with
            print(f"| {path.name} | {len(f):,} | no colour (the default grey, lit) | — | — | — | — | — |")
            continue
        v, _ = normalize(v, f)
        depth, ids = raster.render_ids(v, f)
        ours = render_rgb(depth, ids, v, f, look, rig, antialias=False)   # pyrender samples pixel centres too
        ref = gl.flat_colour(v, f, look)
        whole = rgb_agreement(ours, ref)
        per = [rgb_agreement(ours[k:k + 1], ref[k:k + 1]) for k in range(len(ours))]
        worst = min(per, key=lambda x: x["within8"])
        tex = ", ".join(f"{t.shape[1]}×{t.shape[0]}" for t in look.textures) or ("vertex/flat colours" if look.colored
                                                                                   else "none (default grey)")
        meets = all(x["mae"] <= 2 and x["within8"] >= 0.99 for x in per)
        print(f"| {path.name} | {len(f):,} | {tex} | {whole['mae']:.2f} | {100 * whole['within8']:.2f} % | "
              f"{worst['mae']:.2f}, {100 * worst['within8']:.2f} % | {100 * whole['mask']:.3f} % | "
              f"{'every view' if meets else 'no'} |")


if __name__ == "__main__":
    main()
