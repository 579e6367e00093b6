"""Point clouds in place of meshes: normalization, voxels and z-buffered splat depth views.

For scenes seen by a depth camera (paper sec. 4.6): an object candidate is a set of
points, not a mesh. Its voxel grid marks every voxel holding a point; its depth
views project the points with the rig's own camera (the projection the
classifier was trained on; ``views.projection: orthographic`` gives the paper's
orthographic projection) into a z-buffer, each point splatted as a square of
``splat`` pixels so that sparse points still form a surface.
"""

from __future__ import annotations

import numpy as np

from ..core.jit import lazy_njit
from .rig import Rig
from .voxelize import GRID, PAD


def normalize_points(points: np.ndarray, mode: str = "cube") -> tuple[np.ndarray, np.ndarray]:
    """:func:`pipeline.geometry.normalize.normalize` of a point set (every point counts); ``(points, transform 4x4)``."""
    from .normalize import normalize

    p = np.asarray(points, np.float64)
    try:
        return normalize(p, np.arange(len(p))[:, None], mode)
    except ValueError as e:
        raise ValueError(str(e).replace("mesh", "point cloud")) from None


def voxelize_points(points: np.ndarray, grid: int = GRID, pad: int = PAD) -> np.ndarray:
    """Points in [-0.5, 0.5]^3 -> (grid + 2 pad)^3 bool occupancy (``grid[i, j, k]`` = x, y, z)."""
    idx = np.clip(np.floor((np.asarray(points) + 0.5) * grid).astype(np.int64), 0, grid - 1)
    occ = np.zeros((grid, grid, grid), bool)
    occ[idx[:, 0], idx[:, 1], idx[:, 2]] = True
    return np.pad(occ, pad)


def default_splat(points: np.ndarray, rig: Rig) -> int:
    """Splat size in pixels from the point density: about the mean spacing of the points
    on the image at the rig's distance (at least 1)."""
    from scipy.spatial import cKDTree

    p = np.asarray(points)
    if len(p) < 2:
        return 1
    sample = p[np.random.default_rng(0).choice(len(p), size=min(len(p), 2000), replace=False)]
    d, _ = cKDTree(p).query(sample, k=2)
    spacing = float(np.median(d[:, 1]))
    px_per_unit = rig.focal_px() / rig.distance if rig.projection == "perspective" else \
        rig.image_size / 2 / rig.ortho_half_extent
    return int(np.clip(np.ceil(3.0 * spacing * px_per_unit), 1, 9))


def render_points(points: np.ndarray, rig: Rig, views=None, splat: int | None = None) -> np.ndarray:
    """Z-buffered splat depth of normalized points: (n_selected_views, H, W) float32, 0 = empty."""
    p = np.asarray(points, np.float64)
    poses = rig.poses() if views is None else rig.poses()[list(views)]
    splat = default_splat(p, rig) if splat is None else splat
    n = rig.image_size
    out = np.zeros((len(poses), n, n), np.float32)
    for i, pose in enumerate(poses):
        cam = (p - pose[:3, 3]) @ pose[:3, :3]
        z = -cam[:, 2]
        if rig.projection == "perspective":
            f = rig.focal_px()
            col = n / 2 + f * cam[:, 0] / z - 0.5
            row = n / 2 - f * cam[:, 1] / z - 0.5
        else:
            s = (n / 2) / rig.ortho_half_extent
            col = n / 2 + s * cam[:, 0] - 0.5
            row = n / 2 - s * cam[:, 1] - 0.5
        _splat_kernel()(np.rint(row).astype(np.int64), np.rint(col).astype(np.int64), z.astype(np.float32),
                        splat, out[i])
    return out


def _splat_loop(rows, cols, z, size, img):  # pragma: no cover - runs compiled
    h, w = img.shape
    lo = -((size - 1) // 2)
    hi = size // 2
    for k in range(rows.shape[0]):
        if not z[k] > 0:
            continue
        for dr in range(lo, hi + 1):
            r = rows[k] + dr
            if r < 0 or r >= h:
                continue
            for dc in range(lo, hi + 1):
                c = cols[k] + dc
                if c < 0 or c >= w:
                    continue
                if img[r, c] == 0 or z[k] < img[r, c]:
                    img[r, c] = z[k]


_splat_kernel = lazy_njit(_splat_loop)
