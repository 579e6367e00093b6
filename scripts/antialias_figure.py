"""The picture of docs/consumers.md "Colour": point samples, the default area averages and the
suite's supersampled reference, side by side, with enlarged crops of a silhouette and of a
minified texture.

    python scripts/antialias_figure.py MESH [--view 25] [--size 224] [--out docs/img/rgb-antialias.png]

Each render is composited over a grey checkerboard with its alpha (straight alpha, as the PNGs
store it), so the coverage at the silhouette shows.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from pipeline.geometry.color import render_rgb  # noqa: E402
from pipeline.geometry.meshio import load_mesh  # noqa: E402
from pipeline.geometry.normalize import normalize  # noqa: E402
from pipeline.geometry.render import make_renderer  # noqa: E402
from pipeline.geometry.rig import Rig  # noqa: E402
from tests.raycast_reference import assets, reference_rgba  # noqa: E402


def over_checker(rgba: np.ndarray) -> np.ndarray:
    h, w = rgba.shape[:2]
    odd = ((np.arange(h)[:, None] // 8 + np.arange(w)[None, :] // 8) % 2)[..., None]
    chk = np.where(odd, [70, 100, 170], [40, 60, 120])      # blue: apart from any grey
    a = rgba[..., 3:4] / 255.0
    return (rgba[..., :3] * a + chk * (1 - a)).astype(np.uint8)


def main():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("mesh", help="a textured mesh, or 'checker' for the suite's one-texel checker sphere")
    ap.add_argument("--view", type=int, default=25)
    ap.add_argument("--size", type=int, default=224)
    ap.add_argument("--crop", type=int, default=40, help="side of the enlarged crops, pixels")
    ap.add_argument("--out", type=Path, default=Path("docs/img/rgb-antialias.png"))
    a = ap.parse_args()
    rig = Rig(image_size=a.size)
    if a.mesh == "checker":
        v, f, look = assets()["one-texel checker sphere"]
        name = "one-texel checker sphere (true colour: sRGB 188)"
    else:
        v, f, look = load_mesh(a.mesh, appearance=True)
        v = normalize(v, f)[0]
        name = Path(a.mesh).name
    depth, ids = make_renderer("raster", rig).render_ids(v, f, views=[a.view], cutout=look.cutout())
    images = {"point samples (antialias: false)": render_rgb(depth, ids, v, f, look, rig, views=[a.view],
                                                             antialias=False)[0],
              "area averages (the default)": render_rgb(depth, ids, v, f, look, rig, views=[a.view])[0],
              "reference: 16×16 rays per pixel": reference_rgba(v, f, look, rig, [a.view], 16)[0][0]}
    alpha = images["reference: 16×16 rays per pixel"][..., 3]
    from scipy import ndimage

    edge = np.argwhere((alpha > 0) & (alpha < 255))
    inner = [np.unravel_index(np.argmax(ndimage.distance_transform_edt(alpha == 255)), alpha.shape)]
    c = a.crop
    crops = []
    for pts in (edge, inner):
        r, col = pts[len(pts) // 3] if len(pts) else (a.size // 2, a.size // 2)
        r0, c0 = int(np.clip(r - c // 2, 0, a.size - c)), int(np.clip(col - c // 2, 0, a.size - c))
        crops.append((r0, c0))
    fig, axes = plt.subplots(3, 3, figsize=(10, 10.5))
    for j, (title, im) in enumerate(images.items()):
        shown = over_checker(im)
        axes[0, j].imshow(shown, interpolation="nearest")
        axes[0, j].set_title(title, fontsize=9)
        for i, (r0, c0) in enumerate(crops):
            axes[0, j].add_patch(plt.Rectangle((c0, r0), c, c, fill=False, color="red" if i == 0 else "blue"))
            axes[1 + i, j].imshow(shown[r0:r0 + c, c0:c0 + c], interpolation="nearest")
            axes[1 + i, j].set_title(("silhouette" if i == 0 else "inside") + f", enlarged {a.size // c}×",
                                     fontsize=8)
    for ax in axes.ravel():
        ax.set_xticks([])
        ax.set_yticks([])
    fig.suptitle(f"{name}, view {a.view}, {a.size} px: rgb over a checkerboard by its alpha", fontsize=10)
    fig.tight_layout()
    a.out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(a.out, dpi=90)
    print(a.out)


if __name__ == "__main__":
    main()
