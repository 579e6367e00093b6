"""Pictures, written as PNGs (matplotlib, Agg backend): an object's 60 views beside its
entropy map, a prediction's views, a scene from above (the evaluation's charts:
:mod:`pipeline.learn.plots`)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .core.figures import pyplot, save_figure
from .geometry.entropy import entropy_map
from .geometry.peaks import find_peaks


def contact_sheet(depth: np.ndarray, entropy: np.ndarray, path: str | Path, title: str = "",
                  n_rings: int = 5, n_azimuths: int = 12, polar_deg=None, azimuth_deg=None) -> Path:
    """Write a PNG: (n_views, H, W) uint8 views as a rings x azimuths sheet, and the
    entropy heat map with its peaks (best views) marked; peaks are framed on the sheet too."""
    from matplotlib.patches import Rectangle

    plt = pyplot()

    emap = entropy_map(entropy, n_rings, n_azimuths)
    peaks = find_peaks(emap)
    h, w = depth.shape[1:]
    sheet = depth.reshape(n_rings, n_azimuths, h, w).transpose(0, 2, 1, 3).reshape(n_rings * h, n_azimuths * w)
    polar_deg = polar_deg if polar_deg is not None else 180 / (n_rings + 1) * (np.arange(n_rings) + 1)
    azimuth_deg = azimuth_deg if azimuth_deg is not None else 360 / n_azimuths * np.arange(n_azimuths)
    fig, (a0, a1) = plt.subplots(1, 2, figsize=(20, 4.6), gridspec_kw={"width_ratios": [12, 6]})
    a0.imshow(sheet, cmap="gray", vmin=0, vmax=255)
    for rank, (r, a) in enumerate(peaks):
        a0.add_patch(Rectangle((a * w, r * h), w - 1, h - 1, fill=False, ec="red", lw=2))
        a0.text(a * w + 6, r * h + 24, f"#{rank + 1}", color="red", fontsize=9, weight="bold")
    a0.set_xticks((np.arange(n_azimuths) + 0.5) * w, [f"{x:g}°" for x in azimuth_deg], fontsize=8)
    a0.set_yticks((np.arange(n_rings) + 0.5) * h, [f"{x:g}°" for x in polar_deg], fontsize=8)
    a0.set_xlabel("azimuth (from +X, counter-clockwise)")
    a0.set_ylabel("ring (polar angle from +Z)")
    a0.set_title("depth views (view = 12·ring + azimuth); red: best views")
    im = a1.imshow(emap, cmap="viridis", aspect="auto")
    for rank, (r, a) in enumerate(peaks):
        a1.plot(a, r, "r*", ms=14)
        a1.text(a + 0.2, r - 0.2, f"{rank + 1}", color="red", fontsize=9, weight="bold")
    for r in range(n_rings):
        for a in range(n_azimuths):
            a1.text(a, r + 0.25, f"{emap[r, a]:.2f}", ha="center", fontsize=6, color="white")
    a1.set_xticks(range(n_azimuths), [f"{x:g}" for x in azimuth_deg], fontsize=8)
    a1.set_yticks(range(n_rings), [f"{x:g}" for x in polar_deg], fontsize=8)
    a1.set_title("entropy map (bits)")
    fig.colorbar(im, ax=a1, fraction=0.04)
    if title:
        fig.suptitle(title)
    return save_figure(fig, path, dpi=80)


def view_sheet(images: np.ndarray, entropy: np.ndarray, path: str | Path, title: str = "",
               labels: list[str] | None = None, columns: int = 12) -> Path:
    """Write a PNG of every view of an object on a rig without rings and azimuths (or of any
    channel): (n_views, H, W) grey, (n_views, H, W, 3) RGB or (n_views, H, W, 4) RGBA images in rows of ``columns``,
    each titled with its label (default: its view index) and entropy."""
    plt = pyplot()

    n = len(images)
    cols = min(n, columns)
    rows = (n + cols - 1) // cols
    fig, axes = plt.subplots(rows, cols, figsize=(1.6 * cols, 1.8 * rows + 0.6), squeeze=False)
    for ax in axes.ravel():
        ax.axis("off")
    for k, (ax, img) in enumerate(zip(axes.ravel(), images)):
        grey = img.ndim == 2
        ax.imshow(img, cmap="gray" if grey else None, vmin=0 if grey else None,
                  vmax=(img.max() or 1) if grey and img.dtype == np.uint16 else (255 if grey else None))
        ax.set_title(f"{labels[k] if labels else f'view {k}'}\n{entropy[k]:.2f} bits", fontsize=7)
    if title:
        fig.suptitle(title)
    return save_figure(fig, path, dpi=80)


def prediction_png(result, path: str | Path, n_azimuths: int = 12) -> Path:
    """A picture of the views used (a :class:`pipeline.learn.infer.Prediction` with its depth),
    each with its predicted class and viewpoint."""
    plt = pyplot()

    depth = result.depth
    n = len(depth)
    cols = min(n, 6)
    rows = (n + cols - 1) // cols
    fig, axes = plt.subplots(rows, cols, figsize=(2.6 * cols, 2.9 * rows + 0.6), squeeze=False)
    for ax in axes.ravel():
        ax.axis("off")
    for ax, img, pv in zip(axes.ravel(), depth, result.per_view):
        ax.imshow(img, cmap="gray", vmin=0, vmax=255)
        ok = pv["class"] == result.class_name
        ax.set_title(f"view {pv['view']} (r{pv['ring']}, a{pv['azimuth']})\n{pv['class']} {pv['class_prob']:.2f}"
                     f" | vp {pv['viewpoint']}", fontsize=8, color="black" if ok else "red")
    pose = result.pose
    fig.suptitle(f"{Path(result.source).name}: {result.class_name} (confidence {result.confidence:.2f}), "
                 f"turned {pose['yaw_deg']:.0f}° about +Z (vote: {pose['vote_deg']:g}°)", fontsize=10)
    return save_figure(fig, path)


def overview_png(points: np.ndarray, result: dict, path: str | Path) -> Path:
    """The scene seen from above the plane: points (candidates coloured) with boxes and labels."""
    from .learn.scene import plane_frame

    plt = pyplot()

    plane = np.asarray(result["plane"])
    frame = plane_frame(plane)
    local = np.asarray(points) @ frame.T
    fig, ax = plt.subplots(figsize=(7, 7))
    step = max(1, len(local) // 60000)
    ax.scatter(local[::step, 0], local[::step, 1], s=0.3, c="0.75")
    colours = plt.cm.tab10.colors
    for c in result["candidates"]:
        col = colours[c["id"] % 10]
        b = c["box"]
        centre = frame @ np.asarray(b["center"])
        rot = frame @ np.asarray(b["rotation"])
        ex = np.asarray(b["extent"]) / 2
        corners = np.array([[-1, -1], [1, -1], [1, 1], [-1, 1], [-1, -1]]) * ex[:2]
        xy = corners @ rot[:2, :2].T + centre[:2]
        ax.plot(xy[:, 0], xy[:, 1], color=col, lw=2)
        front = centre[:2] + rot[:2, 0] * ex[0]
        ax.plot([centre[0], front[0]], [centre[1], front[1]], color=col, lw=1)
        ax.text(xy[2, 0], xy[2, 1], f"{c['class']} {c['confidence']:.2f}\n{c['pose']['yaw_deg']:.0f}°",
                color=col, fontsize=9, weight="bold")
    ax.set_aspect("equal")
    ax.set_title(f"{Path(result['source']).name}: {len(result['candidates'])} object(s) on the plane "
                 f"(view from above; line = front)")
    return save_figure(fig, path)
