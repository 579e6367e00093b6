"""Table 3 of the paper: single-view accuracy against the fraction of the training data.

The full classifier (fraction 1) and the classifiers trained on fractions of the training
*views* (every object keeps one: the paper's experiment) or of the training *objects* (a
harder one) are read from their ``metrics.json`` (test class and viewpoint accuracy on the
drawn test views, ``train_classifier.test_views`` per object). The stage ``table3`` writes
them; ``evaluate`` does not wait for them (``more-data experiment --table3``).
"""

from __future__ import annotations

import json
from pathlib import Path

from ..core.errors import DatasetError
from ..core.fileio import write_csv, write_json
from ..core.figures import pyplot, save_figure

#: Table 3's two experiments: the metrics key and what the fraction keeps
KINDS = {"train_fraction": "views", "train_fraction_objects": "objects"}


def fraction_rows(full: Path, fraction_models: dict[float, Path]) -> dict[str, dict[str, float]]:
    """``{"1": {"class_acc", "view_acc"}, "0.3333": ...}``: the full classifier's folder ``full``
    (fraction 1) and ``{fraction: folder}``, largest fraction first. A folder without
    ``metrics.json`` is an error naming it (the stage runs after every classifier)."""
    rows = {}
    for frac, folder in [(1.0, Path(full))] + sorted(fraction_models.items(), reverse=True):
        path = Path(folder) / "metrics.json"
        if not path.is_file():
            raise DatasetError(f"{path}: no metrics (train that classifier first)")
        m = json.loads(path.read_text())
        rows[f"{frac:g}"] = {"class_acc": m["test_class_acc"], "view_acc": m["test_view_acc"]}
    return rows


def table3(full: Path, fraction_models: dict[str, dict[float, Path]], out: str | Path) -> dict:
    """Write ``out/metrics.json`` (``{"ran": true, "train_fraction": rows, "train_fraction_objects":
    rows}``, rows of :func:`fraction_rows`), one CSV per kind and ``out/table3.png``; return the
    metrics. ``fraction_models``: ``{"views": {fraction: folder}, "objects": {...}}``."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    metrics = {"ran": True, **{key: fraction_rows(full, fraction_models.get(kind) or {})
                               for key, kind in KINDS.items()}}
    write_json(out / "metrics.json", metrics)
    for key in KINDS:
        write_csv(out / f"{key}.csv", ["fraction", "class_acc", "view_acc"],
                  [(f, m["class_acc"], m["view_acc"]) for f, m in metrics[key].items()])
    table3_png(metrics, out / "table3.png")
    return metrics


def table3_png(metrics: dict, path: str | Path) -> Path:
    """Class and viewpoint accuracy against the fraction trained on (log axis), one line per kind."""
    plt = pyplot()
    fig, axes = plt.subplots(1, 2, figsize=(9, 3.6), sharey=True)
    for ax, what, title in zip(axes, ("class_acc", "view_acc"), ("class", "viewpoint (of 60)")):
        for key, kind in KINDS.items():
            rows = metrics[key]
            xs = [float(f) for f in rows]
            ax.plot(xs, [r[what] for r in rows.values()], marker="o", label=f"fraction of the training {kind}")
        ax.set_xscale("log")
        ax.set_xlabel("fraction of the training data")
        ax.set_title(f"single-view {title} accuracy (test)")
        ax.grid(alpha=0.3)
    axes[0].set_ylabel("accuracy")
    axes[1].legend(fontsize=8)
    return save_figure(fig, path)
