"""matplotlib on the file-only Agg backend, and figures written atomically as PNGs."""

from __future__ import annotations

from pathlib import Path

from .fileio import atomic_write


def pyplot():
    """matplotlib.pyplot on the file-only Agg backend (no display needed)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def save_figure(fig, path: str | Path, dpi: int = 90) -> Path:
    """Lay out, write atomically as PNG (:func:`atomic_write`) and close a matplotlib figure."""
    fig.tight_layout()
    try:
        return atomic_write(path, lambda f: fig.savefig(f, dpi=dpi, format="png"))
    finally:
        pyplot().close(fig)
