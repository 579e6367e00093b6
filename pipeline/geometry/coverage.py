"""Coverage of the edge pixels of the area-averaged channels (:mod:`pipeline.geometry.antialias`,
its step 3, "rasterize"): every candidate triangle over the edge pixels its screen rows reach.

Each triangle's coverage of an edge pixel's ``SAMPLES × SAMPLES`` samples is a ``uint64``
mask (sample (j, i) is bit ``8 j + i``), row by row from the span its three edges leave
(:func:`_clip_span`); a pixel keeps its *fragments*, (triangle, mask) with disjoint masks, and
where a new mask shares samples with a kept one the nearer plane takes them
(:func:`_merge`). At a colour-edge pixel the triangles' exact parts of the square
(:func:`_square_clip`) are kept instead, while they do not overlap (:func:`_add_part`).
"""

from __future__ import annotations

import functools
import math
from collections import namedtuple

import numpy as np

from .attributes import point_alpha
from .screen import _coefficients, _depth_at, _q_plane, _weights

SAMPLES = 8          # per axis at an edge pixel: 64 samples, one bit each of a uint64 mask
MAX_PARTS = 64       # exact parts held per colour-edge pixel (more: its samples are used)
DEPTH_STEP = 0.02    # neighbour pixels farther apart in depth (object units) are an occlusion edge
TILES = 1e-7         # |sum of the candidates' clipped areas - 1| within which they tile the pixel square
COLOUR_EDGE, GEOMETRY_EDGE = 1, 2   # the kinds of edge pixel (a pixel of both is a geometry edge)

Grid = namedtuple("Grid", "offs spans pop xsum")
Grid.__doc__ = """The samples of an edge pixel: ``offs`` (8,) offsets from its centre along each
axis; ``spans`` (8, 8, 8) uint64 the mask of samples ``i0..i1`` of row ``j``; per 8-bit row
pattern ``pop`` (256,) its sample count and ``xsum`` (256,) the sum of its samples' x offsets."""


Edges = namedtuple("Edges", "list at marked near near_q")
Edges.__doc__ = """One view's edge pixels: ``list`` (E, 3) row, col, kind; ``at`` (H, W) each
one's index (-1: none); ``marked`` (H + 1, W + 1) their summed-area table; ``near`` (E, 2) the
least and greatest depth its 3×3 centres see; ``near_q`` (E,) the least ``q`` a candidate may
have (-inf where not all nine centres hit)."""
Fragments = namedtuple("Fragments", "tri mask count covered plane")
Fragments.__doc__ = """Per edge pixel (E,) its fragments: ``tri`` (E, 64) int64, ``mask`` (E, 64)
uint64 disjoint sample masks, ``count`` (E,) how many, ``covered`` (E,) uint64 their union; per
triangle ``plane`` (F, 3) its ``q`` plane on screen (:func:`_q_plane`, absolute coordinates)."""
Parts = namedtuple("Parts", "tri area x y count total ok")
Parts.__doc__ = """Per colour-edge pixel (E,) the exact parts of its square: ``tri`` (E, P) int64,
``area``, centroid ``x, y`` (E, P), ``count`` (E,), their ``total`` area (E,) and ``ok`` (E,)
False once they overlap or overflow ``MAX_PARTS``."""



@functools.cache
def sample_grid() -> Grid:
    """The :class:`Grid` of ``SAMPLES × SAMPLES`` samples (row-major bits: sample (j, i) is bit
    ``8 j + i``)."""
    ns = SAMPLES
    offs = (np.arange(ns) + 0.5) / ns - 0.5
    spans = np.zeros((ns, ns, ns), np.uint64)
    for j in range(ns):
        for i0 in range(ns):
            for i1 in range(i0, ns):
                spans[j, i0, i1] = np.uint64(sum(1 << (8 * j + i) for i in range(i0, i1 + 1)))
    bits = (np.arange(256)[:, None] >> np.arange(8)[None, :]) & 1
    return Grid(offs, spans, bits.sum(1).astype(np.int64), (bits * offs[None, :]).sum(1))


def _square_clip(cf, px, py, qx, qy):  # pragma: no cover - runs compiled
    """The part of the pixel square (offsets ``|x|, |y| <= 0.5`` from its centre) inside projected
    triangle ``cf`` (:func:`_project`'s coefficients): ``(area, x, y)``, its area (the square's is
    1) and centroid, by clipping the square with the triangle's three edges (where each
    ``λ_i >= 0``). ``px, py, qx, qy``: scratch (8,)."""
    px[0], py[0], px[1], py[1] = -0.5, -0.5, 0.5, -0.5
    px[2], py[2], px[3], py[3] = 0.5, 0.5, -0.5, 0.5
    n = 4
    for e in range(3):
        if e < 2:
            a, b, c = cf[3 * e], cf[3 * e + 1], cf[3 * e + 2]
        else:
            a, b, c = -cf[0] - cf[3], -cf[1] - cf[4], 1.0 - cf[2] - cf[5]
        m = 0
        for i in range(n):
            j = i + 1 if i + 1 < n else 0
            di, dj = a * px[i] + b * py[i] + c, a * px[j] + b * py[j] + c
            if di >= 0.0:
                qx[m], qy[m] = px[i], py[i]
                m += 1
            if (di >= 0.0) != (dj >= 0.0):
                s = di / (di - dj)
                qx[m], qy[m] = px[i] + s * (px[j] - px[i]), py[i] + s * (py[j] - py[i])
                m += 1
        if m < 3:
            return 0.0, 0.0, 0.0
        for i in range(m):
            px[i], py[i] = qx[i], qy[i]
        n = m
    twice, sx, sy = 0.0, 0.0, 0.0
    for i in range(n):
        j = i + 1 if i + 1 < n else 0
        cross = px[i] * py[j] - px[j] * py[i]
        twice += cross
        sx += (px[i] + px[j]) * cross
        sy += (py[i] + py[j]) * cross
    if twice <= 0.0:
        return 0.0, 0.0, 0.0
    return 0.5 * twice, sx / (3.0 * twice), sy / (3.0 * twice)


def _clip_span(a, b, neg_inv, lo, hi):  # pragma: no cover - runs compiled
    """The span ``[lo, hi]`` of a sample row clipped to where ``a x + b >= 0`` (``neg_inv``:
    ``-1 / a``); ``lo > hi`` when nothing is left."""
    if a > 0.0:
        return max(lo, b * neg_inv), hi
    if a < 0.0:
        return lo, min(hi, b * neg_inv)
    if b < 0.0:
        return 1.0, 0.0
    return lo, hi


def _edges_by_y(x0, y0, x1, y1, x2, y2, edges):  # pragma: no cover - runs compiled
    """A screen triangle's three edges into ``edges`` (3, 5): per edge ``(x, y)`` of its upper
    end, ``(x, y)`` of its lower, and its ``dx / dy`` (0 for a level edge)."""
    for e in range(3):
        if e == 0:
            ax, ay, bx, by = x0, y0, x1, y1
        elif e == 1:
            ax, ay, bx, by = x1, y1, x2, y2
        else:
            ax, ay, bx, by = x2, y2, x0, y0
        if ay > by:
            ax, ay, bx, by = bx, by, ax, ay
        edges[e, 0], edges[e, 1], edges[e, 2], edges[e, 3] = ax, ay, bx, by
        edges[e, 4] = (bx - ax) / (by - ay) if by > ay else 0.0


def _strip_span(edges, lo, hi):  # pragma: no cover - runs compiled
    """``(x min, x max)`` of a screen triangle's part in the strip ``lo <= y <= hi`` (``min > max``
    when it has none): the ends of its three edges (:func:`_edges_by_y`) clipped to the strip."""
    x_lo, x_hi = np.inf, -np.inf
    for e in range(3):
        ax, ay, bx, by, slope = edges[e, 0], edges[e, 1], edges[e, 2], edges[e, 3], edges[e, 4]
        if by < lo or ay > hi:
            continue
        if by == ay:
            x_lo, x_hi = min(x_lo, ax, bx), max(x_hi, ax, bx)
            continue
        xa = ax + (max(ay, lo) - ay) * slope
        xb = ax + (min(by, hi) - ay) * slope
        x_lo, x_hi = min(x_lo, xa, xb), max(x_hi, xa, xb)
    return x_lo, x_hi


def _rasterize_edges(f, distinct, pts, perspective, face_mode, cutoff, look, edges, at, marked, grid, exact, frags,
                     parts, coef, pc, tri_edges, clip):  # pragma: no cover - runs compiled
    """Every candidate triangle over the edge pixels ``at`` (H, W) (their indices, -1: none;
    ``marked``: their summed-area table) that its screen rows reach (the module docstring's
    step 3): each pixel's 64-sample coverage into ``frags`` or, at colour-edge pixels when
    ``exact``, the exact parts of its square into ``parts`` instead. ``coef``, ``pc``: scratch
    (16,); ``tri_edges`` (3, 5); ``clip`` (4, 8)."""
    near, near_q = edges.near, edges.near_q
    h, w = at.shape
    offs, spans = grid.offs, grid.spans
    ns = offs.shape[0]
    has_mode = face_mode.shape[0] > 0
    plane = frags.plane
    for t in range(f.shape[0]):
        a, b, c = f[t, 0], f[t, 1], f[t, 2]
        if not (distinct[t] and pts.front[a] and pts.front[b] and pts.front[c]):
            continue
        xa, ya, xb, yb, xc, yc = pts.x[a], pts.y[a], pts.x[b], pts.y[b], pts.x[c], pts.y[c]
        r_lo = max(int(math.ceil(min(ya, yb, yc) - 0.5)), 0)
        r_hi = min(int(math.floor(max(ya, yb, yc) + 0.5)), h - 1)
        c_lo = max(int(math.ceil(min(xa, xb, xc) - 0.5)), 0)
        c_hi = min(int(math.floor(max(xa, xb, xc) + 0.5)), w - 1)
        if r_lo > r_hi or c_lo > c_hi or marked[r_hi + 1, c_hi + 1] - marked[r_lo, c_hi + 1] - \
                marked[r_hi + 1, c_lo] + marked[r_lo, c_lo] == 0:
            continue                # no edge pixel in its box
        if not _coefficients(xa, ya, xb, yb, xc, yc, pts.q[a], pts.q[b], pts.q[c], coef):
            continue
        qa, qb, qc = _q_plane(coef)
        plane[t, 0], plane[t, 1], plane[t, 2] = qa, qb, qc
        q_half = 0.5 * (abs(qa) + abs(qb))
        a0, a1 = coef[0], coef[3]
        a2 = -a0 - a1
        b0_, b1_ = coef[1], coef[4]
        b2_ = -b0_ - b1_
        n0 = -1.0 / a0 if a0 != 0.0 else 0.0
        n1 = -1.0 / a1 if a1 != 0.0 else 0.0
        n2 = -1.0 / a2 if a2 != 0.0 else 0.0
        r0_half, r1_half, r2_half = 0.5 * (abs(a0) + abs(b0_)), 0.5 * (abs(a1) + abs(b1_)), 0.5 * (abs(a2) + abs(b2_))
        masked = has_mode and face_mode[t] == 1
        _edges_by_y(xa, ya, xb, yb, xc, yc, tri_edges)
        for r in range(r_lo, r_hi + 1):
            # the columns whose squares the triangle's part in this row's strip reaches
            x_lo, x_hi = _strip_span(tri_edges, r - 0.5, r + 0.5)
            for col in range(max(int(math.ceil(x_lo - 0.5)), c_lo), min(int(math.floor(x_hi + 0.5)), c_hi) + 1):
                k = at[r, col]
                if k < 0:
                    continue
                q_mid = qa * col + qb * r + qc
                if q_mid + q_half < near_q[k]:
                    continue        # behind the surface every centre around sees
                # the barycentrics relative to this pixel's centre
                c0 = coef[2] + a0 * col + b0_ * r
                c1 = coef[5] + a1 * col + b1_ * r
                c2 = 1.0 - c0 - c1
                if c0 + r0_half < 0.0 or c1 + r1_half < 0.0 or c2 + r2_half < 0.0:
                    continue        # no edge function reaches the square
                y_lo, y_hi = coef[14] - r, coef[15] - r
                if exact and edges.list[k, 2] == COLOUR_EDGE:
                    if parts.ok[k]:
                        _relative(coef, col, r, c0, c1, pc)
                        _add_part(k, t, pc, q_mid, q_half, near, perspective, parts, clip)
                    continue        # its samples only if its parts do not tile it (a second pass)
                # the samples it covers, row by row
                j0 = max(int(math.ceil((y_lo + 0.5) * ns - 0.5 - 1e-7)), 0)
                j1 = min(int(math.floor((y_hi + 0.5) * ns - 0.5 + 1e-7)), ns - 1)
                mask = np.uint64(0)
                for j in range(j0, j1 + 1):
                    y = offs[j]
                    e0, e1 = b0_ * y + c0, b1_ * y + c1
                    lo, hi = _clip_span(a0, e0, n0, -0.5, 0.5)
                    lo, hi = _clip_span(a1, e1, n1, lo, hi)
                    lo, hi = _clip_span(a2, 1.0 - e0 - e1, n2, lo, hi)
                    if lo > hi:
                        continue
                    i0 = max(int(math.ceil((lo + 0.5) * ns - 0.5 - 1e-7)), 0)
                    i1 = min(int(math.floor((hi + 0.5) * ns - 0.5 + 1e-7)), ns - 1)
                    if i0 <= i1:
                        mask |= spans[j, i0, i1]
                if mask == 0:
                    continue
                if masked:
                    _relative(coef, col, r, c0, c1, pc)
                    mask = _alpha_test(t, mask, pc, perspective, cutoff[t], look, offs)
                    if mask == 0:
                        continue
                _merge(k, t, mask, col, r, plane, frags, offs)


def _relative(coef, col, row, c0, c1, pc):  # pragma: no cover - runs compiled
    """``pc`` (16,): ``coef`` (absolute screen coordinates) relative to pixel (row, col)'s centre,
    whose constant terms ``c0, c1`` are given."""
    for i in range(16):
        pc[i] = coef[i]
    pc[2], pc[5], pc[8] = c0, c1, coef[8] + coef[6] * col + coef[7] * row
    pc[12], pc[13], pc[14], pc[15] = coef[12] - col, coef[13] - col, coef[14] - row, coef[15] - row


def _add_part(k, t, pc, q_mid, q_half, near, perspective, parts, clip):  # pragma: no cover - runs compiled
    """Triangle ``t``'s exact part of colour-edge pixel ``k``'s square (``pc``: its coefficients
    relative to the centre), kept when it lies within ``DEPTH_STEP`` of the depths the 3×3
    centres see (``near[k]``); the pixel's parts marked not ``ok`` once they overlap."""
    lo, hi = near[k, 0], near[k, 1]
    q_lo, q_hi = q_mid - q_half, q_mid + q_half
    if perspective:   # its plane's depths over the square, 1 / q, against the neighbourhood's
        if q_hi <= 0.0 or 1.0 / q_hi > hi + DEPTH_STEP or (q_lo > 0.0 and 1.0 / q_lo < lo - DEPTH_STEP):
            return
    elif -q_hi > hi + DEPTH_STEP or -q_lo < lo - DEPTH_STEP:
        return
    area, x, y = _square_clip(pc, clip[0], clip[1], clip[2], clip[3])
    if area <= 0.0:
        return
    z = _depth_at(pc, x, y, perspective)
    if z < lo - DEPTH_STEP or z > hi + DEPTH_STEP:
        return            # a surface behind (or in front of) the one the centres see
    m = parts.count[k]
    if m >= parts.tri.shape[1]:
        parts.ok[k] = False
        return
    parts.tri[k, m], parts.area[k, m], parts.x[k, m], parts.y[k, m] = t, area, x, y
    parts.count[k] = m + 1
    parts.total[k] += area
    if parts.total[k] > 1.0 + TILES:
        parts.ok[k] = False   # overlapping parts: a fold, or a surface close behind


def _alpha_test(t, mask, pc, perspective, cutoff, look, offs):  # pragma: no cover - runs compiled
    """``mask`` less the samples where ``MASK`` triangle ``t`` (``pc``: relative to the pixel's
    centre) is below its alpha ``cutoff``."""
    ns = offs.shape[0]
    for s in range(ns * ns):
        bit = np.uint64(1) << np.uint64(s)
        if mask & bit:
            w0, w1, w2 = _weights(pc, offs[s % ns], offs[s // ns], perspective)
            if point_alpha(t, w0, w1, w2, look) < cutoff:
                mask &= ~bit
    return mask


def _merge(k, t, mask, col, row, plane, frags, offs):  # pragma: no cover - runs compiled
    """Triangle ``t``'s samples ``mask`` of edge pixel ``k`` (at (row, col)) into its fragments:
    where a kept fragment holds some of them, the nearer plane takes each shared sample (the
    kept one on a tie)."""
    ns = offs.shape[0]
    qa, qb, qc = plane[t, 0], plane[t, 1], plane[t, 2]
    shared = mask & frags.covered[k]
    if shared != 0:
        i = 0
        while i < frags.count[k]:
            common = frags.mask[k, i] & shared
            if common != 0:
                o = frags.tri[k, i]
                # the two planes' difference on the square: one nearer everywhere, or sample by sample
                da, db = qa - plane[o, 0], qb - plane[o, 1]
                dc = da * col + db * row + qc - plane[o, 2]
                half = 0.5 * (abs(da) + abs(db))
                if dc - half > 0.0:
                    lose = common               # the new one is nearer over the whole square
                elif dc + half <= 0.0:
                    lose = np.uint64(0)
                    mask &= ~common
                else:
                    lose = np.uint64(0)
                    for j in range(ns):
                        row_bits = (common >> np.uint64(ns * j)) & np.uint64(255)
                        if row_bits == 0:
                            continue
                        y = db * offs[j] + dc
                        for i_ in range(ns):
                            if (row_bits >> np.uint64(i_)) & np.uint64(1):
                                bit = np.uint64(1) << np.uint64(ns * j + i_)
                                if da * offs[i_] + y > 0.0:
                                    lose |= bit
                                else:
                                    mask &= ~bit
                left = frags.mask[k, i] & ~lose
                if left == 0:           # the kept fragment lost every sample: the last one takes its place
                    last = frags.count[k] - 1
                    frags.tri[k, i], frags.mask[k, i] = frags.tri[k, last], frags.mask[k, last]
                    frags.count[k] = last
                    continue
                frags.mask[k, i] = left
            i += 1
    if mask != 0:
        m = frags.count[k]
        frags.tri[k, m], frags.mask[k, m] = t, mask
        frags.count[k] = m + 1
        frags.covered[k] |= mask
