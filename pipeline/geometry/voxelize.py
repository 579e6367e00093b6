"""Exact surface voxelization of a normalized mesh, with padding.

Grid convention: ``grid[i, j, k]`` with i along x, j along y, k along z. Voxel
``i`` of an ``n``-voxel axis covers ``[-0.5 + i/n, -0.5 + (i+1)/n]``; the grid
spans the unit cube. A voxel is occupied when the triangle surface meets the
closed voxel box (the triangle/box overlap test of Akenine-Möller, the test
behind Open3D's ``VoxelGrid.create_from_triangle_mesh_within_bounds``), with a
tolerance of ``1e-6`` voxel so a face lying exactly on a voxel boundary marks
both neighbours (symmetric, never lost to rounding). Every triangle is tested
against every voxel its bounding box touches, so thin parts and long thin
triangles never vanish; degenerate triangles voxelize as the segment or point
they are.
"""

from __future__ import annotations

import numpy as np

from ..core.jit import lazy_njit

GRID = 50
PAD = 3
_EPS = 1e-6
_CHUNK = 1 << 20  # (triangle, voxel) candidate pairs tested per batch


def padded_size(grid: int = GRID, pad: int = PAD) -> int:
    """Voxels per side of a padded grid: ``grid + 2 * pad`` (56 by default)."""
    return grid + 2 * pad


def voxelize(vertices: np.ndarray, faces: np.ndarray, grid: int = GRID, pad: int = PAD,
             fill: bool = False, method: str = "numba") -> np.ndarray:
    """Voxelize a mesh normalized to [-0.5, 0.5]^3.

    Returns a bool array of shape ``(grid + 2*pad,)*3`` (56^3 by default):
    surface occupancy, or the solid (holes filled) with ``fill=True``, with
    ``pad`` empty voxels on every side. Geometry outside the cube is clipped.
    ``method``: ``"numba"`` (compiled loop, the default) or ``"numpy"`` (the
    vectorized reference); both give identical grids.
    """
    occ = surface_voxels(vertices, faces, grid, method=method)
    if fill:
        from scipy import ndimage

        occ = ndimage.binary_fill_holes(occ)
    return np.pad(occ, pad)


def surface_voxels(vertices: np.ndarray, faces: np.ndarray, grid: int = GRID, method: str = "numba") -> np.ndarray:
    """(grid, grid, grid) bool surface occupancy over the unit cube."""
    tri = (np.asarray(vertices, dtype=np.float64)[faces] + 0.5) * grid  # voxel units, (F, 3, 3)
    if method == "numba":
        occ = np.zeros((grid, grid, grid), dtype=np.bool_)
        _numba_kernel()(np.ascontiguousarray(tri), grid, _EPS, occ)
        return occ
    if method != "numpy":
        raise ValueError(f"unknown voxelization method {method!r}; choose 'numba' or 'numpy'")
    lo = np.floor(tri.min(axis=1) - _EPS).astype(np.int64)
    hi = np.floor(tri.max(axis=1) + _EPS).astype(np.int64)
    np.clip(lo, 0, grid - 1, out=lo)
    np.clip(hi, 0, grid - 1, out=hi)
    inside = np.all(tri.max(axis=1) >= -_EPS, axis=1) & np.all(tri.min(axis=1) <= grid + _EPS, axis=1)
    tri, lo, hi = tri[inside], lo[inside], hi[inside]
    dims = hi - lo + 1
    counts = dims.prod(axis=1)
    occ = np.zeros(grid ** 3, dtype=bool)
    # Process triangles in batches holding about _CHUNK candidate voxels.
    ends = np.cumsum(counts)
    start = 0
    while start < len(tri):
        base = ends[start - 1] if start else 0
        stop = max(start + 1, int(np.searchsorted(ends, base + _CHUNK, side="right")))
        sl = slice(start, stop)
        _mark(occ, tri[sl], lo[sl], dims[sl], counts[sl], grid)
        start = stop
    return occ.reshape(grid, grid, grid)


def _mark(occ, tri, lo, dims, counts, grid):
    total = int(counts.sum())
    t_idx = np.repeat(np.arange(len(tri)), counts)
    local = np.arange(total) - np.repeat(np.cumsum(counts) - counts, counts)
    nx, ny = dims[t_idx, 0], dims[t_idx, 1]
    ix = lo[t_idx, 0] + local % nx
    rest = local // nx
    iy = lo[t_idx, 1] + rest % ny
    iz = lo[t_idx, 2] + rest // ny
    centre = np.stack([ix, iy, iz], axis=1) + 0.5
    hit = triangle_box_overlap(tri[t_idx] - centre[:, None, :], 0.5 + _EPS)
    flat = (ix * grid + iy) * grid + iz
    occ[flat[hit]] = True


def triangle_box_overlap(tri: np.ndarray, half: float) -> np.ndarray:
    """Separating-axis test of triangles against the box ``[-half, half]^3``.

    ``tri`` is (N, 3, 3): N triangles, 3 corners, xyz, relative to the box
    centre. Returns (N,) bool, True where triangle and closed box meet.
    """
    v0, v1, v2 = tri[:, 0], tri[:, 1], tri[:, 2]
    ok = np.ones(len(tri), dtype=bool)
    # 3 box face normals
    ok &= (tri.min(axis=1) <= half).all(axis=1) & (tri.max(axis=1) >= -half).all(axis=1)
    edges = (v1 - v0, v2 - v1, v0 - v2)
    # triangle normal
    n = np.cross(edges[0], edges[1])
    d = n[:, 0] * v0[:, 0] + n[:, 1] * v0[:, 1] + n[:, 2] * v0[:, 2]
    ok &= np.abs(d) <= half * (np.abs(n[:, 0]) + np.abs(n[:, 1]) + np.abs(n[:, 2])) + 1e-12
    # 9 axes: box edge (unit axis a) x triangle edge e
    for e in edges:
        for a in range(3):
            b, c = (a + 1) % 3, (a + 2) % 3
            # axis = unit_a x e = (0, -e_c, e_b) permuted: components on b and c
            ab, ac = -e[:, c], e[:, b]
            p0 = ab * v0[:, b] + ac * v0[:, c]
            p1 = ab * v1[:, b] + ac * v1[:, c]
            p2 = ab * v2[:, b] + ac * v2[:, c]
            r = half * (np.abs(ab) + np.abs(ac))
            ok &= (np.minimum(np.minimum(p0, p1), p2) <= r + 1e-12) & (np.maximum(np.maximum(p0, p1), p2) >= -r - 1e-12)
    return ok


def _numba_kernel():
    """The compiled per-triangle loop; the same arithmetic, in the same order, as the numpy path."""
    global _sat, _axis_ok
    _axis_ok = _axis_kernel()  # _sat calls _axis_ok and the loop calls _sat: compiled first
    _sat = _sat_kernel()
    return _surface_kernel()


def _surface_loop(tri, grid, eps, occ):  # pragma: no cover - runs compiled
    half = 0.5 + eps
    lo = np.empty(3, np.int64)
    hi = np.empty(3, np.int64)
    for t in range(tri.shape[0]):
        skip = False
        for a in range(3):
            mn = min(tri[t, 0, a], tri[t, 1, a], tri[t, 2, a])
            mx = max(tri[t, 0, a], tri[t, 1, a], tri[t, 2, a])
            if mx < -eps or mn > grid + eps:
                skip = True
            lo[a] = min(max(np.int64(np.floor(mn - eps)), 0), grid - 1)
            hi[a] = min(max(np.int64(np.floor(mx + eps)), 0), grid - 1)
        if skip:
            continue
        ax, ay, az = tri[t, 0, 0], tri[t, 0, 1], tri[t, 0, 2]
        bx, by, bz = tri[t, 1, 0], tri[t, 1, 1], tri[t, 1, 2]
        cx, cy, cz = tri[t, 2, 0], tri[t, 2, 1], tri[t, 2, 2]
        for ix in range(lo[0], hi[0] + 1):
            c0 = ix + 0.5
            for iy in range(lo[1], hi[1] + 1):
                c1 = iy + 0.5
                for iz in range(lo[2], hi[2] + 1):
                    if occ[ix, iy, iz]:
                        continue
                    c2 = iz + 0.5
                    # the corners relative to the voxel centre, as scalars: no array per voxel
                    if _sat(ax - c0, ay - c1, az - c2, bx - c0, by - c1, bz - c2, cx - c0, cy - c1, cz - c2, half):
                        occ[ix, iy, iz] = True


def _sat_py(x0, y0, z0, x1, y1, z1, x2, y2, z2, half):  # pragma: no cover - runs compiled
    """:func:`triangle_box_overlap` of one triangle (corners ``(x_k, y_k, z_k)`` relative to
    the box centre), in scalars."""
    if min(x0, x1, x2) > half or max(x0, x1, x2) < -half:
        return False
    if min(y0, y1, y2) > half or max(y0, y1, y2) < -half:
        return False
    if min(z0, z1, z2) > half or max(z0, z1, z2) < -half:
        return False
    ex0, ey0, ez0 = x1 - x0, y1 - y0, z1 - z0
    ex1, ey1, ez1 = x2 - x1, y2 - y1, z2 - z1
    ex2, ey2, ez2 = x0 - x2, y0 - y2, z0 - z2
    n0 = ey0 * ez1 - ez0 * ey1
    n1 = ez0 * ex1 - ex0 * ez1
    n2 = ex0 * ey1 - ey0 * ex1
    d = n0 * x0 + n1 * y0 + n2 * z0
    if not abs(d) <= half * (abs(n0) + abs(n1) + abs(n2)) + 1e-12:
        return False
    for ex, ey, ez in ((ex0, ey0, ez0), (ex1, ey1, ez1), (ex2, ey2, ez2)):
        # unit axis a x edge e, for a = x, y, z: its components on (b, c) = (a+1, a+2) mod 3
        if not (_axis_ok(-ez, ey, y0, z0, y1, z1, y2, z2, half)
                and _axis_ok(-ex, ez, z0, x0, z1, x1, z2, x2, half)
                and _axis_ok(-ey, ex, x0, y0, x1, y1, x2, y2, half)):
            return False
    return True


def _axis_ok_py(ab, ac, b0, c0, b1, c1, b2, c2, half):  # pragma: no cover - runs compiled
    """Whether the axis with components ``(ab, ac)`` on the box axes b and c fails to
    separate the triangle (corner k at ``(b_k, c_k)`` on those axes) from the box."""
    p0 = ab * b0 + ac * c0
    p1 = ab * b1 + ac * c1
    p2 = ab * b2 + ac * c2
    r = half * (abs(ab) + abs(ac))
    return min(min(p0, p1), p2) <= r + 1e-12 and max(max(p0, p1), p2) >= -r - 1e-12


def _sat(*args):  # replaced by its compiled version on first use
    return _sat_py(*args)


def _axis_ok(*args):  # replaced by its compiled version on first use
    return _axis_ok_py(*args)


_axis_kernel = lazy_njit(_axis_ok_py)
_sat_kernel = lazy_njit(_sat_py)
_surface_kernel = lazy_njit(_surface_loop)
