"""Depth of every view by z-buffer rasterization: all views in one compiled pass.

The same images as casting one ray through each pixel centre (the ``open3d`` backend):
a pixel is covered by a triangle when its centre lies inside the triangle's projection
(edges included, both windings: nothing is culled), and its depth is where the pixel's
ray (:meth:`pipeline.geometry.rig.Rig.camera_rays`) meets the triangle's plane, computed in
float64; the nearest covering triangle wins. Pixels that no triangle covers are 0.

Conventions are the rig's: camera frame = ``(p - centre) @ rot`` (OpenGL: looks along
-Z, +Y up), pixel (row, col) centre at screen ``x = col + 0.5 - n/2``,
``y = n/2 - row - 0.5``; depth is z-depth in object units.
"""

from __future__ import annotations

import math

import numpy as np

from ..core.jit import lazy_njit


def _cut_alpha(t, w0, w1, w2, za, zb, zc, perspective, cuv, calpha, ctex, texels, meta):  # pragma: no cover
    """The alpha of triangle ``t`` at the point whose edge functions are ``w0..w2`` (corner
    camera depths ``za..zc``, > 0): perspective-correct weights, per-corner alpha × the texture's
    alpha (bilinear, repeat wrap)."""
    if perspective:
        w0, w1, w2 = w0 / za, w1 / zb, w2 / zc
    s = w0 + w1 + w2
    if s == 0.0:
        return 1.0
    b0, b1, b2 = w0 / s, w1 / s, w2 / s
    a = b0 * calpha[t, 0] + b1 * calpha[t, 1] + b2 * calpha[t, 2]
    k = ctex[t]
    if k < 0:
        return a
    u = b0 * cuv[t, 0] + b1 * cuv[t, 2] + b2 * cuv[t, 4]
    v = b0 * cuv[t, 1] + b1 * cuv[t, 3] + b2 * cuv[t, 5]
    off, th, tw = meta[k, 0], meta[k, 1], meta[k, 2]
    fx, fy = u * tw - 0.5, (1.0 - v) * th - 0.5
    x0, y0 = math.floor(fx), math.floor(fy)
    ax, ay = fx - x0, fy - y0
    xa, xb = int(x0) % tw, (int(x0) + 1) % tw
    ya, yb = int(y0) % th, (int(y0) + 1) % th
    t00, t01 = texels[off + (ya * tw + xa) * 4 + 3], texels[off + (ya * tw + xb) * 4 + 3]
    t10, t11 = texels[off + (yb * tw + xa) * 4 + 3], texels[off + (yb * tw + xb) * 4 + 3]
    return a * ((1 - ay) * ((1 - ax) * t00 + ax * t01) + ay * ((1 - ax) * t10 + ax * t11)) / 255.0


def _raster_loop(verts, faces, rot, centre, focal, pixel, perspective, n, out, ids, cut, cuv, calpha, ctex, texels,
                 meta):
    """Rasterize ``faces`` of ``verts`` (V, 3) into ``out`` (views, n, n) float32, preset to 0
    (left 0 where nothing is hit), from cameras ``rot`` (views, 3, 3) at ``centre`` (views, 3). ``focal``: pixels
    per unit of x/depth (perspective); ``pixel``: object units per pixel (orthographic).
    ``ids`` (views, n, n) int32 preset to -1 (or an empty array: not wanted) gets the index
    of the triangle each pixel shows. ``cut`` (F,) (or empty: none): each triangle's ``MASK``
    cutoff, < 0 for an opaque one; a fragment of a cut-out triangle whose alpha
    (:func:`_cut_alpha` from ``cuv`` (F, 6) corner UVs, ``calpha`` (F, 3) corner alphas,
    ``ctex`` (F,) texture, -1 none, ``texels`` RGBA bytes with ``meta`` rows offset, height,
    width) is below it is not drawn.

    Per row of a triangle the three edge functions and the depth key are linear in the
    column: ``w = base + slope * col``. The key is 1/depth (perspective: linear in screen
    space) or -depth (orthographic); larger is nearer, kept in a float64 buffer per view."""
    nv = verts.shape[0]
    cam = np.empty((nv, 3))        # camera-frame corners, one row per vertex (one cache line)
    scr = np.empty((nv, 2))        # screen position: col, row
    half = n / 2
    key = np.full((n, n), -np.inf)      # kept at -inf outside the region a view touched
    tri = np.full((n, n), -1, np.int32)
    want_ids = ids.shape[0] > 0
    has_cut = cut.shape[0] > 0
    for view in range(rot.shape[0]):
        tr0, tr1, tc0, tc1 = n, -1, n, -1     # the rows and columns this view's triangles touch
        for i in range(nv):
            dx, dy, dz = verts[i, 0] - centre[view, 0], verts[i, 1] - centre[view, 1], verts[i, 2] - centre[view, 2]
            x = dx * rot[view, 0, 0] + dy * rot[view, 1, 0] + dz * rot[view, 2, 0]
            y = dx * rot[view, 0, 1] + dy * rot[view, 1, 1] + dz * rot[view, 2, 1]
            z = dx * rot[view, 0, 2] + dy * rot[view, 1, 2] + dz * rot[view, 2, 2]
            cam[i, 0], cam[i, 1], cam[i, 2] = x, y, z
            if perspective:
                f_z = focal / -z
                scr[i, 0] = half + x * f_z - 0.5
                scr[i, 1] = half - y * f_z - 0.5
            else:
                scr[i, 0] = half + x / pixel - 0.5
                scr[i, 1] = half - y / pixel - 0.5
        for t in range(faces.shape[0]):
            a, b, c = faces[t, 0], faces[t, 1], faces[t, 2]
            x0, y0, x1, y1, x2, y2 = scr[a, 0], scr[a, 1], scr[b, 0], scr[b, 1], scr[c, 0], scr[c, 1]
            # the pixel centres inside the bounding box; most triangles of a dense mesh have none
            fc0, fc1 = math.ceil(min(x0, x1, x2)), math.floor(max(x0, x1, x2))
            fr0, fr1 = math.ceil(min(y0, y1, y2)), math.floor(max(y0, y1, y2))
            if fc0 > fc1 or fr0 > fr1 or fc1 < 0.0 or fr1 < 0.0 or fc0 > n - 1 or fr0 > n - 1:
                continue
            if cam[a, 2] >= 0.0 or cam[b, 2] >= 0.0 or cam[c, 2] >= 0.0:
                continue      # a corner behind the camera (the rig keeps the unit cube in front)
            area = (x1 - x0) * (y2 - y0) - (y1 - y0) * (x2 - x0)
            if area == 0.0:
                continue
            c0, c1 = max(int(fc0), 0), min(int(fc1), n - 1)
            r0, r1 = max(int(fr0), 0), min(int(fr1), n - 1)
            tr0, tr1, tc0, tc1 = min(tr0, r0), max(tr1, r1), min(tc0, c0), max(tc1, c1)
            # the triangle's plane in the camera frame: N . p = k
            ux, uy, uz = cam[b, 0] - cam[a, 0], cam[b, 1] - cam[a, 1], cam[b, 2] - cam[a, 2]
            vx, vy, vz = cam[c, 0] - cam[a, 0], cam[c, 1] - cam[a, 1], cam[c, 2] - cam[a, 2]
            nx, ny, nz = uy * vz - uz * vy, uz * vx - ux * vz, ux * vy - uy * vx
            k = nx * cam[a, 0] + ny * cam[a, 1] + nz * cam[a, 2]
            # key = kc * col + kr * row + k0
            if perspective:   # ray (px/f, py/f, -1) * t meets the plane at t = k / (N . d): key = 1/t
                if k == 0.0:
                    continue
                fk = 1.0 / (focal * k)
                kc, kr = nx * fk, -ny * fk
                k0 = (nx * (0.5 - half) + ny * (half - 0.5)) * fk - nz * focal * fk
            else:             # ray (px*s, py*s, 0) - t (0, 0, 1): t = (nx*ox + ny*oy - k) / nz; key = -t
                if nz == 0.0:
                    continue
                kc, kr = -nx * pixel / nz, ny * pixel / nz
                k0 = -(nx * (0.5 - half) * pixel + ny * (half - 0.5) * pixel - k) / nz
            sign = 1.0 if area > 0 else -1.0
            # edge functions w_e = sign * ((xb - xa) * (row - ya) - (yb - ya) * (col - xa)) = wc * col + wr
            a0, b0 = -sign * (y2 - y1), sign * (x2 - x1)
            a1, b1 = -sign * (y0 - y2), sign * (x0 - x2)
            a2, b2 = -sign * (y1 - y0), sign * (x1 - x0)
            e0, e1, e2 = -a0 * x1 - b0 * y1, -a1 * x2 - b1 * y2, -a2 * x0 - b2 * y0
            # rows from the top corner to the bottom one: the span of a row lies between the
            # long edge (top-bottom) and a short one (top-mid above the middle corner, mid-bottom
            # below it); widened by a rounding margin, then each candidate is tested exactly
            ya, yb, yc, xa, xb, xc = y0, y1, y2, x0, x1, x2
            if ya > yb:
                ya, yb, xa, xb = yb, ya, xb, xa
            if yb > yc:
                yb, yc, xb, xc = yc, yb, xc, xb
            if ya > yb:
                ya, yb, xa, xb = yb, ya, xb, xa
            s_long = (xc - xa) / (yc - ya)          # yc > ya: the area is not 0
            s_top = (xb - xa) / (yb - ya) if yb > ya else 0.0
            s_bot = (xc - xb) / (yc - yb) if yc > yb else 0.0
            for r in range(r0, r1 + 1):
                x_long = xa + (r - ya) * s_long
                if r < yb:
                    x_short = xa + (r - ya) * s_top if yb > ya else xb
                else:
                    x_short = xb + (r - yb) * s_bot if yc > yb else xc
                lo, hi = min(x_long, x_short), max(x_long, x_short)
                first = max(c0, int(math.ceil(lo - 1e-6)))
                last = min(c1, int(math.floor(hi + 1e-6)))
                if first > last:
                    continue
                w0r, w1r, w2r = b0 * r + e0, b1 * r + e1, b2 * r + e2
                # step along the row: each w and the key grow by a constant per column
                fc = float(first)
                w0, w1, w2, q = a0 * fc + w0r, a1 * fc + w1r, a2 * fc + w2r, kc * fc + kr * r + k0
                for col in range(first, last + 1):
                    if w0 >= 0.0 and w1 >= 0.0 and w2 >= 0.0 and q > key[r, col] and not (
                            has_cut and cut[t] >= 0.0 and _cut_alpha(t, w0, w1, w2, -cam[a, 2], -cam[b, 2], -cam[c, 2],
                                                                     perspective, cuv, calpha, ctex, texels,
                                                                     meta) < cut[t]):
                        key[r, col] = q
                        tri[r, col] = t
                    w0 += a0
                    w1 += a1
                    w2 += a2
                    q += kc
        img = out[view]       # zero outside the touched region (the caller's zeros)
        for r in range(tr0, tr1 + 1):
            for col in range(tc0, tc1 + 1):
                q = key[r, col]
                if q != -np.inf:
                    img[r, col] = 1.0 / q if perspective else -q
                    key[r, col] = -np.inf
                    if want_ids:
                        ids[view, r, col] = tri[r, col]
                    tri[r, col] = -1


_raster_kernel = lazy_njit(_raster_loop, helpers=(_cut_alpha,), error_model="numpy")   # every division is guarded


NO_CUTOUT = (np.zeros(0), np.zeros((0, 6)), np.zeros((0, 3)), np.zeros(0, np.int64), np.zeros(0, np.uint8),
             np.zeros((0, 3), np.int64))


def rasterize(vertices: np.ndarray, faces: np.ndarray, poses: np.ndarray, image_size: int,
              focal_px: float | None = None, pixel_size: float | None = None, return_ids: bool = False,
              cutout: tuple | None = None):
    """(views, n, n) float32 z-depth of the mesh from each camera-to-world pose (views, 4, 4);
    0 where nothing is hit. Give ``focal_px`` (perspective) or ``pixel_size`` (orthographic).
    With ``return_ids`` also (views, n, n) int32: the triangle each pixel shows, -1 for none.
    ``cutout``: the alpha test of ``MASK`` triangles
    (:meth:`pipeline.geometry.color.Appearance.cutout`), None for none."""
    if (focal_px is None) == (pixel_size is None):
        raise ValueError("give exactly one of focal_px (perspective) and pixel_size (orthographic)")
    out = np.zeros((len(poses), image_size, image_size), np.float32)
    ids = np.full(out.shape if return_ids else (0, 0, 0), -1, np.int32)
    _raster_kernel()(np.ascontiguousarray(vertices, np.float64), np.ascontiguousarray(faces, np.int64),
                     np.ascontiguousarray(poses[:, :3, :3], np.float64), np.ascontiguousarray(poses[:, :3, 3]),
                     float(focal_px or 0.0), float(pixel_size or 0.0), focal_px is not None, image_size, out, ids,
                     *(cutout or NO_CUTOUT))
    return (out, ids) if return_ids else out
