"""The evaluation's charts, written as PNGs: accuracy against the number of views per
view-selection strategy, accuracy against the mean views of adaptive stopping, views used
per class, the confusion matrix."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..core.figures import pyplot, save_figure


def selection_curve_png(rows: list[dict], path: str | Path, objects: str = "test split") -> Path:
    """Class and pose accuracy against the number of views, one line per strategy (rows of
    :func:`pipeline.learn.view_tables.selection_curve`), the all-views vote dashed; ``objects`` names
    the objects on the y axis."""
    plt = pyplot()

    fig, axes = plt.subplots(1, 2, figsize=(10, 4), sharey=True)
    ks = [r["k"] for r in rows[:-1]]
    for ax, what in zip(axes, ("class", "pose")):
        for s in [c.removesuffix("_class") for c in rows[0] if c.endswith("_class")]:
            style = {"ls": ":"} if s.startswith("true_") else {"color": "0.5"} if s == "random" else {}
            ax.plot(ks, [r[f"{s}_{what}"] for r in rows[:-1]], marker="o", ms=3, label=s, **style)
        ax.axhline(rows[-1][f"random_{what}"], color="0.4", ls="--", label=f"all {rows[-1]['k']} views")
        ax.set_xlabel("views used (k)")
        ax.set_title(f"{what} accuracy" + (" (yaw, vote)" if what == "pose" else ""))
        ax.grid(alpha=0.3)
    axes[0].set_ylabel(f"accuracy ({objects})")
    axes[1].legend(fontsize=8)
    return save_figure(fig, path)


def adaptive_png(sweep: list[dict], path: str | Path, objects: str = "test split", chosen: dict | None = None,
                 all_views: dict | None = None) -> Path:
    """Class and pose accuracy against the mean number of views, one point per pair of
    thresholds of :func:`pipeline.learn.view_tables.adaptive_sweep` (one line per yaw threshold),
    the ``chosen`` thresholds starred and the all-views vote dashed."""
    plt = pyplot()

    fig, axes = plt.subplots(1, 2, figsize=(10, 4), sharey=True)
    for ax, what in zip(axes, ("class", "pose")):
        for y in sorted({r["stop_yaw"] for r in sweep}):
            rows = sorted((r for r in sweep if r["stop_yaw"] == y), key=lambda r: r["mean_views"])
            ax.plot([r["mean_views"] for r in rows], [r[f"{what}_acc"] for r in rows], marker="o", ms=3,
                    label=f"yaw >= {y:g}")
        if chosen is not None:
            ax.plot(chosen["mean_views"], chosen[f"{what}_acc"], "r*", ms=14,
                    label=f"select: class >= {chosen['stop_class']:g}, yaw >= {chosen['stop_yaw']:g}")
        if all_views is not None:
            ax.axhline(all_views[f"{what}_acc"], color="0.4", ls="--", label="all views")
        ax.set_xlabel("mean views per object")
        ax.set_title(f"{what} accuracy, adaptive views")
        ax.grid(alpha=0.3)
    axes[0].set_ylabel(f"accuracy ({objects})")
    axes[1].legend(fontsize=7)
    return save_figure(fig, path)


def views_per_class_png(views_per_class: dict, path: str | Path) -> Path:
    """Violin plot of the number of views used per object, per class (Fig. 8)."""
    plt = pyplot()

    names = [c for c, ks in views_per_class.items() if ks]
    fig, ax = plt.subplots(figsize=(max(6, 0.9 * len(names)), 4))
    data = [views_per_class[c] for c in names]
    ax.violinplot(data, showmedians=True)
    ax.set_xticks(range(1, len(names) + 1), names, rotation=30, ha="right")
    ax.set_ylabel("best views used")
    ax.set_title("views chosen per class (test split)")
    return save_figure(fig, path)


def confusion_png(pairs, classes, path: str | Path) -> Path:
    """The confusion matrix of ``(actual, predicted)`` class-name pairs, counts written in."""
    plt = pyplot()

    m = np.zeros((len(classes), len(classes)), int)
    for a, p in pairs:
        m[classes.index(a), classes.index(p)] += 1
    fig, ax = plt.subplots(figsize=(6.5, 5.5))
    ax.imshow(m, cmap="Blues")
    for i in range(len(classes)):
        for j in range(len(classes)):
            if m[i, j]:
                ax.text(j, i, m[i, j], ha="center", va="center", fontsize=8,
                        color="white" if m[i, j] > m.max() / 2 else "black")
    ax.set_xticks(range(len(classes)), classes, rotation=45, ha="right", fontsize=8)
    ax.set_yticks(range(len(classes)), classes, fontsize=8)
    ax.set_xlabel("predicted (majority vote over the chosen views)")
    ax.set_ylabel("actual")
    return save_figure(fig, path)
