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
    ``points``: (spec.points, 6) float32 ``x, y, z, nx, ny, nz`` on the normalized surface,
    outward unit normals (:func:`surface_points`), or None when ``spec.points`` is 0.
    """

    voxels: np.ndarray
    depth: np.ndarray
    entropy: np.ndarray
    transform: np.ndarray
    near: np.ndarray
    far: np.ndarray
    channels: dict
    points: np.ndarray | None = None


def prepare_mesh(vertices: np.ndarray, faces: np.ndarray, spec: DataSpec | None = None
                 ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Normalize and voxelize a validated mesh as ``spec`` says (default: the paper's) ->
    ``(normalized vertices (V, 3), voxels (G, G, G) bool, transform (4, 4))``."""
    spec = spec or DataSpec()
    v, transform = normalize(vertices, faces, spec.frame.normalize)
    vox = voxelize(v, faces, grid=spec.voxels.grid, pad=spec.voxels.pad, fill=spec.voxels.fill)
    return v, vox, transform


def surface_points(vertices: np.ndarray, faces: np.ndarray, n: int, key: str, seed: int = 0) -> np.ndarray:
    """(n, 6) float32 ``x, y, z, nx, ny, nz``: ``n`` area-weighted samples on the surface of
    normalized ``vertices``, with their triangles' outward unit normals
    (:mod:`pipeline.geometry.surface`), seeded by ``key`` and ``seed`` alone (the build: the
    mesh file's sha256 and 0, so the same mesh gives the same samples in every build and export)."""
    from ..geometry.surface import object_rng, outward_faces, sample_surface

    pts, nrm = sample_surface(vertices, outward_faces(vertices, faces), n, object_rng(key, seed))
    return np.hstack([pts, nrm]).astype(np.float32)


def _behind_blend(v: np.ndarray, faces: np.ndarray, renderer: DepthRenderer, appearance, cutout) -> np.ndarray:
    """(views, H, W) int32: the opaque (not ``BLEND``) triangle behind each pixel centre, -1 none,
    by index into ``faces``: what a ``BLEND`` surface is composited over in ``rgb``."""
    keep = np.flatnonzero(appearance.face_mode != 2)
    cut = None if cutout is None else (*(a[keep] for a in cutout[:4]), *cutout[4:])
    _, ids = renderer.render_ids(v, faces[keep], cutout=cut)
    return np.where(ids >= 0, keep[np.maximum(ids, 0)], -1).astype(np.int32)


def process_mesh(vertices: np.ndarray, faces: np.ndarray, renderer: DepthRenderer,
                 spec: DataSpec | None = None, sample_key: str = "", appearance=None) -> ObjectData:
    """Run the whole per-object path on a validated mesh (see :func:`pipeline.geometry.meshio.load_mesh`):
    :func:`prepare_mesh`, all views rendered, 8-bit encoded, entropies, the channels of
    ``spec.channels`` from the same render (``rgb`` from the mesh's ``appearance``, an
    :class:`~pipeline.geometry.color.Appearance`; None: no colour), and ``spec.points``
    surface points seeded by ``sample_key`` (:func:`surface_points`)."""
    spec = spec or DataSpec()
    v, vox, transform = prepare_mesh(vertices, faces, spec)
    ids = None
    cutout = appearance.cutout() if appearance is not None and renderer.makes_ids else None
    if cutout is not None:   # MASK materials: holes in every channel (the raster backend's alpha test)
        depth, ids = renderer.render_ids(v, faces, cutout=cutout)
    elif any(c in spec.channels for c in TRIANGLE_CHANNELS):
        depth, ids = renderer.render_ids(v, faces)
    else:
        depth = renderer(v, faces)
    behind = None
    if "rgb" in spec.channels and appearance is not None and renderer.makes_ids and appearance.blends():
        behind = _behind_blend(v, faces, renderer, appearance, cutout)
    depth8, hist, near, far = encode_depth_counts(depth, ranges=True)
    ent = entropy_from_counts(hist).astype(np.float32)
    channels = render_channels(depth, ids, v, faces, renderer.rig, spec.channels, appearance=appearance,
                               rgb_shading=spec.rgb_shading, antialias=spec.antialias, behind=behind)
    points = surface_points(v, faces, spec.points, sample_key) if spec.points else None
    return ObjectData(voxels=vox, depth=depth8, entropy=ent, transform=transform, near=near, far=far,
                      channels=channels, points=points)
