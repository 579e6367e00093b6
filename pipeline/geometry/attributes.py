"""A triangle's per-corner attributes at a point inside it: one definition for the compiled
colour kernels (the point-sampled one, :mod:`pipeline.geometry.color`, and the area averages,
:mod:`pipeline.geometry.antialias`).

A point is given by its barycentric weights ``w0, w1, w2`` (corners 0, 1, 2 of the face,
summing to 1); an attribute is the weighted sum of the corners' values, looked up through the
face's index row (an :class:`~pipeline.geometry.color.Appearance`'s ``color_index`` or
``uv_index``, (F, 3)).
"""

from __future__ import annotations

import numpy as np

from .texture import bilinear


def point_colour(t, w0, w1, w2, colors, color_index):
    """Linear ``(r, g, b)`` of triangle ``t`` at weights ``w``: its corners' colours
    ``colors[color_index[t]]`` (C, 3) mixed, or the one colour ``colors[0]`` when
    ``color_index`` is empty (compiled kernels inline it)."""
    if color_index.shape[0] > 0:
        i0, i1, i2 = color_index[t, 0], color_index[t, 1], color_index[t, 2]
        return (w0 * colors[i0, 0] + w1 * colors[i1, 0] + w2 * colors[i2, 0],
                w0 * colors[i0, 1] + w1 * colors[i1, 1] + w2 * colors[i2, 1],
                w0 * colors[i0, 2] + w1 * colors[i1, 2] + w2 * colors[i2, 2])
    return np.float64(colors[0, 0]), np.float64(colors[0, 1]), np.float64(colors[0, 2])


def point_uv(t, w0, w1, w2, uvs, uv_index):
    """``(u, v)`` of triangle ``t`` at weights ``w``: its corners' texture coordinates
    ``uvs[uv_index[t]]`` (U, 2) mixed (compiled kernels inline it)."""
    j0, j1, j2 = uv_index[t, 0], uv_index[t, 1], uv_index[t, 2]
    return (w0 * uvs[j0, 0] + w1 * uvs[j1, 0] + w2 * uvs[j2, 0],
            w0 * uvs[j0, 1] + w1 * uvs[j1, 1] + w2 * uvs[j2, 1])


def point_alpha(t, b0, b1, b2, look):  # pragma: no cover - runs compiled
    """The alpha (factor × COLOR_0 × texture, level 0 bilinear) of triangle ``t`` at weights ``b``,
    from a :class:`~pipeline.geometry.antialias.Look` (compiled kernels inline it)."""
    a = 1.0
    if look.alphas.shape[0] > 0:
        if look.color_index.shape[0] > 0:
            ci = look.color_index
            a = b0 * look.alphas[ci[t, 0]] + b1 * look.alphas[ci[t, 1]] + b2 * look.alphas[ci[t, 2]]
        else:
            a = look.alphas[0]
    k = look.face_texture[t] if look.face_texture.shape[0] > 0 else -1
    if k >= 0 and look.uv_index.shape[0] > 0:
        u, vv = point_uv(t, b0, b1, b2, look.uvs, look.uv_index)
        a *= bilinear(look.texels, look.levels, look.meta[k, 0], look.meta[k, 2], look.meta[k, 3], u, vv)[3]
    return a
