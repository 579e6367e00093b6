"""Pictures of one object in each consumer layout, read back from the exported files only
(docs/consumers.md):

    python scripts/layout_figures.py OBJECT_ID CLASS OUT_IMG --mvcnn DIR --viewgcn DIR \\
        --rotationnet DIR --nerf DIR --points DIR

Each DIR is an export root (``more-data export --format ...``); writes
``OUT_IMG/layout-<format><TAG>.png`` for each one given (``--tag -rgb``: another set, e.g.
of a textured object's ``rgb`` exports).
"""

from __future__ import annotations

import argparse
import glob
import json
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from PIL import Image  # noqa: E402


def strip(files: list[str], title: str, out: Path, per_row: int) -> None:
    rows = -(-len(files) // per_row)
    fig, axes = plt.subplots(rows, per_row, figsize=(1.3 * per_row, 1.45 * rows + 0.4), squeeze=False)
    for ax in axes.ravel():
        ax.axis("off")
    for ax, f in zip(axes.ravel(), files):
        ax.imshow(np.asarray(Image.open(f)), cmap="gray", interpolation="nearest")
        ax.set_title(Path(f).name.rsplit("_", 1)[-1], fontsize=7)
    fig.suptitle(title, fontsize=9)
    fig.tight_layout()
    fig.savefig(out, dpi=110)
    plt.close(fig)


def nerf(scene: Path, out: Path) -> None:
    t = json.loads((scene / "transforms.json").read_text())
    frame = t["frames"][len(t["frames"]) // 3]
    fig = plt.figure(figsize=(10, 2.8))
    for i, (key, title) in enumerate((("file_path", "images/ (RGBA)"), ("depth_file_path", "depth/ (16-bit z)"),
                                      ("mask_path", "masks/"))):
        ax = fig.add_subplot(1, 4, i + 1)
        im = np.asarray(Image.open(scene / frame[key])).astype(float)
        ax.imshow(np.where(im > 0, im, np.nan) if key == "depth_file_path" else im.astype(np.uint8),
                  cmap="viridis" if key == "depth_file_path" else "gray")
        ax.set_title(f"{title}\n{frame[key]}", fontsize=7)
        ax.axis("off")
    ax = fig.add_subplot(1, 4, 4, projection="3d")
    c = np.array([np.asarray(f["transform_matrix"])[:3, 3] for f in t["frames"]])
    ax.scatter(*c.T, s=6, c="tab:blue")
    m = np.asarray(frame["transform_matrix"])
    ax.scatter(*m[:3, 3], s=30, c="tab:red")
    ax.quiver(*m[:3, 3], *(-m[:3, 2] * 0.8), color="tab:red")   # the camera looks along its -Z
    ax.set_title("transform_matrix of every frame\n(red: this one, looking along -Z)", fontsize=7)
    r = 1.1 * np.abs(c).max()
    ax.set(xlim=(-r, r), ylim=(-r, r), zlim=(-r, r))
    ax.scatter(0, 0, 0, s=20, c="k", marker="+")   # the object, at the origin
    ax.set_box_aspect((1, 1, 1))
    fig.suptitle(f"nerf: {scene.name}, fl_x {t['fl_x']:.1f} px, {t['w']}x{t['h']}", fontsize=9)
    fig.tight_layout()
    fig.savefig(out, dpi=110)
    plt.close(fig)


def points(path: Path, out: Path) -> None:
    rows = np.loadtxt(path, delimiter=",")[::4]
    fig = plt.figure(figsize=(4.2, 4.2))
    ax = fig.add_subplot(projection="3d")
    ax.scatter(*rows[:, :3].T, s=1.5, c=(rows[:, 3:] + 1) / 2)
    ax.set_box_aspect(np.ptp(rows[:, :3], axis=0))
    ax.set_title(f"points: {path.name}, {len(rows) * 4} rows x,y,z,nx,ny,nz\n(every 4th, coloured by normal)",
                 fontsize=8)
    fig.tight_layout()
    fig.savefig(out, dpi=110)
    plt.close(fig)


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("object_id")
    ap.add_argument("class_name")
    ap.add_argument("out", type=Path)
    for fmt in ("mvcnn", "viewgcn", "rotationnet", "nerf", "points"):
        ap.add_argument(f"--{fmt}", type=Path)
    ap.add_argument("--split", default="test")
    ap.add_argument("--tag", default="", help="appended to each picture's name")
    a = ap.parse_args(argv)
    a.out.mkdir(parents=True, exist_ok=True)
    o, c, s = a.object_id, a.class_name, a.split
    if a.mvcnn:
        files = sorted(glob.glob(f"{a.mvcnn}/{c}/{s}/{o}_*_v*.png"))
        channel = Path(files[0]).name[len(o) + 1:].rsplit("_v", 1)[0]
        strip(files, f"mvcnn: {c}/{s}/{o}_{channel}_v001..012.png", a.out / f"layout-mvcnn{a.tag}.png", 12)
    if a.viewgcn:
        strip(sorted(glob.glob(f"{a.viewgcn}/{c}/{s}/{o}_*_v*.png")),
              f"viewgcn: {c}/{s}/{o}_shaded_v001..020.png (RotationNet's vertex order)", a.out / "layout-viewgcn.png", 10)
    if a.rotationnet:
        strip(sorted(glob.glob(f"{a.rotationnet}/{s}/{c}/{o}_*.png")),
              f"rotationnet: {s}/{c}/{o}_001..020.png (case-2 vertex order)", a.out / "layout-rotationnet.png", 10)
    if a.nerf:
        nerf(a.nerf / s / o, a.out / f"layout-nerf{a.tag}.png")
    if a.points:
        points(a.points / c / f"{o}.txt", a.out / "layout-points.png")


if __name__ == "__main__":
    main()
