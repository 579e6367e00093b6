"""Textured meshes to try the colour channels on, made here (nothing downloaded): the test
suite's procedural assets (tests/raycast_reference.py) written as OBJ + MTL + PNG in the
ModelNet layout, OUT/<name>/train/<name>.obj.

    python scripts/textured_assets.py data/textured
    more-data render --split train --root data/textured --out data/colour --channel rgb --channel mask

The one-texel checker sphere (its area average is sRGB 188 everywhere), fine red/blue stripes
on a cylinder and a card of squares: textures far finer than the 224 px views, where point
samples alias and the default area averages do not.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np
from PIL import Image

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from tests.raycast_reference import card, cylinder, one_texel_checker, squares, stripes, uv_sphere  # noqa: E402


def write_obj(folder: Path, name: str, v: np.ndarray, f: np.ndarray, uv: np.ndarray, texture: np.ndarray) -> Path:
    """``name``.obj + ``name``.mtl + ``name``.png in ``folder`` (one vertex, one UV per corner row)."""
    folder.mkdir(parents=True, exist_ok=True)
    Image.fromarray(texture).save(folder / f"{name}.png")
    (folder / f"{name}.mtl").write_text(f"newmtl {name}\nKd 1 1 1\nmap_Kd {name}.png\n")
    lines = [f"mtllib {name}.mtl", f"usemtl {name}"]
    lines += [f"v {x:.6f} {y:.6f} {z:.6f}" for x, y, z in v]
    lines += [f"vt {a:.6f} {b:.6f}" for a, b in uv]
    lines += [f"f {a + 1}/{a + 1} {b + 1}/{b + 1} {c + 1}/{c + 1}" for a, b, c in f]
    (folder / f"{name}.obj").write_text("\n".join(lines) + "\n")
    return folder / f"{name}.obj"


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("out", type=Path, help="the dataset root to write")
    a = ap.parse_args()
    made = [write_obj(a.out / "checker" / "train", "checker", *uv_sphere(), one_texel_checker()),
            write_obj(a.out / "stripes" / "train", "stripes", *cylinder(), stripes()),
            write_obj(a.out / "card" / "train", "card", *card(), squares())]
    for p in made:
        print(p)


if __name__ == "__main__":
    main()
