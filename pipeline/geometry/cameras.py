"""From a view's pixels back to 3D: the inverse of the rig's projection.

The conventions are the rig's (:mod:`pipeline.geometry.rig`): pixel (row, col) samples the
ray through ``u = col + 0.5``, ``v = row + 0.5``; the camera frame is OpenGL's (looks along
-Z, +Y up); ``pose`` is camera-to-world. A perspective pixel at z-depth ``z`` is the
camera-frame point ``((u - cx) z / fx, -(v - cy) z / fy, -z)``; an orthographic one
``((u - cx) / fx, -(v - cy) / fy, -z)``. The world is the unit cube's frame; the source
mesh's frame is ``(p - offset) / scale`` (:func:`pipeline.geometry.normalize.normalize`).
"""

from __future__ import annotations

import numpy as np


def backproject(depth: np.ndarray, fx: float, fy: float, cx: float, cy: float, pose: np.ndarray,
                projection: str = "perspective") -> tuple[np.ndarray, tuple[np.ndarray, np.ndarray]]:
    """(H, W) float z-depth (0 = background) -> ``(points (P, 3) in the world frame, (rows, cols))``
    of the P foreground pixels, in row-major order. ``pose``: (4, 4) camera-to-world."""
    d = np.asarray(depth, np.float64)
    rows, cols = np.nonzero(d > 0)
    z = d[rows, cols]
    x, y = (cols + 0.5 - cx) / fx, -(rows + 0.5 - cy) / fy
    if projection == "perspective":
        x, y = x * z, y * z
    elif projection != "orthographic":
        raise ValueError(f"projection must be 'perspective' or 'orthographic', not {projection!r}")
    cam = np.stack([x, y, -z], axis=1)
    pose = np.asarray(pose, np.float64).reshape(4, 4)
    return cam @ pose[:3, :3].T + pose[:3, 3], (rows, cols)


def to_source(points: np.ndarray, source_to_unit: np.ndarray) -> np.ndarray:
    """Unit-cube points (P, 3) -> the mesh file's frame: ``inverse(source_to_unit) @ (p, 1)``
    (``source_to_unit`` (4, 4): a scale, a turn and an offset)."""
    inv = np.linalg.inv(np.asarray(source_to_unit, np.float64))
    return np.asarray(points, np.float64) @ inv[:3, :3].T + inv[:3, 3]


def to_unit(points: np.ndarray, source_to_unit: np.ndarray) -> np.ndarray:
    """Points (P, 3) of the mesh file's frame -> the unit cube: ``source_to_unit @ (p, 1)``."""
    m = np.asarray(source_to_unit, np.float64)
    return np.asarray(points, np.float64) @ m[:3, :3].T + m[:3, 3]
