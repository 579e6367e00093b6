"""Normalization to the unit cube [-0.5, 0.5]^3."""

from __future__ import annotations

import numpy as np


def normalize(vertices: np.ndarray, faces: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Centre and scale a mesh into the unit cube.

    The axis-aligned bounding box of the vertices that ``faces`` use (unused
    vertices are ignored: they must not shift or shrink the object) is centred
    on the origin and its largest extent scaled to 1.

    Returns ``(normalized (V,3) float64, transform (4,4))`` with
    ``normalized = (transform @ [v, 1])[:3]`` = ``scale * (v - centre)``.
    Unused vertices are transformed too, and may fall outside the cube.
    """
    v = np.asarray(vertices, dtype=np.float64)
    used = v[np.unique(faces)]
    lo, hi = used.min(0), used.max(0)
    centre = (lo + hi) / 2
    extent = (hi - lo).max()
    if not extent > 0:
        raise ValueError("zero-extent mesh cannot be normalized")
    scale = 1.0 / extent
    t = np.eye(4)
    t[:3, :3] *= scale
    t[:3, 3] = -scale * centre
    return (v - centre) * scale, t
