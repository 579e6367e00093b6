"""The optional image channels of a view, beside the paper's 8-bit depth (``render.channels``).

Every channel is an image of the rig's size, in the rig's pixel convention (row 0 at the
top; :mod:`pipeline.geometry.rig`), background where the view's ray hits nothing:

* ``depth``: the paper's 8-bit depth (:mod:`pipeline.geometry.depth`), always there; the
  entropy labels are computed from it.
Rounding is half up (``floor(x + 0.5)``).

* ``metric_depth``: z-depth as uint16, ``z = value * unit`` object units (``unit`` =
  :attr:`Rig.depth16_unit`, ``far / 65535``: about 4.5e-5 on the default rig, 1/450 of a
  voxel); 0 = background.
* ``normals``: the unit normal of the triangle each pixel shows, in the object's
  (unit-cube) frame, turned to face the camera (``n . ray < 0``), as RGB
  ``round((n + 1) * 127.5)``; (0, 0, 0) = background (no unit normal encodes to it).
* ``shaded``: a grey image, Lambertian under a headlight (a light at the camera, the MVCNN
  kind): ``round(255 * (AMBIENT + (1 - AMBIENT) * cos))``, ``cos = -n . ray`` (unit ray
  from the camera through the pixel centre), 0 = background (every hit is >= 51).
* ``mask``: 255 where the ray hits the object, 0 elsewhere.
* ``rgb``: the surface's base colour, 8-bit sRGB with alpha = the mask, (N, H, W, 4): the
  textures, vertex colours and materials of the mesh, unlit or under the same headlight
  (:mod:`pipeline.geometry.color`, which defines the colour pipeline).

``normals``, ``shaded`` and ``rgb`` need the triangle behind each pixel, which only a backend that
reports it can give (:data:`TRIANGLE_CHANNELS`; the ``raster`` backend does, in the same pass
as the depth).
"""

from __future__ import annotations

import math

import numpy as np

from ..core.jit import lazy_njit
from .antialias import area_channels
from .color import Appearance, render_rgb
from .lights import lights_array, rig_lights
from .rig import Rig
from .shading import AMBIENT, face_normals, headlight

CHANNELS = ("depth", "metric_depth", "normals", "shaded", "mask", "rgb")
TRIANGLE_CHANNELS = ("normals", "shaded", "rgb")


def check_channels(channels, renderer: str, makes_ids: bool) -> tuple[str, ...]:
    """``channels`` in :data:`CHANNELS` order, or a :class:`ValueError` naming the setting:
    an unknown channel, no ``depth``, or a channel the backend ``renderer`` cannot make."""
    chosen = tuple(channels)
    unknown = [c for c in chosen if c not in CHANNELS]
    if unknown:
        raise ValueError(f"render.channels: unknown channel {', '.join(map(repr, unknown))}; "
                         f"choose from {', '.join(CHANNELS)}")
    if "depth" not in chosen:
        raise ValueError("render.channels must hold depth: the entropy labels are computed from it")
    if not makes_ids:
        cannot = [c for c in chosen if c in TRIANGLE_CHANNELS]
        if cannot:
            raise ValueError(f"render.channels: the {renderer} backend cannot make {', '.join(cannot)} (it does "
                             f"not report the triangle behind a pixel); use render.renderer: raster")
    return tuple(c for c in CHANNELS if c in chosen)


def decode_normals(image: np.ndarray) -> np.ndarray:
    """The inverse of the ``normals`` encoding: uint8 (..., 3) -> float (..., 3) unit vectors
    (0 at the background)."""
    im = np.asarray(image)
    n = im.astype(np.float64) / 127.5 - 1.0
    length = np.linalg.norm(n, axis=-1, keepdims=True)
    return np.where(im.any(axis=-1, keepdims=True), n / np.maximum(length, 1e-12), 0.0)


def render_channels(depth: np.ndarray, ids: np.ndarray | None, vertices: np.ndarray, faces: np.ndarray,
                    rig: Rig, channels: tuple[str, ...], views=None, appearance=None,
                    rgb_shading: str = "none", antialias: bool = True, behind=None) -> dict[str, np.ndarray]:
    """Every channel of ``channels`` but ``depth``, from one render of the normalized mesh:
    z-depth (N, H, W) of views ``views`` of ``rig`` (default: all, in order) and the triangle
    behind each pixel, (N, H, W) int32, -1 for none (None if no channel needs it). One
    compiled pass over the pixels: uint16 ``metric_depth``, uint8 (N, H, W, 3) ``normals``,
    uint8 ``shaded`` and ``mask``, as the module docstring defines them; ``rgb`` (N, H, W, 4)
    from the mesh's ``appearance`` (None: no colour) lit by ``rgb_shading``, a checked setting of
    :mod:`pipeline.geometry.lights` (:func:`pipeline.geometry.color.render_rgb`); ``shaded``
    is the headlight's whatever ``rgb_shading`` says. ``antialias``: ``rgb`` and ``shaded`` are
    area averages (:mod:`pipeline.geometry.antialias`), else one sample at the pixel centre
    like the others. The face normals are computed once, for every channel that needs them.
    ``behind``: the opaque triangle behind each pixel, for ``BLEND`` surfaces
    (:func:`~pipeline.geometry.color.render_rgb`)."""
    need_ids = any(c in channels for c in TRIANGLE_CHANNELS)
    if need_ids and ids is None:
        raise ValueError(f"{', '.join(c for c in channels if c in TRIANGLE_CHANNELS)} need the triangle ids")
    fn = face_normals(vertices, faces) if need_ids else np.zeros((0, 3))
    poses = rig.poses() if views is None else rig.poses()[list(views)]
    extra = {}
    lights = rig_lights(rgb_shading) if "rgb" in channels else None
    if "rgb" in channels and "shaded" in channels and antialias and lights is None:   # one pass for both
        look = appearance or Appearance.plain()
        extra["rgb"], extra["shaded"] = area_channels(ids, depth, vertices, faces, fn, look, rig, poses,
                                                      rgb_shading == "headlight" or not look.colored, True, True,
                                                      behind=behind)
    elif "rgb" in channels:
        extra["rgb"] = render_rgb(depth, ids, vertices, faces, appearance or Appearance.plain(), rig,
                                  rgb_shading, views, antialias=antialias, normals=fn, behind=behind)
    if "shaded" in channels and antialias and "shaded" not in extra and "rgb" in channels:
        # under a light rig: the headlight's shaded of the unlit build's pass (the same edges), byte for byte
        extra["shaded"] = area_channels(ids, depth, vertices, faces, fn, appearance or Appearance.plain(), rig,
                                        poses, True, False, True, behind=behind)[1]
    if "shaded" in channels and antialias and "shaded" not in extra:
        extra["shaded"] = area_channels(ids, depth, vertices, faces, fn, Appearance.plain(), rig, poses, True,
                                        False, True)[1]
    want = [c for c in channels if c not in ("depth", *extra)]
    if not want:
        return {c: extra[c] for c in channels if c in extra}
    d = np.ascontiguousarray(depth, np.float32)
    n, h, w = d.shape
    fx, fy, cx, cy = rig.intrinsics()
    out = {c: np.zeros((n, h, w, 3) if c == "normals" else (n, h, w),
                       np.uint16 if c == "metric_depth" else np.uint8) for c in want}
    none = np.zeros((0, 0, 0), np.uint8)
    tri = any(c in want for c in TRIANGLE_CHANNELS)
    _channels_kernel()(d, np.ascontiguousarray(ids if tri else np.zeros((0, 0, 0), np.int32), np.int32),
                       fn if tri else np.zeros((0, 3)),
                       np.ascontiguousarray(poses[:, :3, :3]), float(fx), float(fy), float(cx), float(cy),
                       rig.projection == "perspective", float(rig.depth16_unit),
                       out.get("metric_depth", np.zeros((0, 0, 0), np.uint16)),
                       out.get("normals", np.zeros((0, 0, 0, 3), np.uint8)), out.get("shaded", none),
                       out.get("mask", none))
    out.update(extra)
    return {c: out[c] for c in channels if c in out}


def _channels_loop(d, ids, fn, rot, fx, fy, cx, cy, perspective, unit, metric, normals, shaded,
                   mask):  # pragma: no cover - runs compiled
    """Each hit pixel (d > 0) of each view: the metric depth, the normal of its triangle turned
    to the camera (against the unit ray through the pixel centre), its headlight shade and the
    mask; an output of size 0 is not wanted. Every value rounded is >= 0, so ``int(x + 0.5)``
    is ``floor(x + 0.5)``."""
    n, h, w = d.shape
    want_m, want_n, want_s, want_k = metric.size > 0, normals.size > 0, shaded.size > 0, mask.size > 0
    want_tri = want_n or want_s
    for v in range(n):
        # the ray through pixel (r, c), unnormalized: o + c * dc + r * dr (world frame)
        if perspective:
            ox = (0.5 - cx) / fx * rot[v, 0, 0] - (0.5 - cy) / fy * rot[v, 0, 1] - rot[v, 0, 2]
            oy = (0.5 - cx) / fx * rot[v, 1, 0] - (0.5 - cy) / fy * rot[v, 1, 1] - rot[v, 1, 2]
            oz = (0.5 - cx) / fx * rot[v, 2, 0] - (0.5 - cy) / fy * rot[v, 2, 1] - rot[v, 2, 2]
            dcx, dcy, dcz = rot[v, 0, 0] / fx, rot[v, 1, 0] / fx, rot[v, 2, 0] / fx
            drx, dry, drz = -rot[v, 0, 1] / fy, -rot[v, 1, 1] / fy, -rot[v, 2, 1] / fy
        else:
            ox, oy, oz = -rot[v, 0, 2], -rot[v, 1, 2], -rot[v, 2, 2]
            dcx = dcy = dcz = drx = dry = drz = 0.0
        for r in range(h):
            for c in range(w):
                z = d[v, r, c]
                if not z > 0:
                    continue
                if want_m:
                    metric[v, r, c] = min(int(np.float64(z) / unit + 0.5), 65535)
                if want_k:
                    mask[v, r, c] = 255
                if not want_tri:
                    continue
                rx, ry, rz = ox + c * dcx + r * drx, oy + c * dcy + r * dry, oz + c * dcz + r * drz
                t = ids[v, r, c]
                nx, ny, nz = fn[t, 0], fn[t, 1], fn[t, 2]
                dot = (nx * rx + ny * ry + nz * rz) / math.sqrt(rx * rx + ry * ry + rz * rz)
                if dot > 0:
                    nx, ny, nz, dot = -nx, -ny, -nz, -dot
                if want_n:
                    normals[v, r, c, 0] = int((nx + 1.0) * 127.5 + 0.5)
                    normals[v, r, c, 1] = int((ny + 1.0) * 127.5 + 0.5)
                    normals[v, r, c, 2] = int((nz + 1.0) * 127.5 + 0.5)
                if want_s:
                    shaded[v, r, c] = int(255.0 * headlight(dot) + 0.5)


_channels_kernel = lazy_njit(_channels_loop, helpers=(headlight,), error_model="numpy")   # every division is guarded
