"""Where the antialiased rgb's time goes: the area pass (geometry/antialias.py) per step and per
kind of pixel, on real meshes, 60 views at 224 px.

    python benchmarks/rgb_profile.py                      # the textured and the uncoloured set
    python benchmarks/rgb_profile.py MESH [MESH ...]

Each step's cost is the difference between running the pass up to it and up to the step
before (``area_channels(..., upto=k)``: classify, interior, rasterize, exact, resolve; the
setup before them is the mesh's adjacency and patches, the textures' pyramids and the
output buffers), best of ``--repeats``; "texture filtering" is the whole pass less the same
pass with the textures left out (the same pixels, their corner colours alone). The pixel
counts are per view: hits, edge pixels of either kind (those just outside the silhouette
included), colour-edge pixels and those whose exact parts tile the square ("tiled").
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

sys.path.insert(0, str(Path(__file__).resolve().parent))
from rgb_peer import ROOT, TEXTURED, uncoloured_set  # noqa: E402
from pipeline.geometry.antialias import STEPS, area_channels, pixel_kinds  # noqa: E402
from pipeline.geometry.meshio import load_mesh  # noqa: E402
from pipeline.geometry.normalize import normalize  # noqa: E402
from pipeline.geometry.render import make_renderer  # noqa: E402
from pipeline.geometry.rig import Rig  # noqa: E402
from pipeline.geometry.shading import face_normals  # noqa: E402


def profile(path: Path, rig: Rig, repeats: int) -> dict:
    """ms per object of each step, the texture filtering and the whole pass; pixels per view."""
    v, f, look = load_mesh(path, appearance=True)
    v = normalize(v, f)[0]
    depth, ids = make_renderer("raster", rig).render_ids(v, f, cutout=look.cutout())
    fn = face_normals(v, f)
    poses = rig.poses()
    lit = not look.colored

    def best(lk, upto):
        t = np.inf
        for _ in range(repeats):
            s = time.perf_counter()
            area_channels(ids, depth, v, f, fn, lk, rig, poses, lit, True, False, upto=upto)
            t = min(t, time.perf_counter() - s)
        return t * 1e3

    best(look, len(STEPS))          # compiled and warm
    cumulative = [best(look, k) for k in range(len(STEPS) + 1)]
    plain = dataclasses.replace(look, face_texture=np.full(len(f), -1, np.int32)) if len(look.face_texture) else look
    out = {"setup": cumulative[0]}
    for k, name in enumerate(STEPS):
        out[name] = cumulative[k + 1] - cumulative[k]
    out["total"] = cumulative[-1]
    out["texture filtering"] = cumulative[-1] - best(plain, len(STEPS)) if plain is not look else 0.0
    kinds = pixel_kinds(ids, depth, v, f, fn, look, rig, poses, lit)
    out.update({k: x / len(poses) for k, x in kinds.items()})
    return out


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("meshes", type=Path, nargs="*")
    ap.add_argument("--corpus", type=Path, default=ROOT.parent / "shared" / "corpus" / "trimesh-models")
    ap.add_argument("--modelnet", type=Path, default=ROOT.parent / "shared" / "modelnet-sample" / "ModelNet10")
    ap.add_argument("--repeats", type=int, default=3)
    a = ap.parse_args()
    rig = Rig()
    sets = ({"given": a.meshes} if a.meshes else
            {"textured": [a.corpus / n for n in TEXTURED], "uncoloured": uncoloured_set(a.modelnet)})
    cpu = next((ln.split(":", 1)[1].strip() for ln in Path("/proc/cpuinfo").read_text().splitlines()
                if ln.startswith("model name")), "?")
    print(f"CPU: {cpu}; {rig.n_views} views of {rig.image_size} px; ms per object, best of {a.repeats}\n")
    cols = ["setup", *STEPS, "total", "texture filtering", "hits", "edge", "colour edge", "tiled"]
    for name, meshes in sets.items():
        print(f"## {name}\n")
        print("| mesh | " + " | ".join(cols) + " |")
        print("|---|" + "---|" * len(cols))
        rows = []
        for p in meshes:
            r = profile(p, rig, a.repeats)
            rows.append(r)
            print(f"| {p.name} | " + " | ".join(f"{r[c]:.1f}" if c in r and c not in ("hits", "edge", "colour edge",
                                                                                       "tiled") else f"{r[c]:.0f}"
                                                  for c in cols) + " |", flush=True)
        tot = {c: sum(r[c] for r in rows) for c in cols}
        print("| **sum** (pixels: per view, summed) | " + " | ".join(f"{tot[c]:.0f}" for c in cols) + " |")
        share = {c: 100 * tot[c] / tot["total"] for c in ["setup", *STEPS, "texture filtering"]}
        print("| share of the pass | " + " | ".join(f"{share[c]:.0f} %" if c in share else "" for c in cols) + " |\n")


if __name__ == "__main__":
    main()
