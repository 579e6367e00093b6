"""Textures as the colour kernels read them: mip pyramids in linear light, and their lookups.

A texture is stored as files hold it, (H, W, 4) uint8: sRGB colour, linear alpha. For the
area-averaged channels (``render.antialias``) it becomes a **mip pyramid in linear light**,
built once per texture and load: level 0 the texels decoded with the sRGB transfer function,
each next level the 2×2 box average of the one before (an odd row or column first repeated
by the texture's wrap mode), down to 1×1; stored as uint16 (``round(65535 * linear)``: 1.5e-5,
finer than the darkest sRGB step, 3.0e-4).

A lookup at texture coordinates ``(u, v)`` (v = 0 at the image's bottom row, texel centres at
``((i + 0.5) / W, 1 - (j + 0.5) / H)``) with a pixel's footprint — the UV derivatives along
the pixel's column and row, ``J = (du/dx, dv/dx), (du/dy, dv/dy)``, in texels of level 0 —
is a **grid of probes over the footprint** (:func:`filtered`): the parallelogram the pixel's
square maps to (its sides the two UV steps), the longer side split into ``P`` and the
shorter into ``Q`` equal parts,
one bilinear probe at the centre of each, all in one level ``L``: the finest level at which
``P = ceil(longer / 2^L) <= MAX_ANISO`` and ``Q = ceil(shorter / 2^L) <= MAX_MINOR`` (probes
about one texel of that level apart, so that their average is close to the footprint's box
average, as a supersampled render has it; OpenGL's trilinear choice, ``log2`` of the
footprint per probe, is twice as wide and more). Magnified (footprint under a texel) it is
the bilinear sample of level 0.
"""

from __future__ import annotations

import math

import numpy as np

from ..core.jit import lazy_njit
from .srgb import srgb_to_linear

MAX_ANISO = 32      # probes along the footprint's longer side, at most
MAX_MINOR = 8       # probes along its shorter side, at most
LINEAR16 = np.round(srgb_to_linear(np.arange(256) / 255.0) * 65535.0).astype(np.uint16)   # 8-bit sRGB -> uint16 linear


def level_sizes(h: int, w: int) -> list[tuple[int, int]]:
    """The (height, width) of every level of an h × w pyramid: halved (rounded up) down to 1 × 1."""
    sizes = [(h, w)]
    while h > 1 or w > 1:
        h, w = (h + 1) // 2 if h > 1 else 1, (w + 1) // 2 if w > 1 else 1
        sizes.append((h, w))
    return sizes


def mip_pyramid(texture: np.ndarray, wrap: tuple = (0, 0)) -> list[np.ndarray]:
    """The levels of an (H, W, 4) uint8 texture (sRGB colour, linear alpha), as (h, w, 4)
    uint16 linear light, from H × W down to 1 × 1 (:func:`level_sizes`); ``wrap``
    ``(wrap_s, wrap_t)`` (:data:`pipeline.geometry.color.WRAPS` indices) says how an odd row or
    column is padded: repeat takes the first, clamp and mirror the last."""
    t = np.ascontiguousarray(texture, np.uint8)
    sizes = level_sizes(*t.shape[:2])
    flat = np.empty(sum(a * b for a, b in sizes) * 4, np.uint16)
    _pyramid_kernel()(t, LINEAR16, int(wrap[0]), int(wrap[1]), flat)
    out, off = [], 0
    for a, b in sizes:
        out.append(flat[off:off + a * b * 4].reshape(a, b, 4))
        off += a * b * 4
    return out


def _pyramid_loop(t, lut, ws, wt, out):  # pragma: no cover - runs compiled
    """Every level into ``out`` (flat, level after level): level 0 decoded, each next the 2×2
    box average of the one before (in float, rounded once per level), an odd side padded.
    Level 0 is written from the table directly and level 1 averaged from it (its decoded
    values are whole numbers, exact in float32), so no float copy of level 0 is made."""
    h, w = t.shape[0], t.shape[1]
    for r in range(h):
        for c in range(w):
            o = (r * w + c) * 4
            for k in range(3):
                out[o + k] = lut[t[r, c, k]]
            out[o + 3] = np.uint16(t[r, c, 3] * 257)
    off = h * w * 4
    if h == 1 and w == 1:
        return
    cur = _halve(out[:off].reshape(h, w, 4), h, w, ws, wt)
    h, w = cur.shape[0], cur.shape[1]
    while True:
        for r in range(h):
            for c in range(w):
                for k in range(4):
                    out[off + (r * w + c) * 4 + k] = np.uint16(min(max(cur[r, c, k] + 0.5, 0.0), 65535.0))
        off += h * w * 4
        if h == 1 and w == 1:
            break
        cur = _halve(cur, h, w, ws, wt)
        h, w = cur.shape[0], cur.shape[1]


def _halve(cur, h, w, ws, wt):  # pragma: no cover - runs compiled
    """The next level of an (h, w, 4) level: (ceil(h/2), ceil(w/2), 4) float32 2×2 box
    averages, an odd row or column padded by the wrap modes (repeat: the first, else the last)."""
    nh, nw = (h + 1) // 2 if h > 1 else 1, (w + 1) // 2 if w > 1 else 1
    nxt = np.empty((nh, nw, 4), np.float32)
    for r in range(nh):
        r0 = 2 * r if h > 1 else 0
        r1 = r0 + 1 if h > 1 else 0
        if r1 >= h:
            r1 = 0 if wt == 0 else h - 1
        for c in range(nw):
            c0 = 2 * c if w > 1 else 0
            c1 = c0 + 1 if w > 1 else 0
            if c1 >= w:
                c1 = 0 if ws == 0 else w - 1
            for k in range(4):
                nxt[r, c, k] = 0.25 * (np.float32(cur[r0, c0, k]) + np.float32(cur[r0, c1, k]) +
                                       np.float32(cur[r1, c0, k]) + np.float32(cur[r1, c1, k]))
    return nxt


_pyramid_kernel = lazy_njit(_pyramid_loop, helpers=(_halve,))


def pack_pyramids(textures, wraps) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(texels, levels, meta)`` for the kernels: every level of every texture's pyramid in one
    flat uint16 array; ``levels`` (L, 3) int64 rows ``offset, height, width``; ``meta`` (T, 4)
    int64 rows ``first level row, number of levels, wrap_s, wrap_t``."""
    flat, rows, meta, offset = [], [], np.zeros((len(textures), 4), np.int64), 0
    for k, (tex, wrap) in enumerate(zip(textures, wraps)):
        pyramid = mip_pyramid(tex, wrap)
        meta[k] = len(rows), len(pyramid), wrap[0], wrap[1]
        for lv in pyramid:
            rows.append((offset, lv.shape[0], lv.shape[1]))
            flat.append(lv.reshape(-1))
            offset += lv.size
    texels = np.concatenate(flat) if flat else np.zeros(0, np.uint16)
    return texels, np.asarray(rows, np.int64).reshape(-1, 3), meta


def wrap_index(i, size, mode):  # pragma: no cover - runs compiled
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


def corners(off, th, tw, ws, wt, u, v):  # pragma: no cover - runs compiled
    """The four texels a bilinear lookup at ``(u, v)`` reads from a ``th × tw`` RGBA image
    stored row-major from flat index ``off`` (texel space: column ``u * tw - 0.5``, row
    ``(1 - v) * th - 0.5``, row 0 the image's top; wrap modes ``ws``, ``wt``): ``(p00, p01,
    p10, p11, ax, ay)``, the flat index of each texel's first channel (row offset first) and
    the lookup's fractions along the row and the column."""
    fx, fy = u * tw - 0.5, (1.0 - v) * th - 0.5
    x0, y0 = math.floor(fx), math.floor(fy)
    xa, xb = wrap_index(int(x0), tw, ws), wrap_index(int(x0) + 1, tw, ws)
    ya, yb = wrap_index(int(y0), th, wt), wrap_index(int(y0) + 1, th, wt)
    return (off + (ya * tw + xa) * 4, off + (ya * tw + xb) * 4, off + (yb * tw + xa) * 4, off + (yb * tw + xb) * 4,
            fx - x0, fy - y0)


def bilinear(texels, levels, row, ws, wt, u, v):  # pragma: no cover - runs compiled
    """Linear RGBA (each in [0, 1]) of pyramid level ``levels[row]`` at ``(u, v)``, bilinear."""
    off, th, tw = levels[row, 0], levels[row, 1], levels[row, 2]
    p00, p01, p10, p11, ax, ay = corners(off, th, tw, ws, wt, u, v)
    w00, w01, w10, w11 = (1 - ay) * (1 - ax), (1 - ay) * ax, ay * (1 - ax), ay * ax
    s = 1.0 / 65535.0
    r = (w00 * texels[p00] + w01 * texels[p01] + w10 * texels[p10] + w11 * texels[p11]) * s
    g = (w00 * texels[p00 + 1] + w01 * texels[p01 + 1] + w10 * texels[p10 + 1] + w11 * texels[p11 + 1]) * s
    b = (w00 * texels[p00 + 2] + w01 * texels[p01 + 2] + w10 * texels[p10 + 2] + w11 * texels[p11 + 2]) * s
    a = (w00 * texels[p00 + 3] + w01 * texels[p01 + 3] + w10 * texels[p10 + 3] + w11 * texels[p11 + 3]) * s
    return r, g, b, a


def filtered(texels, levels, meta, k, u, v, dux, dvx, duy, dvy):  # pragma: no cover - runs compiled
    """Linear RGBA of texture ``k`` averaged over a pixel's footprint: at ``(u, v)``, with the
    UV derivatives along the pixel's column (``dux, dvx``) and row (``duy, dvy``): the module
    docstring's grid of ``P × Q`` bilinear probes in one level (the kernels inline it)."""
    first, count, ws, wt = meta[k, 0], meta[k, 1], meta[k, 2], meta[k, 3]
    h0, w0 = levels[first, 1], levels[first, 2]
    # the footprint's two axes in texels of level 0
    ax, ay, bx, by = dux * w0, dvx * h0, duy * w0, dvy * h0
    la, lb = math.sqrt(ax * ax + ay * ay), math.sqrt(bx * bx + by * by)
    if la >= lb:
        major, minor, mu, mv, nu, nvv = la, lb, dux, dvx, duy, dvy
    else:
        major, minor, mu, mv, nu, nvv = lb, la, duy, dvy, dux, dvx
    level, p, q = 0, 1, 1
    if major > 1.0:
        lam = math.log2(max(major / MAX_ANISO, minor / MAX_MINOR, 1.0))
        level = min(int(math.ceil(lam - 1e-9)), count - 1)
        step = 2.0 ** level
        p = min(max(int(math.ceil(major / step - 1e-9)), 1), MAX_ANISO)
        q = min(max(int(math.ceil(minor / step - 1e-9)), 1), MAX_MINOR)
    r = g = b = a = 0.0
    wl = 1.0 / 65535.0 / (p * q)
    off, th, tw = levels[first + level, 0], levels[first + level, 1], levels[first + level, 2]
    for i in range(p):
        fi = (i + 0.5) / p - 0.5
        for j in range(q):
            fj = (j + 0.5) / q - 0.5
            p00, p01, p10, p11, px, py = corners(off, th, tw, ws, wt, u + fi * mu + fj * nu, v + fi * mv + fj * nvv)
            w00, w01 = (1.0 - py) * (1.0 - px) * wl, (1.0 - py) * px * wl
            w10, w11 = py * (1.0 - px) * wl, py * px * wl
            r += w00 * texels[p00] + w01 * texels[p01] + w10 * texels[p10] + w11 * texels[p11]
            g += w00 * texels[p00 + 1] + w01 * texels[p01 + 1] + w10 * texels[p10 + 1] + w11 * texels[p11 + 1]
            b += w00 * texels[p00 + 2] + w01 * texels[p01 + 2] + w10 * texels[p10 + 2] + w11 * texels[p11 + 2]
            a += w00 * texels[p00 + 3] + w01 * texels[p01 + 3] + w10 * texels[p10 + 3] + w11 * texels[p11 + 3]
    return r, g, b, a


HELPERS = (wrap_index, corners, bilinear, filtered)   # innermost first (jit.lazy_njit's helpers)
