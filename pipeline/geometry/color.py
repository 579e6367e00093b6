"""The ``rgb`` channel: the surface's base colour behind each pixel (docs/conventions.md "Colour").

A mesh's colour is an :class:`Appearance`: per-corner base colours (vertex colours, face
colours or a material's flat colour, times the material's colour factor), per-corner UVs
and, per triangle, the texture it samples (or none). The colour pipeline:

1. Textures and vertex colours are stored as 8-bit sRGB (as files hold them) and decoded to
   linear light with the sRGB transfer function (:func:`srgb_to_linear`) texel by texel,
   before any filtering; colour factors (glTF ``baseColorFactor``, MTL ``Kd``) are linear.
2. Each pixel's surface point is the ray through the pixel centre at the rendered depth; its
   barycentric coordinates in the triangle behind the pixel (in 3D: perspective-correct)
   interpolate the corner colours and the UVs.
3. The texture is sampled bilinearly at the UV, texel centres at ``((i + 0.5) / W, 1 - (j + 0.5) / H)``
   (v = 0 at the bottom row of the image, as trimesh gives every format's UVs), with the
   material's wrap modes (:data:`WRAPS`); base colour = corner colour × texel.
4. ``shading``: ``none`` leaves the base colour (the albedo, under even light);
   ``headlight`` multiplies it, in linear light, by the ``shaded`` channel's Lambertian term
   ``AMBIENT + (1 - AMBIENT) cos`` (:mod:`pipeline.geometry.channels`).
5. The result is encoded back to 8-bit sRGB (:func:`linear_to_srgb8`, rounded half up) as
   RGBA, alpha 255 where the ray hits the object and (0, 0, 0, 0) elsewhere.

A mesh with no colour at all (no vertex, face or material colour, no texture: every
ModelNet OFF) gets :data:`DEFAULT_COLOR` and is always lit by the headlight, whatever
``shading`` says: unlit, it would be a flat silhouette.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass, field

import numpy as np


SHADINGS = ("none", "headlight")
WRAPS = ("repeat", "clamp", "mirror")   # glTF's REPEAT (10497), CLAMP_TO_EDGE (33071), MIRRORED_REPEAT (33648)
GL_WRAPS = {10497: 0, 33071: 1, 33648: 2}
DEFAULT_COLOR = (0.8, 0.8, 0.8)         # linear RGB of a mesh without colour (sRGB 231)


def srgb_to_linear(c):
    """The sRGB transfer function's inverse (IEC 61966-2-1): values in [0, 1] -> linear [0, 1]."""
    c = np.asarray(c, np.float64)
    return np.where(c <= 0.04045, c / 12.92, ((c + 0.055) / 1.055) ** 2.4)


def linear_to_srgb8(x) -> np.ndarray:
    """Linear [0, 1] -> 8-bit sRGB, ``floor(255 * srgb(x) + 0.5)`` (clipped to [0, 1] first)."""
    x = np.clip(np.asarray(x, np.float64), 0.0, 1.0)
    s = np.where(x <= 0.0031308, 12.92 * x, 1.055 * x ** (1 / 2.4) - 0.055)
    return np.floor(255.0 * s + 0.5).astype(np.uint8)


SRGB8_TO_LINEAR = srgb_to_linear(np.arange(256) / 255.0).astype(np.float32)   # (256,) the decoding table
# the encoding without a power per pixel, exactly linear_to_srgb8: 8-bit value k from linear x >= _ENCODE_FROM[k]
# (the linear value of the sRGB level k - 1/2), found from the value at the start of x's bucket of _BUCKETS
_BUCKETS = 65536   # finer than any level's width: at most one step up
def _level_thresholds() -> np.ndarray:
    """(257,) ``t[k]``: the smallest float64 that :func:`linear_to_srgb8` takes to level k (k = 1..255;
    -inf, +inf at the ends), from the transfer function's inverse, nudged to the exact float."""
    t = srgb_to_linear((np.arange(1, 256) - 0.5) / 255.0)
    k = np.arange(1, 256)
    for _ in range(64):
        low = linear_to_srgb8(t) < k
        t = np.where(low, np.nextafter(t, np.inf), t)
        high = linear_to_srgb8(np.nextafter(t, -np.inf)) >= k
        t = np.where(high & ~low, np.nextafter(t, -np.inf), t)
        if not (low.any() or high.any()):
            break
    return np.concatenate([[-np.inf], t, [np.inf]])


_ENCODE_FROM = _level_thresholds()
_ENCODE_START = linear_to_srgb8(np.arange(_BUCKETS) / (_BUCKETS - 1.0) * (1 - 1e-12)).astype(np.int64)


@dataclass
class Appearance:
    """The base colour of a triangle mesh with F faces, as arrays.

    ``colors`` (C, 3) float32 linear RGB; ``color_index`` (F, 3) int32: each corner's row of
    ``colors`` (empty (0, 3): every pixel is ``colors[0]``). ``uvs`` (U, 2) float32 and
    ``uv_index`` (F, 3) int32 (empty: no UVs). ``face_texture`` (F,) int32: the texture of
    each face, -1 none (empty: none at all). ``textures``: (H, W, 3) uint8 sRGB images;
    ``wraps``: their ``(wrap_s, wrap_t)`` as indices of :data:`WRAPS`. ``colored``: whether
    the source had any colour (else :data:`DEFAULT_COLOR`, lit by the headlight).
    """

    colors: np.ndarray
    color_index: np.ndarray = field(default_factory=lambda: np.zeros((0, 3), np.int32))
    uvs: np.ndarray = field(default_factory=lambda: np.zeros((0, 2), np.float32))
    uv_index: np.ndarray = field(default_factory=lambda: np.zeros((0, 3), np.int32))
    face_texture: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int32))
    textures: tuple = ()
    wraps: tuple = ()
    colored: bool = True

    @classmethod
    def plain(cls) -> "Appearance":
        """A mesh without colour: :data:`DEFAULT_COLOR` everywhere."""
        return cls(colors=np.array([DEFAULT_COLOR], np.float32), colored=False)

    def packed_textures(self) -> tuple[np.ndarray, np.ndarray]:
        """``(texels, meta)``: every texture's sRGB bytes in one flat uint8 array, and (T, 5)
        int64 rows ``offset, height, width, wrap_s, wrap_t`` (the kernel's layout)."""
        meta = np.zeros((len(self.textures), 5), np.int64)
        offset = 0
        for i, (tex, wrap) in enumerate(zip(self.textures, self.wraps)):
            h, w = tex.shape[:2]
            meta[i] = offset, h, w, wrap[0], wrap[1]
            offset += h * w * 3
        texels = (np.concatenate([np.ascontiguousarray(t, np.uint8).reshape(-1) for t in self.textures])
                  if self.textures else np.zeros(0, np.uint8))
        return texels, meta


def render_rgb(depth: np.ndarray, ids: np.ndarray, vertices: np.ndarray, faces: np.ndarray,
               appearance: Appearance, rig, shading: str = "none", views=None) -> np.ndarray:
    """(N, H, W, 4) uint8 sRGB + alpha: the ``rgb`` channel of views ``views`` of ``rig``
    (default: all), from their z-depth (N, H, W) and the triangle behind each pixel (N, H, W)
    int32 (-1: none) of the normalized mesh ``vertices`` (V, 3), ``faces`` (F, 3); the colour
    pipeline of the module docstring."""
    from .channels import AMBIENT, face_normals

    if shading not in SHADINGS:
        raise ValueError(f"unknown rgb shading {shading!r}; choose one of {', '.join(SHADINGS)}")
    d = np.ascontiguousarray(depth, np.float32)
    n, h, w = d.shape
    poses = rig.poses() if views is None else rig.poses()[list(views)]
    fx, fy, cx, cy = rig.intrinsics()
    texels, meta = appearance.packed_textures()
    out = np.zeros((n, h, w, 4), np.uint8)
    lit = shading == "headlight" or not appearance.colored
    ids = np.ascontiguousarray(ids, np.int32)
    slot, bary = barycentric_rows(vertices, faces, ids)
    _rgb_kernel()(d, ids, slot, bary, face_normals(vertices, faces) if lit else np.zeros((0, 3)),
                  np.ascontiguousarray(poses[:, :3, :3]), np.ascontiguousarray(poses[:, :3, 3]),
                  float(fx), float(fy), float(cx), float(cy), rig.projection == "perspective",
                  np.ascontiguousarray(appearance.colors, np.float32),
                  np.ascontiguousarray(appearance.color_index, np.int32),
                  np.ascontiguousarray(appearance.uvs, np.float32), np.ascontiguousarray(appearance.uv_index, np.int32),
                  np.ascontiguousarray(appearance.face_texture, np.int32), texels, meta, SRGB8_TO_LINEAR,
                  _ENCODE_START, _ENCODE_FROM, lit, float(AMBIENT), out)
    return out


def barycentric_rows(vertices: np.ndarray, faces: np.ndarray, ids: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """For the triangles that ``ids`` shows: ``slot`` (F,) int32, each triangle's row (-1: not
    shown), and ``rows`` (S, 9) float64: the corner ``a`` and the two vectors ``m1``, ``m2``
    with ``w1 = m1 . (p - a)``, ``w2 = m2 . (p - a)`` the barycentric weights of corners b, c
    for a point p on the triangle's plane (the least-squares solution; 0 for a degenerate one)."""
    v, f = np.asarray(vertices, np.float64), np.asarray(faces, np.int64)
    shown = np.flatnonzero(np.bincount(ids[ids >= 0], minlength=len(f)))
    slot = np.full(len(f), -1, np.int32)
    slot[shown] = np.arange(len(shown), dtype=np.int32)
    a = v[f[shown, 0]]
    e0, e1 = v[f[shown, 1]] - a, v[f[shown, 2]] - a
    d00, d01, d11 = (e0 * e0).sum(1), (e0 * e1).sum(1), (e1 * e1).sum(1)
    den = d00 * d11 - d01 * d01
    inv = np.divide(1.0, den, out=np.zeros_like(den), where=den > 0)[:, None]
    rows = np.hstack([a, (d11[:, None] * e0 - d01[:, None] * e1) * inv, (d00[:, None] * e1 - d01[:, None] * e0) * inv])
    return slot, np.ascontiguousarray(rows)


def rgb_agreement(ours: np.ndarray, reference: np.ndarray, edge: int = 1) -> dict:
    """How two (N, H, W, 4) RGBA renders of the same views agree: ``mae`` (mean absolute
    difference, 8-bit units, over R, G, B) and ``within8`` (the fraction of pixels whose three
    differences are all <= 8) on the pixels ``edge`` pixels inside both silhouettes (alpha
    255; a multisampled edge pixel has less), and ``mask``: the fraction of pixels where both
    say object or both say background, of those the reference covers fully or not at all."""
    from scipy import ndimage

    a, b = np.asarray(ours), np.asarray(reference)
    both = (a[..., 3] == 255) & (b[..., 3] == 255)
    inner = np.stack([ndimage.binary_erosion(m, iterations=edge) if edge else m for m in both])
    diff = np.abs(a[..., :3].astype(np.int16) - b[..., :3].astype(np.int16))[inner]
    sure = (b[..., 3] == 0) | (b[..., 3] == 255)
    same = ((a[..., 3] > 0) == (b[..., 3] > 0))[sure]
    return {"mae": float(diff.mean()) if diff.size else 0.0,
            "within8": float((diff.max(axis=1) <= 8).mean()) if diff.size else 1.0,
            "mask": float(same.mean()), "pixels": int(inner.sum())}


def _wrap(i, size, mode):  # pragma: no cover - runs compiled
    """Texel index ``i`` (any integer) into [0, size) by wrap mode (0 repeat, 1 clamp, 2 mirror)."""
    if 0 <= i < size:        # most samples: no wrapping, no division
        return i
    if mode == 1:
        return min(max(i, 0), size - 1)
    if mode == 2:
        period = 2 * size
        k = i % period
        return k if k < size else period - 1 - k
    return i % size


def _encode(x, start, threshold):  # pragma: no cover - runs compiled
    """Linear [0, 1] -> 8-bit sRGB, rounded half up (:func:`linear_to_srgb8`): the level at the
    start of x's bucket, stepped up past every level threshold x reaches."""
    x = min(max(x, 0.0), 1.0)
    k = start[int(x * (start.shape[0] - 1))]
    if x >= threshold[k + 1]:
        k += 1
    return k


def _rgb_loop(d, ids, slot, bary, fn, rot, centre, fx, fy, cx, cy, perspective, colors, color_index, uvs,
              uv_index, face_texture, texels, meta, lut, start, threshold, lit, ambient,
              out):  # pragma: no cover - runs compiled
    n, h, w = d.shape
    per_corner, has_uv, has_tex = color_index.shape[0] > 0, uv_index.shape[0] > 0, face_texture.shape[0] > 0
    for v in range(n):
        # the view's camera in locals (the compiler cannot tell that the output does not alias it)
        r00, r01, r02, r10, r11, r12 = rot[v, 0, 0], rot[v, 0, 1], rot[v, 0, 2], rot[v, 1, 0], rot[v, 1, 1], rot[v, 1, 2]
        r20, r21, r22 = rot[v, 2, 0], rot[v, 2, 1], rot[v, 2, 2]
        ox, oy, oz = centre[v, 0], centre[v, 1], centre[v, 2]
        for r in range(h):
            for c in range(w):
                z = np.float64(d[v, r, c])
                t = ids[v, r, c]
                if not z > 0 or t < 0:
                    continue
                # the camera-frame point (x, y, -z) on the ray through the pixel centre, then the world's
                if perspective:
                    x, y = (c + 0.5 - cx) / fx * z, -(r + 0.5 - cy) / fy * z
                else:
                    x, y = (c + 0.5 - cx) / fx, -(r + 0.5 - cy) / fy
                px = r00 * x + r01 * y - r02 * z + ox
                py = r10 * x + r11 * y - r12 * z + oy
                pz = r20 * x + r21 * y - r22 * z + oz
                # barycentric coordinates of the point in its triangle (3D: perspective-correct)
                b = bary[slot[t]]
                qx, qy, qz = px - b[0], py - b[1], pz - b[2]
                w1 = min(max(b[3] * qx + b[4] * qy + b[5] * qz, 0.0), 1.0)
                w2 = min(max(b[6] * qx + b[7] * qy + b[8] * qz, 0.0), 1.0 - w1)
                w0 = 1.0 - w1 - w2
                if per_corner:
                    i0, i1, i2 = color_index[t, 0], color_index[t, 1], color_index[t, 2]
                    cr = w0 * colors[i0, 0] + w1 * colors[i1, 0] + w2 * colors[i2, 0]
                    cg = w0 * colors[i0, 1] + w1 * colors[i1, 1] + w2 * colors[i2, 1]
                    cb = w0 * colors[i0, 2] + w1 * colors[i1, 2] + w2 * colors[i2, 2]
                else:
                    cr, cg, cb = np.float64(colors[0, 0]), np.float64(colors[0, 1]), np.float64(colors[0, 2])
                k = face_texture[t] if has_tex else -1
                if k >= 0 and has_uv:
                    j0, j1, j2 = uv_index[t, 0], uv_index[t, 1], uv_index[t, 2]
                    u = w0 * uvs[j0, 0] + w1 * uvs[j1, 0] + w2 * uvs[j2, 0]
                    vv = w0 * uvs[j0, 1] + w1 * uvs[j1, 1] + w2 * uvs[j2, 1]
                    off, th, tw, ws, wt = meta[k, 0], meta[k, 1], meta[k, 2], meta[k, 3], meta[k, 4]
                    # texel space: column u*W - 0.5, row (1 - v)*H - 0.5 (row 0 = the image's top)
                    fxq, fyq = u * tw - 0.5, (1.0 - vv) * th - 0.5
                    x0, y0 = math.floor(fxq), math.floor(fyq)
                    ax, ay = fxq - x0, fyq - y0
                    xa, xb = _wrap(int(x0), tw, ws), _wrap(int(x0) + 1, tw, ws)
                    ya, yb = _wrap(int(y0), th, wt), _wrap(int(y0) + 1, th, wt)
                    p00, p01 = off + (ya * tw + xa) * 3, off + (ya * tw + xb) * 3
                    p10, p11 = off + (yb * tw + xa) * 3, off + (yb * tw + xb) * 3
                    tr = (1 - ay) * ((1 - ax) * lut[texels[p00]] + ax * lut[texels[p01]]) + \
                        ay * ((1 - ax) * lut[texels[p10]] + ax * lut[texels[p11]])
                    tg = (1 - ay) * ((1 - ax) * lut[texels[p00 + 1]] + ax * lut[texels[p01 + 1]]) + \
                        ay * ((1 - ax) * lut[texels[p10 + 1]] + ax * lut[texels[p11 + 1]])
                    tb = (1 - ay) * ((1 - ax) * lut[texels[p00 + 2]] + ax * lut[texels[p01 + 2]]) + \
                        ay * ((1 - ax) * lut[texels[p10 + 2]] + ax * lut[texels[p11 + 2]])
                    cr, cg, cb = cr * tr, cg * tg, cb * tb
                if lit:
                    # the shaded channel's term: the unit ray from the camera through the pixel centre
                    rx, ry, rz = px - ox, py - oy, pz - oz
                    if not perspective:
                        rx, ry, rz = -r02, -r12, -r22
                    cos = abs(fn[t, 0] * rx + fn[t, 1] * ry + fn[t, 2] * rz) / math.sqrt(rx * rx + ry * ry + rz * rz)
                    s = ambient + (1.0 - ambient) * min(cos, 1.0)
                    cr, cg, cb = cr * s, cg * s, cb * s
                out[v, r, c, 0] = _encode(cr, start, threshold)
                out[v, r, c, 1] = _encode(cg, start, threshold)
                out[v, r, c, 2] = _encode(cb, start, threshold)
                out[v, r, c, 3] = 255


@functools.cache
def _rgb_kernel():
    """The compiled :func:`_rgb_loop`, its helpers compiled first (numba calls them compiled)."""
    from numba import njit

    global _wrap, _encode
    _wrap, _encode = (njit(cache=True, nogil=True, inline="always")(f) for f in (_wrap, _encode))
    return njit(cache=True, nogil=True, error_model="numpy")(_rgb_loop)
