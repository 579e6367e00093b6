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

from ..core.jit import lazy_njit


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
    out = np.zeros(d.shape, np.uint8)
    hist = np.zeros((d.shape[0], 256), np.int64)
    _encode_kernel()(d, out, hist)
    return out, hist


def _encode_loop(d, out, hist):  # pragma: no cover - runs compiled
    """``out`` preset to 0. Pass 1 finds each view's depth range and the rows and columns
    that hold hits; pass 2 encodes only that box (the rest is background: 0, counted at once)."""
    n, h, w = d.shape
    for i in range(n):
        near = np.float32(np.inf)
        far = np.float32(-np.inf)
        r0, r1, c0, c1 = h, -1, w, -1
        for r in range(h):
            row_lo, row_hi = w, -1
            for c in range(w):
                x = d[i, r, c]
                if x > 0:
                    near = min(near, x)
                    far = max(far, x)
                    row_lo = min(row_lo, c)
                    row_hi = c
            if row_hi >= 0:
                r0, r1 = min(r0, r), r
                c0, c1 = min(c0, row_lo), max(c1, row_hi)
        flat = not far > near
        span = np.float32(1.0) if flat else far - near
        box = 0
        for r in range(r0, r1 + 1):
            for c in range(c0, c1 + 1):
                x = d[i, r, c]
                if not x > 0:
                    v = 0
                elif flat:
                    v = 255
                else:
                    v = int(np.float32(1.0) + np.rint(np.float32(254.0) * (far - x) / span))
                out[i, r, c] = v
                hist[i, v] += 1
                box += 1
        hist[i, 0] += h * w - box


_encode_kernel = lazy_njit(_encode_loop, error_model="numpy")   # span is never 0


def png_bytes(image: np.ndarray, level: int = 3) -> bytes:
    """Encode a (H, W) uint8 image as 8-bit grayscale PNG bytes.

    Deterministic: every row uses PNG's "Up" filter, then zlib at ``level`` with the
    run-length strategy (``Z_RLE``: the background and the Up-filtered depth are mostly runs;
    on ModelNet views it is faster than the default strategy and smaller). Any PNG reader
    decodes it (tested against Pillow).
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
    z = zlib.compressobj(level, zlib.DEFLATED, 15, 9, zlib.Z_RLE)
    idat = z.compress(raw.tobytes()) + z.flush()
    return _PNG_SIGNATURE + _chunk(b"IHDR", ihdr) + _chunk(b"IDAT", idat) + _chunk(b"IEND", b"")


_PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"


def _chunk(kind: bytes, data: bytes) -> bytes:
    return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data))


def png_decode(data: bytes) -> np.ndarray:
    """PNG bytes -> (H, W) uint8 (8-bit grayscale).

    PNGs as :func:`png_bytes` writes them (8-bit grayscale, no interlace, every row "Up")
    are decoded here directly: inflate, then a running sum down the columns (mod 256), with
    the CRC of every chunk checked; anything else goes to Pillow. Both give the same array
    (tested)."""
    fast = _decode_own_png(data)
    if fast is not None:
        return fast
    from PIL import Image

    with Image.open(io.BytesIO(data)) as im:
        if im.mode != "L":
            raise ValueError(f"expected an 8-bit grayscale PNG, got mode {im.mode}")
        return np.asarray(im, dtype=np.uint8).copy()


def _decode_own_png(data: bytes) -> np.ndarray | None:
    """The image of a PNG in :func:`png_bytes`'s layout, or None for any other PNG."""
    if not data.startswith(_PNG_SIGNATURE):
        return None
    pos, idat, size = len(_PNG_SIGNATURE), [], None
    while pos + 12 <= len(data):
        length, kind = struct.unpack(">I4s", data[pos:pos + 8])
        body = data[pos + 8:pos + 8 + length]
        if len(body) != length or struct.unpack(">I", data[pos + 8 + length:pos + 12 + length])[0] != \
                zlib.crc32(kind + body):
            return None
        if kind == b"IHDR":
            w, h, depth, colour, _, _, interlace = struct.unpack(">IIBBBBB", body)
            if (depth, colour, interlace) != (8, 0, 0):
                return None
            size = (h, w)
        elif kind == b"IDAT":
            idat.append(body)
        elif kind == b"IEND":
            break
        pos += 12 + length
    if size is None or not idat:
        return None
    h, w = size
    try:
        raw = np.frombuffer(zlib.decompress(b"".join(idat)), np.uint8)
    except zlib.error:
        return None
    if raw.size != h * (w + 1):
        return None
    raw = raw.reshape(h, w + 1)
    if not np.all(raw[:, 0] == 2):
        return None
    return np.cumsum(raw[:, 1:], axis=0, dtype=np.uint8)
