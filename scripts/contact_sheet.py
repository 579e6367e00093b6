"""A contact sheet of a built split: one ``rgb`` view of every object, RGBA composited over a
grey checker (so alpha shows), its id beneath; objects given the default material (a material
file missing: the objects column ``missing_materials``) are labelled so.

    python scripts/contact_sheet.py data/shards/test docs/img/corpus-sheet.png --view 25

The split must have the ``rgb`` channel (``more-data render --channel rgb``).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np
from PIL import Image, ImageDraw

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from pipeline.core.fileio import atomic_write_bytes  # noqa: E402
from pipeline.data.shards import SplitReader  # noqa: E402


def checker(size: int, square: int = 8) -> np.ndarray:
    """(size, size, 3) float: sRGB greys 0.55 and 0.75 in ``square``-pixel squares."""
    i = (np.arange(size) // square)
    return np.where(((i[:, None] + i[None, :]) % 2)[..., None] == 0, 0.75, 0.55) * np.ones(3)


def over_checker(rgba: np.ndarray) -> np.ndarray:
    """(H, W, 3) uint8: straight-alpha sRGB ``rgba`` (H, W, 4) over the checker (in sRGB, as a
    viewer shows a PNG)."""
    a = rgba[..., 3:4] / 255.0
    out = rgba[..., :3] / 255.0 * a + checker(rgba.shape[0]) * (1 - a)
    return np.round(out * 255).astype(np.uint8)


def sheet(split: Path, view: int, columns: int, tile: int) -> Image.Image:
    """The contact sheet image of ``split``'s objects, view ``view`` of each."""
    reader = SplitReader(split)
    if "rgb" not in reader.channels:
        raise SystemExit(f"{split}: the split has no rgb channel (render it with --channel rgb)")
    flagged = {o["object_id"]: bool(o.get("missing_materials"))
               for o in reader.objects(["object_id", "missing_materials"])}
    tiles = [(v["object_id"], v["rgb"]) for v in reader.views(columns=["object_id", "view", "rgb"])
             if v["view"] == view]
    rows = -(-len(tiles) // columns)
    label = 24
    img = Image.new("RGB", (columns * tile, rows * (tile + label)), "white")
    draw = ImageDraw.Draw(img)
    for k, (oid, rgba) in enumerate(tiles):
        x, y = (k % columns) * tile, (k // columns) * (tile + label)
        img.paste(Image.fromarray(over_checker(np.asarray(rgba))).resize((tile, tile), Image.LANCZOS), (x, y))
        name = oid if len(oid) <= 17 else oid[:16] + "…"
        draw.text((x + 3, y + tile + 2), name, fill="black")
        if flagged.get(oid):
            draw.text((x + 3, y + tile + 12), "default material", fill=(180, 0, 0))
    return img


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("split", type=Path, help="a built split folder (with the rgb channel)")
    ap.add_argument("out", type=Path, help="the PNG to write")
    ap.add_argument("--view", type=int, default=25, help="the view of each object shown (default 25)")
    ap.add_argument("--columns", type=int, default=12, help="tiles per row")
    ap.add_argument("--tile", type=int, default=112, help="tile size in pixels")
    a = ap.parse_args()
    import io

    buf = io.BytesIO()
    sheet(a.split, a.view, a.columns, a.tile).save(buf, format="PNG", optimize=True)
    atomic_write_bytes(a.out, buf.getvalue())
    print(a.out)


if __name__ == "__main__":
    main()
