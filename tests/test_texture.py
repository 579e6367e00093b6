"""The texture footprint filter of the area-averaged rgb (pipeline/geometry/texture.py) against
brute-force integrals computed here: numpy's own numeric integration of a texel row under each
wrap mode, and the average of a quarter of a million points over a footprint's parallelogram
(the texels constant over their squares, as the filter sums them)."""

from __future__ import annotations

import numpy as np
import pytest

from pipeline.geometry import texture


def _packed(h=20, w=28, wrap=(0, 0), seed=1):
    tex = np.random.default_rng(seed).integers(0, 256, (h, w, 4), dtype=np.uint8)
    return texture.pack_pyramids([tex], [wrap])


def _row_base(levels, row, j):
    o, a, b, so = levels[row]
    return so + ((j >> 2) * (b + 1) * 4 + (j & 3)) * 3


def test_the_running_sums_are_each_rows_running_totals():
    texels, levels, meta, sums = _packed(7, 5)
    o, a, b, so = levels[0]
    level = texels[o:o + a * b * 4].reshape(a, b, 4).astype(np.int64)
    got = texture.row_sums(level.astype(np.uint16)).transpose(0, 2, 1, 3).reshape(8, b + 1, 3)
    assert (got[:a, 1:] == np.cumsum(level[..., :3], axis=1)).all() and (got[:, 0] == 0).all() and (got[a:] == 0).all()


@pytest.mark.parametrize("mode", [0, 1, 2])
def test_a_rows_integral_past_its_ends_follows_the_wrap_mode(mode):
    texels, levels, meta, sums = _packed(5, 7, (mode, mode))
    o, a, b, so = levels[0]
    level = texels[o:o + a * b * 4].reshape(a, b, 4).astype(float)
    j = 3
    for x in (-9.3, -0.2, 3.7, 7.0, 11.2, 20.9):
        xs = np.linspace(0.0, x, 400001)
        cols = np.array([texture.wrap_index(int(i), b, mode) for i in np.floor(xs).astype(int)])
        want = np.trapezoid(level[j, cols, :3], xs, axis=0)
        got = np.array(texture.running_sum(sums, _row_base(levels, 0, j), b, x, mode))
        assert np.allclose(got, want, rtol=0, atol=2e-4 * 65535 * max(1.0, abs(x))), (x, got, want)


def _brute(level, cx, cy, a, b, mode=(0, 0), n=500):
    """The mean of ``level`` (nearest texel, wrapped) over ``{c + s a + t b : |s|, |t| <= 1/2}``
    (texel-edge coordinates), from n × n points."""
    g = (np.arange(n) + 0.5) / n - 0.5
    s, t = np.meshgrid(g, g)
    x, y = cx + s * a[0] + t * b[0], cy + s * a[1] + t * b[1]
    h, w = level.shape[:2]
    ix = np.array([texture.wrap_index(int(i), w, mode[0]) for i in np.floor(x).ravel()])
    iy = np.array([texture.wrap_index(int(i), h, mode[1]) for i in np.floor(y).ravel()])
    return level[iy, ix, :3].mean(axis=0) / 65535.0


@pytest.mark.parametrize("sides", [((3.0, 0.0), (0.0, 3.0)), ((4.5, 2.0), (-1.5, 3.5)), ((9.0, 0.7), (0.4, 1.2)),
                                   ((1.3, 8.0), (2.0, -0.5))])
def test_a_footprint_is_the_box_average_over_its_parallelogram(sides):
    h, w = 20, 28
    texels, levels, meta, sums = _packed(h, w)
    o, _, _, _ = levels[0]
    level = texels[o:o + h * w * 4].reshape(h, w, 4).astype(float)
    (ax, ay), (bx, by) = sides
    u, v = 0.43, 0.61
    cx, cy = u * w, (1 - v) * h
    # the kernel's UV steps: x = u w, y = (1 - v) h
    got = texture.filtered(texels, levels, meta, sums, 0, u, v, ax / w, -ay / h, bx / w, -by / h)
    want = _brute(level, cx, cy, (ax, ay), (bx, by))
    # exact along each row; across a row, its cross-section at the row's middle (where a slanted
    # side's end moves within the row: up to two hundredths on this random texture)
    err = np.abs(np.array(got) - want).max()
    assert err < (2e-3 if ay == 0 and bx == 0 else 2e-2), (got, want)
    bilinear = np.array(texture.bilinear(texels, levels, 0, 0, 0, u, v)[:3])
    assert np.abs(bilinear - want).max() > 4 * err                  # the check can fail: a point sample fails it


def test_a_footprint_taller_than_the_rows_is_summed_in_a_coarser_level():
    h, w = 64, 64
    texels, levels, meta, sums = _packed(h, w, seed=3)
    tall = 3.0 * texture.MAX_ROWS                    # 36 rows of level 0: level 2 (9 rows)
    u, v = 0.37, 0.52
    got = texture.filtered(texels, levels, meta, sums, 0, u, v, 2.0 / w, 0.0, 0.0, -tall / h)
    o, a, b, _ = levels[2]
    level2 = texels[o:o + a * b * 4].reshape(a, b, 4).astype(float)
    want = _brute(level2, u * b, (1 - v) * a, (2.0 / 4, 0.0), (0.0, tall / 4))
    assert np.abs(np.array(got) - want).max() < 2e-3, (got, want)
