"""The 8-bit depth encoding (the one definition used everywhere).

Background (depth 0, no hit) is 0. Foreground depth maps linearly onto 1..255
within the view's own depth range: the nearest hit is 255, the farthest 1
(``1 + round(254 * (far - d) / (far - near))``). A view whose hits all lie at
one depth is 255 wherever it hits. An empty view is all 0. This is the
per-view min-max normalization of the MORE authors.
"""

from __future__ import annotations

import io
import struct
import zlib

import numpy as np

from .jit import lazy_njit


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


def encode_depth_counts(depth: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """:func:`encode_depth` of (N, H, W) views and each view's 256-bin histogram, in one
    compiled pass: ``(uint8 (N, H, W), int64 (N, 256))``. Identical to the numpy path."""
    d = np.ascontiguousarray(depth, dtype=np.float32)
    if d.ndim != 3:
        raise ValueError(f"expected (N, H, W) depth views, got shape {d.shape}")
    out = np.empty(d.shape, np.uint8)
    hist = np.zeros((d.shape[0], 256), np.int64)
    _encode_kernel()(d, out, hist)
    return out, hist


def _encode_loop(d, out, hist):  # pragma: no cover - runs compiled
    n, h, w = d.shape
    for i in range(n):
        near = np.float32(np.inf)
        far = np.float32(-np.inf)
        for r in range(h):
            for c in range(w):
                x = d[i, r, c]
                if x > 0:
                    near = min(near, x)
                    far = max(far, x)
        flat = not far > near
        span = np.float32(1.0) if flat else far - near
        for r in range(h):
            for c in range(w):
                x = d[i, r, c]
                if not x > 0:
                    v = 0
                elif flat:
                    v = 255
                else:
                    v = int(np.float32(1.0) + np.rint(np.float32(254.0) * (far - x) / span))
                out[i, r, c] = v
                hist[i, v] += 1


_encode_kernel = lazy_njit(_encode_loop)


def png_bytes(image: np.ndarray, level: int = 3) -> bytes:
    """Encode a (H, W) uint8 image as 8-bit grayscale PNG bytes.

    Deterministic: every row uses PNG's "Up" filter, then zlib at ``level``.
    Any PNG reader decodes it (tested against Pillow).
    """
    im = np.ascontiguousarray(image, dtype=np.uint8)
    if im.ndim != 2:
        raise ValueError(f"expected a (H, W) image, got shape {im.shape}")
    h, w = im.shape
    raw = np.empty((h, w + 1), np.uint8)
    raw[:, 0] = 2  # filter type Up: each byte minus the byte above (mod 256)
    raw[0, 1:] = im[0]
    np.subtract(im[1:], im[:-1], out=raw[1:, 1:])
    ihdr = struct.pack(">IIBBBBB", w, h, 8, 0, 0, 0, 0)  # 8-bit grayscale, no interlace
    return _PNG_SIGNATURE + _chunk(b"IHDR", ihdr) + _chunk(b"IDAT", zlib.compress(raw.tobytes(), level)) + \
        _chunk(b"IEND", b"")


_PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"


def _chunk(kind: bytes, data: bytes) -> bytes:
    return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data))


def png_decode(data: bytes) -> np.ndarray:
    """PNG bytes -> (H, W) uint8 (8-bit grayscale)."""
    from PIL import Image

    with Image.open(io.BytesIO(data)) as im:
        if im.mode != "L":
            raise ValueError(f"expected an 8-bit grayscale PNG, got mode {im.mode}")
        return np.asarray(im, dtype=np.uint8).copy()
