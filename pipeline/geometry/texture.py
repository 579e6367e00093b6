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
is the **box average of the texture over the footprint** (:func:`filtered`): the
parallelogram the pixel's square maps to (its sides the two UV steps), summed texel row by
texel row in one level ``L``, the finest in which it spans at most ``MAX_ROWS`` rows: each
row's part is its cross-section at the row's middle (:func:`cross_section`) times the row's
height inside the parallelogram, and the row's integral between the cross-section's ends is
two lookups of the level's **running sums** (:func:`row_sums`: per texel row, the sums of its
first ``i`` texels, wrapped by the texture's wrap mode past its ends; :func:`running_sum`),
whatever its length. The texels are constant over their squares in this sum (a bilinear
reconstruction blurs by one more texel). Magnified (both sides under a texel) it is the
bilinear sample of level 0. The cost of a lookup is the number of rows it spans (at most
``MAX_ROWS + 1``), not the footprint's area. (Cutting a row into bands where a slanted side
moves the cross-section's ends by more than two texels within it brought the squares card's
grazing view from 1.01 to 0.54 levels from the reference, at 30 % more time for the textured
pass: left out.)
"""

from __future__ import annotations

import math

import numpy as np

from ..core.jit import lazy_njit
from .srgb import srgb_to_linear

MAX_ROWS = 12       # texel rows a footprint spans in the level it is summed in, at most (docs/conventions.md)
LINEAR16 = np.round(srgb_to_linear(np.arange(256) / 255.0) * 65535.0).astype(np.uint16)   # 8-bit sRGB -> uint16 linear
DATA16 = (np.arange(256) * 257).astype(np.uint16)   # 8-bit linear data (metallic-roughness, normals) -> uint16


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


def pack_pyramids(textures, wraps, linear=()) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """``(texels, levels, meta, sums)`` for the kernels: every level of every texture's pyramid
    (the textures whose indices are in ``linear`` hold linear data, not sRGB colour: their
    bytes scaled, not decoded)
    in one flat uint16 array; ``levels`` (L, 4) int64 rows ``offset, height, width, sums
    offset``; ``meta`` (T, 4) int64 rows ``first level row, number of levels, wrap_s,
    wrap_t``; ``sums``: every level's row running sums in one flat uint32 array
    (:func:`row_sums`' layout), written in place (no copies)."""
    rows, meta = [], np.zeros((len(textures), 4), np.int64)
    offset = s_off = 0
    for k, (tex, wrap) in enumerate(zip(textures, wraps)):
        sizes = level_sizes(*tex.shape[:2])
        meta[k] = len(rows), len(sizes), wrap[0], wrap[1]
        for a, b in sizes:
            rows.append((offset, a, b, s_off))
            offset += a * b * 4
            s_off += (a + 3) // 4 * 4 * (b + 1) * 3
    levels = np.asarray(rows, np.int64).reshape(-1, 4)
    texels, sums = np.empty(offset, np.uint16), np.empty(s_off, np.uint32)
    for k, (tex, wrap) in enumerate(zip(textures, wraps)):
        first, count = meta[k, 0], meta[k, 1]
        end = levels[first + count - 1, 0] + levels[first + count - 1, 1] * levels[first + count - 1, 2] * 4
        _pyramid_kernel()(np.ascontiguousarray(tex, np.uint8), DATA16 if k in linear else LINEAR16, int(wrap[0]),
                          int(wrap[1]), texels[levels[first, 0]:end])
        for row in range(first, first + count):
            o, a, b, so = levels[row]
            _sums_kernel()(texels[o:o + a * b * 4].reshape(a, b, 4), sums[so:so + (a + 3) // 4 * 4 * (b + 1) * 3])
    return texels, levels, meta, sums


def row_sums(level: np.ndarray) -> np.ndarray:
    """(ceil(h / 4), w + 1, 4, 3) uint32: each texel row's running sums of the colour of an
    (h, w, 4) uint16 level, ``sums[j // 4, i, j % 4] = level[j, :i, :3].sum(axis=0)`` (exact:
    w < 65,536), four rows interleaved so that the sums of four rows at one column lie
    together (a footprint reads a few columns of many rows)."""
    h, w = level.shape[:2]
    out = np.empty((h + 3) // 4 * 4 * (w + 1) * 3, np.uint32)
    _sums_kernel()(np.ascontiguousarray(level, np.uint16), out)
    return out.reshape(-1, w + 1, 4, 3)


def _sums_loop(level, out):  # pragma: no cover - runs compiled
    """:func:`row_sums` of ``level`` (h, w, 4) into ``out`` (flat), rows past ``h`` zero."""
    h, w = level.shape[0], level.shape[1]
    acc = np.empty(12, np.uint32)
    for g in range((h + 3) // 4):
        base = g * (w + 1) * 12
        for k in range(12):
            acc[k] = 0
            out[base + k] = 0
        rows = min(4, h - 4 * g)
        for i in range(w):
            o = base + (i + 1) * 12
            for r in range(rows):
                for ch in range(3):
                    acc[r * 3 + ch] += level[4 * g + r, i, ch]
            for k in range(12):
                out[o + k] = acc[k]


_sums_kernel = lazy_njit(_sums_loop)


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


def running_sum(sums, base, w, x, mode):  # pragma: no cover - runs compiled
    """The integral from 0 to ``x`` (texel edges: texel ``i`` spans ``[i, i + 1)``, any real
    ``x``, the row extended by wrap mode ``mode``) of one texel row whose running sums
    (:func:`row_sums`, ``w + 1`` entries of 3 channels, 12 apart) start at flat index ``base``:
    three floats, in uint16 units times texels."""
    full = 0.0          # whole rows' totals before x (a repeat's periods, a mirror's half-periods)
    sign = 1.0
    if 0.0 <= x < w:    # most lookups: inside the row, no wrapping
        pass
    elif mode == 0:
        n = math.floor(x / w)
        x -= n * w
        full = float(n)
    elif mode == 2:
        n = math.floor(x / (2 * w))
        x -= n * 2 * w
        full = 2.0 * n
        if x > w:       # the mirrored half: the total, less what lies beyond its mirror image
            full += 2.0
            x = 2 * w - x
            sign = -1.0
    elif x < 0.0:       # clamp: the first texel repeated before the row
        return (x * (np.float64(sums[base + 12]) - sums[base]), x * (np.float64(sums[base + 13]) - sums[base + 1]),
                x * (np.float64(sums[base + 14]) - sums[base + 2]))
    i = min(int(x), w - 1)          # clamp past the end: the last texel's slope goes on
    f = x - i
    o, e = base + i * 12, base + w * 12
    return (full * sums[e] + sign * (sums[o] + f * (np.float64(sums[o + 12]) - sums[o])),
            full * sums[e + 1] + sign * (sums[o + 1] + f * (np.float64(sums[o + 13]) - sums[o + 1])),
            full * sums[e + 2] + sign * (sums[o + 2] + f * (np.float64(sums[o + 14]) - sums[o + 2])))


def section_lines(ax, ay, bx, by):  # pragma: no cover - runs compiled
    """The parallelogram ``{s a + t b : |s|, |t| <= 1/2}`` cut by horizontal lines, set up once:
    ``(k1, k2, half, inv)``, such that on the line ``y = dy`` its points are ``x = τ k1 + dy k2``
    for ``τ`` in ``[-1/2, 1/2]`` with ``|dy - τ qy| <= half`` (the side with the smaller
    vertical part is ``q``, its ``qy = 1 / inv``; ``inv`` 0: ``qy`` is 0)."""
    if abs(by) >= abs(ay):      # solve for t along b; s is free
        px, py, qx, qy = bx, by, ax, ay
    else:
        px, py, qx, qy = ax, ay, bx, by
    if py == 0.0:               # flat: every line through it sees the whole width
        return 0.5 * (abs(ax) + abs(bx)) * 2.0, 0.0, np.inf, 0.0
    return qx - px * qy / py, px / py, 0.5 * abs(py), (1.0 / qy if qy != 0.0 else 0.0)


def cross_section(dy, k1, k2, half, inv):  # pragma: no cover - runs compiled
    """``(lo, hi)``: the x offsets where the horizontal line ``dy`` above the parallelogram's
    centre enters and leaves it (:func:`section_lines`; ``lo > hi``: it misses)."""
    t0, t1 = -0.5, 0.5
    if inv != 0.0:
        e0, e1 = (dy - half) * inv, (dy + half) * inv
        t0, t1 = max(t0, min(e0, e1)), min(t1, max(e0, e1))
    elif abs(dy) > half:
        return 1.0, 0.0
    if t0 > t1:
        return 1.0, 0.0
    x0, x1 = t0 * k1 + dy * k2, t1 * k1 + dy * k2
    return min(x0, x1), max(x0, x1)


def filtered(texels, levels, meta, sums, k, u, v, dux, dvx, duy, dvy):  # pragma: no cover - runs compiled
    """Linear RGB of texture ``k`` averaged over a pixel's footprint: at ``(u, v)``, with the
    UV derivatives along the pixel's column (``dux, dvx``) and row (``duy, dvy``): the module
    docstring's box average over the footprint's parallelogram, texel row by texel row (the
    kernels inline it)."""
    first, count, ws, wt = meta[k, 0], meta[k, 1], meta[k, 2], meta[k, 3]
    h0, w0 = levels[first, 1], levels[first, 2]
    # the footprint's two sides in texels of level 0 (texel-edge coordinates: x = u w, y = (1 - v) h)
    ax, ay, bx, by = dux * w0, -dvx * h0, duy * w0, -dvy * h0
    if max(ax * ax + ay * ay, bx * bx + by * by) <= 1.0:
        r, g, b, _ = bilinear(texels, levels, first, ws, wt, u, v)     # magnified: the texture's own lookup
        return r, g, b
    tall = abs(ay) + abs(by)        # the footprint's height in texel rows of level 0
    if not tall < 1e12:             # a footprint past the horizon: the whole texture's mean
        r, g, b, _ = bilinear(texels, levels, first + count - 1, ws, wt, u, v)
        return r, g, b
    level = 0
    if tall > MAX_ROWS:
        level = min(int(math.ceil(math.log2(tall / MAX_ROWS) - 1e-9)), count - 1)
    scale = 0.5 ** level
    row = first + level
    th, tw, base = levels[row, 1], levels[row, 2], levels[row, 3]
    half = 0.5 * tall * scale
    if half > 0.5 * MAX_ROWS:       # taller than the coarsest level holds rows for: its middle rows
        scale *= 0.5 * MAX_ROWS / half
        half = 0.5 * MAX_ROWS
    ax, ay, bx, by = ax * scale, ay * scale, bx * scale, by * scale
    cx, cy = u * w0 * 0.5 ** level, (1.0 - v) * h0 * 0.5 ** level
    k1, k2, sec_half, inv = section_lines(ax, ay, bx, by)
    r = g = b = 0.0
    weight = 0.0
    j_lo, j_hi = int(math.floor(cy - half)), int(math.floor(cy + half))
    for j in range(j_lo, j_hi + 1):
        y0, y1 = max(float(j), cy - half), min(float(j + 1), cy + half)
        height = y1 - y0
        if j_lo == j_hi:
            height = 1.0            # a footprint within one row (or flat): its cross-section alone
        if height <= 0.0:
            continue
        lo, hi = cross_section(0.5 * (y0 + y1) - cy, k1, k2, sec_half, inv)
        if lo >= hi:
            continue
        jj = wrap_index(j, th, wt)
        o = base + ((jj >> 2) * (tw + 1) * 4 + (jj & 3)) * 3
        r1, g1, b1 = running_sum(sums, o, tw, cx + hi, ws)
        r0, g0, b0 = running_sum(sums, o, tw, cx + lo, ws)
        r += height * (r1 - r0)
        g += height * (g1 - g0)
        b += height * (b1 - b0)
        weight += height * (hi - lo)
    if weight <= 0.0:
        r, g, b, _ = bilinear(texels, levels, row, ws, wt, u, v)
        return r, g, b
    s = 1.0 / (65535.0 * weight)
    return r * s, g * s, b * s


# innermost first (jit.lazy_njit's helpers)
HELPERS = (wrap_index, corners, bilinear, running_sum, section_lines, cross_section, filtered)
