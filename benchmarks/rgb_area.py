"""The area-averaged rgb beside the suite's supersampled ray cast, per asset.

    python benchmarks/rgb_area.py [MESH ...] [--size 64] [--rays 16] [--views 0,5,10,...]

Renders the suite's procedural assets (tests/raycast_reference.py: a one-texel checker sphere,
fine stripes on a cylinder, a squares card seen from every side, grazing included, a cut-out
card) and any textured mesh given, with the default rgb (``render.antialias: true``) and with
point samples (``false``), and prints against the reference (16 × 16 rays per pixel, textures
looked up in linear light by the reference's own code): on interior pixels the mean absolute
difference (8-bit) and the share within 8/255, on silhouette pixels the mean |alpha - coverage|;
the targets: MAE <= 2, >= 95 %, <= 0.06.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from pipeline.geometry.color import render_rgb  # noqa: E402
from pipeline.geometry.meshio import load_mesh  # noqa: E402
from pipeline.geometry.normalize import normalize  # noqa: E402
from pipeline.geometry.render import make_renderer  # noqa: E402
from pipeline.geometry.rig import Rig  # noqa: E402
from tests.raycast_reference import agreement, assets, reference_rgba  # noqa: E402


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("meshes", type=Path, nargs="*")
    ap.add_argument("--size", type=int, default=64, help="image size (views.image_size)")
    ap.add_argument("--rays", type=int, default=16, help="reference rays per pixel side")
    ap.add_argument("--views", default=",".join(str(k) for k in range(0, 60, 5)), help="view indices")
    a = ap.parse_args()
    rig = Rig(image_size=a.size)
    views = [int(x) for x in a.views.split(",")]
    raster = make_renderer("raster", rig)
    todo = dict(assets())
    for p in a.meshes:
        v, f, look = load_mesh(p, appearance=True)
        todo[p.name] = (normalize(v, f)[0], f, look)
    print(f"{len(views)} views of {a.size} px, reference {a.rays}×{a.rays} rays per pixel, unlit\n")
    print("| asset | antialias | interior MAE | within 8 | silhouette mean abs(alpha − coverage) | meets |")
    print("|---|---|---|---|---|---|")
    for name, (v, f, look) in todo.items():
        ref, cover = reference_rgba(v, f, look, rig, views, a.rays)
        depth, ids = raster.render_ids(v, f, views=views)
        for aa in (True, False):
            ours = render_rgb(depth, ids, v, f, look, rig, views=views, antialias=aa)
            g = agreement(ours, ref, cover)
            ok = g["mae"] <= 2 and g["within8"] >= 0.95 and g["alpha_err"] <= 0.06
            print(f"| {name} | {'on' if aa else 'off'} | {g['mae']:.2f} | {100 * g['within8']:.1f} % | "
                  f"{g['alpha_err']:.3f} | {'yes' if ok else 'no'} |", flush=True)


if __name__ == "__main__":
    main()
