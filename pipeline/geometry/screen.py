"""Screen space for the area-averaged channels (:mod:`pipeline.geometry.antialias`): the views
as a :class:`Camera`, every vertex's screen point, and a triangle's screen barycentrics.

Pixel (row, col)'s centre is screen ``(col, row)``; a triangle's screen barycentrics are
linear there, and so is ``q``, ``1 / -z`` (perspective) or ``z`` (orthographic: larger is
nearer); the perspective-correct barycentric weights of a point are ``λ_i q_i / Σ λ_j q_j``.
A projected triangle is 16 coefficients (:func:`_coefficients`).
"""

from __future__ import annotations

from collections import namedtuple

import numpy as np

Camera = namedtuple("Camera", "rot centre fx fy cx cy perspective")
Camera.__doc__ = """The views: ``rot`` (N, 3, 3) camera-to-object rotations, ``centre`` (N, 3)
camera centres, the intrinsics ``fx, fy, cx, cy`` (pixels), ``perspective`` (else orthographic)."""
Points = namedtuple("Points", "x y q front")
Points.__doc__ = """One view's screen points of every vertex (V,): ``x, y`` (pixel (row, col)'s
centre is (col, row)), ``q`` (1 / -z; orthographic: z) and ``front`` (False: behind the camera)."""

def _screen_points(v, cam, view, pts):  # pragma: no cover - runs compiled
    """Every vertex's screen point in view ``view`` into ``pts`` (:class:`Points`)."""
    rot = cam.rot
    r00, r01, r02 = rot[view, 0, 0], rot[view, 0, 1], rot[view, 0, 2]
    r10, r11, r12 = rot[view, 1, 0], rot[view, 1, 1], rot[view, 1, 2]
    r20, r21, r22 = rot[view, 2, 0], rot[view, 2, 1], rot[view, 2, 2]
    ox, oy, oz = cam.centre[view, 0], cam.centre[view, 1], cam.centre[view, 2]
    for k in range(v.shape[0]):
        dx, dy, dz = v[k, 0] - ox, v[k, 1] - oy, v[k, 2] - oz
        x = dx * r00 + dy * r10 + dz * r20
        y = dx * r01 + dy * r11 + dz * r21
        z = dx * r02 + dy * r12 + dz * r22
        if z >= 0.0:
            pts.x[k], pts.y[k], pts.q[k], pts.front[k] = 0.0, 0.0, 0.0, False
        elif cam.perspective:
            q = 1.0 / -z
            pts.x[k], pts.y[k] = cam.cx + x * cam.fx * q - 0.5, cam.cy - y * cam.fy * q - 0.5
            pts.q[k], pts.front[k] = q, True
        else:
            pts.x[k], pts.y[k], pts.q[k], pts.front[k] = cam.cx + x * cam.fx - 0.5, cam.cy - y * cam.fy - 0.5, z, True


def _coefficients(sx0, sy0, sx1, sy1, sx2, sy2, q0, q1, q2, coef):  # pragma: no cover - runs compiled
    """A screen triangle (corners relative to a pixel centre, their ``q``) into ``coef`` (16,):
    ``λ_i = coef[3i] x + coef[3i+1] y + coef[3i+2]`` for i = 0, 1, 2, then ``q_0..q_2``, then its
    screen box (x min, x max, y min, y max). False when it has no area on screen."""
    area = (sx1 - sx0) * (sy2 - sy0) - (sy1 - sy0) * (sx2 - sx0)
    if area == 0.0:
        return False
    inv = 1.0 / area
    # λ_i: the edge function of the edge opposite corner i, over the area (1 at corner i)
    coef[0], coef[1], coef[2] = -(sy2 - sy1) * inv, (sx2 - sx1) * inv, ((sy2 - sy1) * sx1 - (sx2 - sx1) * sy1) * inv
    coef[3], coef[4], coef[5] = -(sy0 - sy2) * inv, (sx0 - sx2) * inv, ((sy0 - sy2) * sx2 - (sx0 - sx2) * sy2) * inv
    coef[6], coef[7], coef[8] = -(sy1 - sy0) * inv, (sx1 - sx0) * inv, ((sy1 - sy0) * sx0 - (sx1 - sx0) * sy0) * inv
    coef[9], coef[10], coef[11] = q0, q1, q2
    coef[12], coef[13] = min(sx0, sx1, sx2), max(sx0, sx1, sx2)
    coef[14], coef[15] = min(sy0, sy1, sy2), max(sy0, sy1, sy2)
    return True


def _project(f, t, pts, col, row, coef):  # pragma: no cover - runs compiled
    """Triangle ``t``'s screen barycentrics relative to pixel (row, col)'s centre into ``coef``
    (:func:`_coefficients`), from the view's screen points ``pts``. False when it cannot be
    drawn (a corner behind the camera, or no area on screen)."""
    a, b, c = f[t, 0], f[t, 1], f[t, 2]
    if not (pts.front[a] and pts.front[b] and pts.front[c]):
        return False
    return _coefficients(pts.x[a] - col, pts.y[a] - row, pts.x[b] - col, pts.y[b] - row, pts.x[c] - col,
                         pts.y[c] - row, pts.q[a], pts.q[b], pts.q[c], coef)


def _depth_at(coef, x, y, perspective):  # pragma: no cover - runs compiled
    """The z-depth of a projected triangle's plane at screen offset (x, y) (inf behind the camera)."""
    l0 = coef[0] * x + coef[1] * y + coef[2]
    l1 = coef[3] * x + coef[4] * y + coef[5]
    k = l0 * coef[9] + l1 * coef[10] + (1.0 - l0 - l1) * coef[11]
    if not perspective:
        return -k
    return 1.0 / k if k > 0.0 else np.inf


def _q_plane(coef):  # pragma: no cover - runs compiled
    """``(a, b, c)``: a projected triangle's ``q`` (:class:`Points`) at screen offset (x, y)
    is ``a x + b y + c`` (``q`` is affine in screen space)."""
    return (coef[0] * coef[9] + coef[3] * coef[10] + coef[6] * coef[11],
            coef[1] * coef[9] + coef[4] * coef[10] + coef[7] * coef[11],
            coef[2] * coef[9] + coef[5] * coef[10] + coef[8] * coef[11])


def _ray_steps(cam, view):  # pragma: no cover - runs compiled
    """The (unnormalized) ray of view ``view`` through pixel (row, col) + (y, x) is
    ``b + (col + x) dc + (row + y) dr``: returns ``(b, dc, dr)`` as nine scalars (orthographic:
    the view direction, and no steps)."""
    rot, fx, fy, cx, cy = cam.rot, cam.fx, cam.fy, cam.cx, cam.cy
    r00, r01, r02 = rot[view, 0, 0], rot[view, 0, 1], rot[view, 0, 2]
    r10, r11, r12 = rot[view, 1, 0], rot[view, 1, 1], rot[view, 1, 2]
    r20, r21, r22 = rot[view, 2, 0], rot[view, 2, 1], rot[view, 2, 2]
    if not cam.perspective:
        return -r02, -r12, -r22, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0
    return ((0.5 - cx) / fx * r00 - (0.5 - cy) / fy * r01 - r02, (0.5 - cx) / fx * r10 - (0.5 - cy) / fy * r11 - r12,
            (0.5 - cx) / fx * r20 - (0.5 - cy) / fy * r21 - r22, r00 / fx, r10 / fx, r20 / fx,
            -r01 / fy, -r11 / fy, -r21 / fy)


def _pixel_ray(steps, r, c):  # pragma: no cover - runs compiled
    """The ray of pixel (r, c)'s centre and its steps per column and row (:func:`_ray_steps`)."""
    return (steps[0] + c * steps[3] + r * steps[6], steps[1] + c * steps[4] + r * steps[7],
            steps[2] + c * steps[5] + r * steps[8], steps[3], steps[4], steps[5], steps[6], steps[7], steps[8])


def _weights(coef, x, y, perspective):  # pragma: no cover - runs compiled
    """The perspective-correct barycentric weights at screen offset (x, y) of a projected triangle."""
    l0 = coef[0] * x + coef[1] * y + coef[2]
    l1 = coef[3] * x + coef[4] * y + coef[5]
    l2 = 1.0 - l0 - l1
    if not perspective:
        return l0, l1, l2
    a0, a1, a2 = l0 * coef[9], l1 * coef[10], l2 * coef[11]
    s = a0 + a1 + a2
    if s == 0.0:
        return l0, l1, l2
    inv = 1.0 / s
    return a0 * inv, a1 * inv, a2 * inv
