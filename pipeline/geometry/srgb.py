"""The sRGB transfer function (IEC 61966-2-1) and the 8-bit encoding every colour channel uses.

Decoding: :func:`srgb_to_linear` (and the 256-entry table :data:`SRGB8_TO_LINEAR`).
Encoding: :func:`linear_to_srgb8`, ``floor(255 * srgb(x) + 0.5)`` (rounded half up); the
compiled kernels get the same levels without a power per pixel from level thresholds
(:func:`encode8`, exactly :func:`linear_to_srgb8`).
"""

from __future__ import annotations

import numpy as np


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
# the encoding without a power per pixel, exactly linear_to_srgb8: 8-bit value k from linear x >= ENCODE_FROM[k]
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


ENCODE_FROM = _level_thresholds()
ENCODE_START = linear_to_srgb8(np.arange(_BUCKETS) / (_BUCKETS - 1.0) * (1 - 1e-12)).astype(np.int64)


def encode8(x, start, threshold):  # pragma: no cover - runs compiled
    """Linear [0, 1] -> 8-bit sRGB, rounded half up (:func:`linear_to_srgb8`): the level at the
    start of x's bucket, stepped up past every level threshold x reaches."""
    x = min(max(x, 0.0), 1.0)
    k = start[int(x * (start.shape[0] - 1))]
    if x >= threshold[k + 1]:
        k += 1
    return k
