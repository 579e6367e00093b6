"""The per-object computation: mesh -> unit cube -> voxels -> depth views (and the optional
channels, in the same render) -> entropy."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..config import DataSpec
from ..geometry.channels import TRIANGLE_CHANNELS, render_channels
from ..geometry.depth import encode_depth_counts
from ..geometry.entropy import entropy_from_counts
from ..geometry.normalize import normalize
from ..geometry.render import DepthRenderer
from ..geometry.voxelize import voxelize


@dataclass
class ObjectData:
    """Everything MORE learns from one object.

    ``voxels``: (56, 56, 56) bool, ``grid[i, j, k]`` = (x, y, z).
    ``depth``: (n_views, H, W) uint8 8-bit depth images (see :mod:`pipeline.geometry.depth`).
    ``entropy``: (n_views,) float32 bits, index ``12 * ring + azimuth``.
    ``transform``: (4, 4) the normalization applied to the source vertices.
    ``near``, ``far``: (n_views,) float32 each view's depth range (:func:`pipeline.geometry.depth.depth_range`).
    ``channels``: the optional channels asked for (:mod:`pipeline.geometry.channels`), name -> images.
    """

    voxels: np.ndarray
    depth: np.ndarray
    entropy: np.ndarray
    transform: np.ndarray
    near: np.ndarray
    far: np.ndarray
    channels: dict


def prepare_mesh(vertices: np.ndarray, faces: np.ndarray, spec: DataSpec | None = None
                 ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Normalize and voxelize a validated mesh as ``spec`` says (default: the paper's) ->
    ``(normalized vertices (V, 3), voxels (G, G, G) bool, transform (4, 4))``."""
    spec = spec or DataSpec()
    v, transform = normalize(vertices, faces, spec.frame.normalize)
    vox = voxelize(v, faces, grid=spec.voxels.grid, pad=spec.voxels.pad, fill=spec.voxels.fill)
    return v, vox, transform


def process_mesh(vertices: np.ndarray, faces: np.ndarray, renderer: DepthRenderer,
                 spec: DataSpec | None = None) -> ObjectData:
    """Run the whole per-object path on a validated mesh (see :func:`pipeline.geometry.meshio.load_mesh`):
    :func:`prepare_mesh`, all views rendered, 8-bit encoded, entropies, and the channels of
    ``spec.channels`` from the same render."""
    spec = spec or DataSpec()
    v, vox, transform = prepare_mesh(vertices, faces, spec)
    ids = None
    if any(c in spec.channels for c in TRIANGLE_CHANNELS):
        depth, ids = renderer.render_ids(v, faces)
    else:
        depth = renderer(v, faces)
    depth8, hist, near, far = encode_depth_counts(depth, ranges=True)
    ent = entropy_from_counts(hist).astype(np.float32)
    channels = render_channels(depth, ids, v, faces, renderer.rig, spec.channels)
    return ObjectData(voxels=vox, depth=depth8, entropy=ent, transform=transform, near=near, far=far,
                      channels=channels)
