"""The lit rgb (a light rig through the glTF metallic-roughness BRDF) beside the suite's
supersampled ray cast, per asset, and a picture.

    python benchmarks/rgb_lit.py [MESH ...] [--size 128] [--rays 16] [--views 0,5,10,...]
                                 [--figure docs/img/lit-views.png]

Renders the suite's lit assets (tests/raycast_reference.py: a smooth metallic sphere with GGX
highlights, a textured dielectric sphere, an emissive rough sphere, a flat-faceted ModelNet10
mesh without colour) and any mesh given (e.g. the Khronos glTF samples) under
``--rgb-shading four-suns``, and prints against the reference (16 × 16 rays per pixel, the
reference's own BRDF, radiance averaged in linear light then clamped): on interior pixels the
mean absolute difference (8-bit) and the share within 8/255, on silhouette pixels the mean
|alpha - coverage|; the targets: MAE <= 2, >= 95 %, <= 0.06. The unlit build's figure is beside
it (it must fail: the check can). ``--figure``: each given mesh in one view under ``none``,
``four-suns`` and the reference, with the brightest highlight's crop enlarged 4×, then the
suite's assets named by ``--figure-suite`` (the smooth and the sharp metallic sphere: their
highlights).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from pipeline.core.fileio import atomic_write_bytes  # noqa: E402
from pipeline.geometry.color import render_rgb  # noqa: E402
from pipeline.geometry.lights import FOUR_SUNS  # noqa: E402
from pipeline.geometry.meshio import load_mesh  # noqa: E402
from pipeline.geometry.normalize import normalize  # noqa: E402
from pipeline.geometry.render import make_renderer  # noqa: E402
from pipeline.geometry.rig import Rig  # noqa: E402
from tests.raycast_reference import agreement, lit_assets, reference_rgba  # noqa: E402

OFF = ROOT.parent / "shared" / "modelnet-sample" / "ModelNet10" / "chair" / "test" / "chair_0890.off"


def over_grey(rgba: np.ndarray) -> np.ndarray:
    """(H, W, 3) uint8: straight-alpha RGBA over a mid grey, for the picture."""
    a = rgba[..., 3:4] / 255.0
    return (rgba[..., :3] * a + 128 * (1 - a) + 0.5).astype(np.uint8)


def crop(img: np.ndarray, r: int, c: int, zoom: int = 4) -> np.ndarray:
    """The (H, W) image's square about (r, c) of side H / ``zoom``, enlarged ``zoom`` times
    (nearest), on grey to the image's size."""
    h, w = img.shape[:2]
    half = h // (2 * zoom)
    r, c = min(max(r, half), h - half), min(max(c, half), w - half)
    big = np.repeat(np.repeat(img[r - half:r + half, c - half:c + half], zoom, 0), zoom, 1)
    out = np.full_like(img, 128)
    out[:big.shape[0], :big.shape[1]] = big
    return out


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("meshes", type=Path, nargs="*")
    ap.add_argument("--size", type=int, default=128, help="image size (views.image_size)")
    ap.add_argument("--rays", type=int, default=16, help="reference rays per pixel side")
    ap.add_argument("--views", default=",".join(str(k) for k in range(0, 60, 6)), help="view indices")
    ap.add_argument("--figure", type=Path, help="write the given meshes' picture here (PNG)")
    ap.add_argument("--figure-view", type=int, default=14, help="the picture's view index")
    ap.add_argument("--figure-suite", default="smooth metallic sphere,sharp metallic sphere",
                    help="the suite's assets (comma-separated names) shown in the picture after the given meshes")
    a = ap.parse_args()
    rig = Rig(image_size=a.size)
    views = [int(x) for x in a.views.split(",")]
    raster = make_renderer("raster", rig)
    todo = dict(lit_assets(OFF))
    given = []
    for p in a.meshes:
        v, f, look = load_mesh(p, appearance=True)
        todo[p.name] = (normalize(v, f)[0], f, look)
        given.append(p.name)
    print(f"{len(views)} views of {a.size} px, reference {a.rays}×{a.rays} rays per pixel, four-suns\n")
    print("| asset | interior MAE | within 8 | silhouette mean abs(alpha − coverage) | meets | unlit MAE |")
    print("|---|---|---|---|---|---|")
    rows = {}
    pictured = [x for x in a.figure_suite.split(",") if x]
    for name, (v, f, look) in todo.items():
        ref, cover = reference_rgba(v, f, look, rig, views, a.rays, lights=FOUR_SUNS)
        depth, ids = raster.render_ids(v, f, views=views, cutout=look.cutout())
        g = agreement(render_rgb(depth, ids, v, f, look, rig, "four-suns", views=views), ref, cover)
        unlit = agreement(render_rgb(depth, ids, v, f, look, rig, "none", views=views), ref, cover)
        ok = g["mae"] <= 2 and g["within8"] >= 0.95 and g["alpha_err"] <= 0.06
        print(f"| {name} | {g['mae']:.2f} | {100 * g['within8']:.1f} % | {g['alpha_err']:.3f} | "
              f"{'yes' if ok else 'no'} | {unlit['mae']:.1f} |", flush=True)
        if (name in given or name in pictured) and a.figure:
            k = [a.figure_view]
            ref1, _ = reference_rgba(v, f, look, rig, k, a.rays, lights=FOUR_SUNS)
            d1, i1 = raster.render_ids(v, f, views=k, cutout=look.cutout())
            trio = [over_grey(render_rgb(d1, i1, v, f, look, rig, s, views=k)[0]) for s in ("none", "four-suns")]
            trio.append(over_grey(ref1[0]))
            lum = trio[1].astype(float).sum(-1) * (ref1[0, ..., 3] == 255)
            r, c = np.unravel_index(np.argmax(lum), lum.shape)
            zoom = [crop(t, r, c) for t in trio[1:]]
            rows[name] = np.concatenate(trio + zoom, axis=1)
    if a.figure and rows:
        import io

        from PIL import Image
        buf = io.BytesIO()
        order = [k for k in given + pictured if k in rows]      # the given meshes, then the suite's
        Image.fromarray(np.concatenate([rows[k] for k in order], axis=0)).save(buf, format="PNG", optimize=True)
        atomic_write_bytes(a.figure, buf.getvalue())
        print(f"\nwrote {a.figure}: per row none | four-suns | reference | four-suns ×4 | reference ×4 "
              f"(view {a.figure_view}, the crop at the brightest pixel)")


if __name__ == "__main__":
    main()
