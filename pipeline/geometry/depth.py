"""The 8-bit depth encoding (the one definition used everywhere).

Background (depth 0, no hit) is 0. Foreground depth maps linearly onto 1..255
within the view's own depth range: the nearest hit is 255, the farthest 1
(``1 + round(254 * (far - d) / (far - near))``). A view whose hits all lie at
one depth is 255 wherever it hits. An empty view is all 0. This is the
per-view min-max normalization of the MORE authors.

Each view's range (:func:`depth_range`: the nearest and farthest hit, float32) is stored
beside it, so :func:`decode_depth` turns the 8-bit image back into z-depth, within half a
step of ``(far - near) / 254``.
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


def depth_range(depth: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(N, H, W) float z-depth -> ``(near, far)``, each (N,) float32: the nearest and farthest
    hit of each view, the range :func:`encode_depth` maps to 255..1 (0, 0 for an empty view)."""
    d = np.asarray(depth, dtype=np.float32).reshape(len(depth), -1)
    hit = d > 0
    any_hit = hit.any(axis=1)
    near = np.where(hit, d, np.float32(np.inf)).min(axis=1)
    far = d.max(axis=1)       # background is 0, below every hit
    return np.where(any_hit, near, 0).astype(np.float32), np.where(any_hit, far, 0).astype(np.float32)


def decode_depth(depth8: np.ndarray, near: float, far: float) -> np.ndarray:
    """The inverse of :func:`encode_depth` for one view: uint8 (H, W) and the view's range
    -> float32 z-depth (0 = background): ``far - (v - 1) * (far - near) / 254``."""
    v = np.asarray(depth8).astype(np.float32)
    z = np.float32(far) - (v - 1) * (np.float32(far) - np.float32(near)) / np.float32(254)
    return np.where(v > 0, z, 0).astype(np.float32)


def encode_depth_counts(depth: np.ndarray, ranges: bool = False):
    """:func:`encode_depth` of (N, H, W) views and each view's 256-bin histogram, in one
    compiled pass: ``(uint8 (N, H, W), int64 (N, 256))``. Identical to the numpy path.
    ``ranges``: also ``near, far``, each (N,) float32, as :func:`depth_range` gives them."""
    d = np.ascontiguousarray(depth, dtype=np.float32)
    if d.ndim != 3:
        raise ValueError(f"expected (N, H, W) depth views, got shape {d.shape}")
    out = np.zeros(d.shape, np.uint8)
    hist = np.zeros((d.shape[0], 256), np.int64)
    rng = np.zeros((d.shape[0], 2), np.float32)
    _encode_kernel()(d, out, hist, rng)
    return (out, hist, rng[:, 0].copy(), rng[:, 1].copy()) if ranges else (out, hist)


def _encode_loop(d, out, hist, rng):  # pragma: no cover - runs compiled
    """``out`` and ``rng`` preset to 0. Pass 1 finds each view's depth range (into ``rng``)
    and the rows and columns that hold hits; pass 2 encodes only that box (the rest is
    background: 0, counted at once)."""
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
        if r1 >= 0:
            rng[i, 0], rng[i, 1] = near, far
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


def png_bytes(image: np.ndarray, level: int = 3, fast: bool = False) -> bytes:
    """Encode an image as PNG bytes: (H, W) uint8 (8-bit grey), (H, W, 3) uint8 (8-bit RGB),
    (H, W, 4) uint8 (8-bit RGBA)
    or (H, W) uint16 (16-bit grey, big-endian as PNG stores it).

    Deterministic: every row uses PNG's "Up" filter, then zlib at ``level`` with the
    run-length strategy (``Z_RLE``: the background and the Up-filtered depth are mostly runs;
    on ModelNet views it is faster than the default strategy and smaller). ``fast``: deflate
    with ISA-L at its level 1 instead (the optional channels: about 6x faster than zlib here
    and smaller on these images). Any PNG reader decodes either (tested against Pillow).
    """
    im = np.asarray(image)
    return png_stack(im[None], level, fast)[0]


def png_stack(images: np.ndarray, level: int = 3, fast: bool = False) -> list[bytes]:
    """:func:`png_bytes` of each image of a stack (N, H, W) or (N, H, W, 3), the filter of
    all of them in one pass."""
    im = np.asarray(images)
    if im.dtype == np.uint16 and im.ndim == 3:
        bits, colour, data = 16, 0, np.ascontiguousarray(im, ">u2").view(np.uint8)
    elif im.dtype == np.uint8 and im.ndim == 3:
        bits, colour, data = 8, 0, np.ascontiguousarray(im)
    elif im.dtype == np.uint8 and im.ndim == 4 and im.shape[3] in (3, 4):
        bits, colour, data = 8, 2 if im.shape[3] == 3 else 6, np.ascontiguousarray(im).reshape(*im.shape[:2], -1)
    else:
        raise ValueError(f"expected (H, W) uint8 or uint16 or (H, W, 3 or 4) uint8 images, got {im.dtype} "
                         f"{im.shape[1:]}")
    n, h, w = im.shape[:3]
    raw = np.empty((n, h, data.shape[2] + 1), np.uint8)
    _up_filter_kernel()(data, raw)
    head = _PNG_SIGNATURE + _chunk(b"IHDR", struct.pack(">IIBBBBB", w, h, bits, colour, 0, 0, 0))  # no interlace
    tail = _chunk(b"IEND", b"")
    if fast:
        from isal import isal_zlib

        deflate = lambda b: isal_zlib.compress(b, 1)  # noqa: E731
    else:
        def deflate(b):
            z = zlib.compressobj(level, zlib.DEFLATED, 15, 9, zlib.Z_RLE)
            return z.compress(b) + z.flush()
    return [head + _chunk(b"IDAT", deflate(memoryview(r.reshape(-1)))) + tail for r in raw]   # no copies


def _up_filter_loop(data, raw):  # pragma: no cover - runs compiled
    """PNG's filter type Up on every row of (N, H, B) bytes: ``raw[:, :, 0] = 2``, then each
    byte minus the byte above it (mod 256); the first row as it is."""
    n, h, b = data.shape
    for i in range(n):
        for r in range(h):
            raw[i, r, 0] = 2
            if r == 0:
                for c in range(b):
                    raw[i, 0, c + 1] = data[i, 0, c]
            else:
                for c in range(b):
                    raw[i, r, c + 1] = data[i, r, c] - data[i, r - 1, c]


_up_filter_kernel = lazy_njit(_up_filter_loop)
_PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"


def _chunk(kind: bytes, data: bytes) -> bytes:
    return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data))


def png_decode(data: bytes) -> np.ndarray:
    """PNG bytes -> (H, W) uint8 (8-bit grey), (H, W, 3) uint8 (RGB), (H, W, 4) uint8 (RGBA) or
    (H, W) uint16 (16-bit grey).

    PNGs as :func:`png_bytes` writes them (no interlace, every row "Up") are decoded here
    directly: inflate, then a running sum down the columns (mod 256), with the CRC of every
    chunk checked; anything else goes to Pillow. Both give the same array (tested)."""
    fast = _decode_own_png(data)
    if fast is not None:
        return fast
    from PIL import Image

    with Image.open(io.BytesIO(data)) as im:
        if im.mode in ("I;16", "I;16B", "I"):
            return np.asarray(im).astype(np.uint16)
        if im.mode not in ("L", "RGB", "RGBA"):
            raise ValueError(f"expected a grey, RGB or RGBA PNG, got mode {im.mode}")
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
            w, h, bits, colour, _, _, interlace = struct.unpack(">IIBBBBB", body)
            if (bits, colour) not in ((8, 0), (8, 2), (8, 6), (16, 0)) or interlace:
                return None
            size, kind_ = (h, w), (bits, colour)
        elif kind == b"IDAT":
            idat.append(body)
        elif kind == b"IEND":
            break
        pos += 12 + length
    if size is None or not idat:
        return None
    h, w = size
    row = w * {(8, 0): 1, (8, 2): 3, (8, 6): 4, (16, 0): 2}[kind_]
    try:
        raw = np.frombuffer(zlib.decompress(b"".join(idat)), np.uint8)
    except zlib.error:
        return None
    if raw.size != h * (row + 1):
        return None
    raw = raw.reshape(h, row + 1)
    if not np.all(raw[:, 0] == 2):
        return None
    img = np.cumsum(raw[:, 1:], axis=0, dtype=np.uint8)
    if kind_ == (16, 0):
        return img.view(">u2").astype(np.uint16)
    if kind_ in ((8, 2), (8, 6)):
        return img.reshape(h, w, 3 if kind_ == (8, 2) else 4)
    return img
