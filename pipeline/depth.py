"""The 8-bit depth encoding (the one definition used everywhere).

Background (depth 0, no hit) is 0. Foreground depth maps linearly onto 1..255
within the view's own depth range: the nearest hit is 255, the farthest 1
(``1 + round(254 * (far - d) / (far - near))``). A view whose hits all lie at
one depth is 255 wherever it hits. An empty view is all 0. This is the
per-view min-max normalization of the MORE authors.
"""

from __future__ import annotations

import io

import numpy as np


def encode_depth(depth: np.ndarray) -> np.ndarray:
    """Float z-depth (..., H, W), 0 = background -> uint8 of the same shape.

    Leading axes are independent views: each is normalized to its own range.
    """
    d = np.asarray(depth, dtype=np.float32)
    hit = d > 0
    flat = d.reshape(-1, *d.shape[-2:]) if d.ndim >= 2 else d[None, None]
    hflat = hit.reshape(flat.shape)
    big = np.float32(np.inf)
    near = np.where(hflat, flat, big).min(axis=(1, 2), keepdims=True)
    far = np.where(hflat, flat, -big).max(axis=(1, 2), keepdims=True)
    span = np.where(far > near, far - near, 1.0).astype(np.float32)
    val = 1.0 + np.rint(254.0 * (far - flat) / span)
    val = np.where(far > near, val, 255.0)
    out = np.where(hflat, val, 0.0).astype(np.uint8)
    return out.reshape(d.shape)


def png_bytes(image: np.ndarray) -> bytes:
    """Encode a (H, W) uint8 image as 8-bit grayscale PNG bytes (deterministic)."""
    from PIL import Image

    buf = io.BytesIO()
    Image.fromarray(np.ascontiguousarray(image, dtype=np.uint8), mode="L").save(buf, format="PNG", compress_level=6)
    return buf.getvalue()


def png_decode(data: bytes) -> np.ndarray:
    """PNG bytes -> (H, W) uint8 (8-bit grayscale)."""
    from PIL import Image

    with Image.open(io.BytesIO(data)) as im:
        if im.mode != "L":
            raise ValueError(f"expected an 8-bit grayscale PNG, got mode {im.mode}")
        return np.asarray(im, dtype=np.uint8).copy()
