"""The pictures of docs/consumers.md, from a real build: one mesh of the ModelNet sample
rendered on the circle-12 rig with every channel, its 12 shaded views read back as one
MVCNN-style stack, and the point cloud back-projected from all 12 views' cameras and
metric depth, beside the source mesh's vertices (in the source frame).

    python scripts/consumer_figures.py ../shared/modelnet-sample/ModelNet10 chair_0890 docs/img
"""

from __future__ import annotations

import argparse
import sys
import tempfile
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from pipeline.config import DataSpec  # noqa: E402
from pipeline.core.figures import pyplot, save_figure  # noqa: E402
from pipeline.data.build import render_split  # noqa: E402
from pipeline.data.dataset import scan  # noqa: E402
from pipeline.data.shards import SplitReader, view_points  # noqa: E402
from pipeline.geometry.channels import CHANNELS  # noqa: E402
from pipeline.geometry.meshio import load_mesh  # noqa: E402
from pipeline.geometry.rig import Rig  # noqa: E402
from pipeline.learn.torchdata import ObjectViews  # noqa: E402


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("root", type=Path)
    ap.add_argument("object_id")
    ap.add_argument("out", type=Path)
    a = ap.parse_args()
    split = "test" if list(a.root.glob(f"*/test/{a.object_id}.off")) else "train"
    classes, entries = scan(a.root, split)
    entry = next(e for e in entries if e.object_id == a.object_id)
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / split
        render_split(a.root, [entry], classes, out, split, DataSpec(rig=Rig(rig="circle-12"), channels=CHANNELS),
                     jobs=1, progress=False)
        stack, label = next(iter(ObjectViews(out, channel="shaded")))
        reader = SplitReader(out)
        obj = next(reader.objects())
        views = list(reader.views())
    plt = pyplot()
    a.out.mkdir(parents=True, exist_ok=True)

    fig, axes = plt.subplots(3, 12, figsize=(18, 4.8))
    for k in range(12):
        for row, (name, img) in enumerate((("shaded", stack[k].numpy()), ("normals", views[k]["normals"]),
                                           ("metric depth", views[k]["metric_depth"]))):
            ax = axes[row, k]
            crop = img[40:184, 40:184]
            ax.imshow(crop, cmap="gray" if crop.ndim == 2 else None,
                      vmin=(crop[crop > 0].min() if name == "metric depth" and (crop > 0).any() else None))
            ax.set_xticks([])
            ax.set_yticks([])
            if k == 0:
                ax.set_ylabel(name, fontsize=10)
            if row == 0:
                ax.set_title(f"view {k}: {30 * k}°", fontsize=9)
    fig.suptitle(f"{a.object_id} ({classes[label]}) on the circle-12 rig: the (12, 224, 224) stack ObjectViews "
                 f"yields, and two more channels (centre 144 px shown)", fontsize=11)
    views_png = save_figure(fig, a.out / "consumer-views.png", dpi=80)

    import trimesh

    v, f = load_mesh(a.root / obj["source"])
    surface, _ = trimesh.sample.sample_surface(trimesh.Trimesh(v, f, process=False), 20000, seed=0)
    pts = np.concatenate([view_points(view, obj)["source"] for view in views])
    sample = pts[np.random.default_rng(0).choice(len(pts), min(len(pts), 20000), replace=False)]
    fig = plt.figure(figsize=(12, 5.5))
    for i, (title, p, colour) in enumerate(((f"{len(pts):,} points back-projected from the 12 views "
                                             f"(metric depth, stored cameras)", sample, "tab:blue"),
                                            (f"20,000 points sampled on the source mesh ({len(f):,} triangles)", surface,
                                             "tab:gray"))):
        ax = fig.add_subplot(1, 2, i + 1, projection="3d")
        ax.scatter(p[:, 0], p[:, 1], p[:, 2], s=0.4, c=colour)
        lo, hi = v.min(0), v.max(0)
        c, r = (lo + hi) / 2, (hi - lo).max() / 2
        ax.set_xlim(c[0] - r, c[0] + r)
        ax.set_ylim(c[1] - r, c[1] + r)
        ax.set_zlim(c[2] - r, c[2] + r)
        ax.view_init(elev=20, azim=-60)
        ax.set_title(title, fontsize=10)
    fig.suptitle(f"{a.object_id}: in the source mesh's frame (source units)", fontsize=11)
    points_png = save_figure(fig, a.out / "consumer-points.png", dpi=80)
    print(views_png, points_png, f"{len(pts)} points")


if __name__ == "__main__":
    main()
