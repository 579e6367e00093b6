"""The per-object computation: mesh -> unit cube -> voxels -> 60 depth views -> entropy."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .depth import encode_depth_counts
from .entropy import entropy_from_counts
from .normalize import normalize
from .render import DepthRenderer
from .voxelize import GRID, PAD, voxelize


@dataclass
class ObjectData:
    """Everything MORE learns from one object.

    ``voxels``: (56, 56, 56) bool, ``grid[i, j, k]`` = (x, y, z).
    ``depth``: (n_views, H, W) uint8 8-bit depth images (see :mod:`pipeline.depth`).
    ``entropy``: (n_views,) float32 bits, index ``12 * ring + azimuth``.
    ``transform``: (4, 4) the normalization applied to the source vertices.
    """

    voxels: np.ndarray
    depth: np.ndarray
    entropy: np.ndarray
    transform: np.ndarray


def process_mesh(vertices: np.ndarray, faces: np.ndarray, renderer: DepthRenderer, grid: int = GRID,
                 pad: int = PAD, fill: bool = False, normalize_mode: str = "cube") -> ObjectData:
    """Run the whole per-object path on a validated mesh (see :func:`pipeline.meshio.load_mesh`);
    ``normalize_mode`` as in :func:`pipeline.normalize.normalize`."""
    v, transform = normalize(vertices, faces, normalize_mode)
    vox = voxelize(v, faces, grid=grid, pad=pad, fill=fill)
    depth8, hist = encode_depth_counts(renderer(v, faces))
    ent = entropy_from_counts(hist).astype(np.float32)
    return ObjectData(voxels=vox, depth=depth8, entropy=ent, transform=transform)
