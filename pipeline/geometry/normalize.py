"""Normalization into the unit cube [-0.5, 0.5]^3.

Two modes (``frame.normalize`` in params.yaml):

* ``cube`` (the paper, default): the axis-aligned bounding box is centred on the
  origin and its largest extent scaled to 1. A turn about +Z that is not a multiple
  of 90 degrees changes the box, so the turned object comes out smaller.
* ``yaw``: invariant to turns about +Z. The footprint (the x, y of the vertices) is
  centred on its smallest enclosing circle, z on the middle of the height, and the
  scale makes the larger of the height and that circle's diameter 1. Normalizing a
  turned mesh gives exactly the normalized mesh turned about the origin. The object
  fills less of the cube (a square footprint's diagonal is 1).
"""

from __future__ import annotations

import numpy as np

from .meshio import used_vertices

MODES = ("cube", "yaw")


def normalize(vertices: np.ndarray, faces: np.ndarray, mode: str = "cube") -> tuple[np.ndarray, np.ndarray]:
    """Centre and scale a mesh into the unit cube (see the module docstring for ``mode``).

    Only the vertices that ``faces`` use count (unused vertices must not shift or
    shrink the object). Returns ``(normalized (V,3) float64, transform (4,4))`` with
    ``normalized = (transform @ [v, 1])[:3]`` = ``scale * (v - centre)``.
    Unused vertices are transformed too, and may fall outside the cube.
    """
    v = np.asarray(vertices, dtype=np.float64)
    used = v[used_vertices(faces, len(v))]
    lo, hi = used.min(0), used.max(0)
    if mode == "cube":
        centre = (lo + hi) / 2
        extent = (hi - lo).max()
    elif mode == "yaw":
        cx, cy, radius = enclosing_circle(used[:, :2])
        centre = np.array([cx, cy, (lo[2] + hi[2]) / 2])
        extent = max(hi[2] - lo[2], 2 * radius)
    else:
        raise ValueError(f"unknown normalization {mode!r}; choose one of {', '.join(MODES)}")
    if not extent > 0:
        raise ValueError("zero-extent mesh cannot be normalized")
    scale = 1.0 / extent
    t = np.eye(4)
    t[:3, :3] *= scale
    t[:3, 3] = -scale * centre
    return (v - centre) * scale, t


def enclosing_circle(points: np.ndarray) -> tuple[float, float, float]:
    """Smallest circle holding every (N, 2) point: ``(cx, cy, radius)``.

    Welzl's algorithm (iterative, expected linear time) on the convex hull's
    vertices, in a fixed shuffled order, so the result is deterministic.
    """
    p = np.unique(np.asarray(points, np.float64), axis=0)
    if len(p) >= 3:
        from scipy.spatial import ConvexHull, QhullError

        try:
            p = p[ConvexHull(p).vertices]
        except QhullError:   # collinear: the circle is the segment's
            pass
    p = p[np.random.default_rng(0).permutation(len(p))]
    c, r = p[0], 0.0
    eps = 1e-12
    for i in range(1, len(p)):
        if np.linalg.norm(p[i] - c) <= r * (1 + 1e-12) + eps:
            continue
        c, r = p[i], 0.0
        for j in range(i):
            if np.linalg.norm(p[j] - c) <= r * (1 + 1e-12) + eps:
                continue
            c = (p[i] + p[j]) / 2
            r = np.linalg.norm(p[i] - c)
            for m in range(j):
                if np.linalg.norm(p[m] - c) <= r * (1 + 1e-12) + eps:
                    continue
                c, r = _circumcircle(p[i], p[j], p[m])
    return float(c[0]), float(c[1]), float(r)


def _circumcircle(a, b, c) -> tuple[np.ndarray, float]:
    d = 2 * (a[0] * (b[1] - c[1]) + b[0] * (c[1] - a[1]) + c[0] * (a[1] - b[1]))
    if abs(d) < 1e-18:   # collinear: the circle on the farthest pair
        pairs = [(a, b), (a, c), (b, c)]
        u, w = max(pairs, key=lambda q: np.linalg.norm(q[0] - q[1]))
        return (u + w) / 2, float(np.linalg.norm(u - w) / 2)
    sa, sb, sc = a @ a, b @ b, c @ c
    ux = (sa * (b[1] - c[1]) + sb * (c[1] - a[1]) + sc * (a[1] - b[1])) / d
    uy = (sa * (c[0] - b[0]) + sb * (a[0] - c[0]) + sc * (b[0] - a[0])) / d
    centre = np.array([ux, uy])
    return centre, float(max(np.linalg.norm(a - centre), np.linalg.norm(b - centre), np.linalg.norm(c - centre)))
