"""The headlight that the ``shaded`` and ``rgb`` channels share: one definition.

A light at the camera (the MVCNN kind) over a Lambertian surface with flat (per-triangle)
normals: the shade of a surface point seen along the unit ray ``d`` from the camera is
``AMBIENT + (1 - AMBIENT) * |n . d|`` (:func:`headlight`), in [AMBIENT, 1]; both sides of a
triangle are lit alike (nothing is culled).
"""

from __future__ import annotations

import numpy as np

AMBIENT = 0.2


def face_normals(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """(F, 3) float64 unit normals of the triangles by their winding (0 for a degenerate one)."""
    v = np.asarray(vertices, np.float64)
    f = np.asarray(faces, np.int64)
    n = np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]])
    length = np.linalg.norm(n, axis=1, keepdims=True)
    return np.divide(n, length, out=np.zeros_like(n), where=length > 0)


def headlight(cos):
    """The shade of a surface whose normal makes ``|cos|`` with the ray from the camera:
    ``AMBIENT + (1 - AMBIENT) * min(|cos|, 1)`` (scalars or arrays; compiled kernels inline it)."""
    return AMBIENT + (1.0 - AMBIENT) * min(abs(cos), 1.0)
