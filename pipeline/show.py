"""Pictures: the 60 views of an object as a contact sheet beside its entropy map."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .entropy import entropy_map
from .peaks import find_peaks


def contact_sheet(depth: np.ndarray, entropy: np.ndarray, path: str | Path, title: str = "",
                  n_rings: int = 5, n_azimuths: int = 12, polar_deg=None, azimuth_deg=None) -> Path:
    """Write a PNG: (n_views, H, W) uint8 views as a rings x azimuths sheet, and the
    entropy heat map with its peaks (best views) marked; peaks are framed on the sheet too."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.patches import Rectangle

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


def save_figure(fig, path: str | Path, dpi: int = 90) -> Path:
    """Lay out, write atomically as PNG (temp file, then rename) and close a matplotlib figure."""
    import matplotlib.pyplot as plt

    fig.tight_layout()
    path = Path(path)
    tmp = path.with_name(f".{path.name}.tmp.png")
    fig.savefig(tmp, dpi=dpi)
    plt.close(fig)
    tmp.replace(path)
    return path
