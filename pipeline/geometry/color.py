"""The ``rgb`` channel: the surface's base colour behind each pixel (docs/conventions.md "Colour").

A mesh's colour is an :class:`Appearance`: per-corner base colours (vertex colours, face
colours or a material's flat colour, times the material's colour factor), per-corner UVs
and, per triangle, the texture it samples (or none). The colour pipeline:

1. Textures and vertex colours are stored as 8-bit sRGB (as files hold them) and decoded to
   linear light with the sRGB transfer function (:func:`srgb_to_linear`) texel by texel,
   before any filtering; colour factors (glTF ``baseColorFactor``, MTL ``Kd``) are linear.
2. Each pixel's surface point is the ray through the pixel centre at the rendered depth; its
   barycentric coordinates in the triangle behind the pixel (in 3D: perspective-correct)
   interpolate the corner colours and the UVs.
3. The texture is sampled bilinearly at the UV, texel centres at ``((i + 0.5) / W, 1 - (j + 0.5) / H)``
   (v = 0 at the bottom row of the image, as trimesh gives every format's UVs), with the
   material's wrap modes (:data:`WRAPS`); base colour = corner colour × texel.
4. ``shading``: ``none`` leaves the base colour (the albedo, under even light);
   ``headlight`` multiplies it, in linear light, by the ``shaded`` channel's Lambertian term
   ``AMBIENT + (1 - AMBIENT) cos`` (:mod:`pipeline.geometry.channels`); a light rig
   (``four-suns`` or a list of lights, :mod:`pipeline.geometry.lights`) lights it through the
   glTF metallic-roughness BRDF (:mod:`pipeline.geometry.brdf`), area-averaged only.
5. The result is encoded back to 8-bit sRGB (:func:`linear_to_srgb8`, rounded half up) as
   RGBA, alpha 255 where the ray hits the object and (0, 0, 0, 0) elsewhere.

A mesh with no colour at all (no vertex, face or material colour, no texture: every
ModelNet OFF) gets :data:`DEFAULT_COLOR` and is always lit by the headlight, whatever
``shading`` says: unlit, it would be a flat silhouette.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from ..core.jit import lazy_njit
from .antialias import area_channels
from .attributes import point_colour, point_uv
from .lights import NAMES, check_shading, lights_array, rig_lights
from .shading import face_normals, headlight
from .srgb import ENCODE_FROM, ENCODE_START, SRGB8_TO_LINEAR, encode8, linear_to_srgb8, srgb_to_linear  # noqa: F401
from .texture import corners, wrap_index

SHADINGS = NAMES   # render.rgb_shading's names (pipeline.geometry.lights); a list of lights is one too
WRAPS = ("repeat", "clamp", "mirror")   # glTF's REPEAT (10497), CLAMP_TO_EDGE (33071), MIRRORED_REPEAT (33648)
GL_WRAPS = {10497: 0, 33071: 1, 33648: 2}
DEFAULT_COLOR = (0.8, 0.8, 0.8)         # linear RGB of a mesh without colour (sRGB 231)


ALPHA_MODES = ("opaque", "mask", "blend")   # glTF's alphaMode: OPAQUE, MASK, BLEND (face_mode values 0, 1, 2)


@dataclass
class Appearance:
    """The base colour of a triangle mesh with F faces, as arrays.

    ``colors`` (C, 3) float32 linear RGB; ``color_index`` (F, 3) int32: each corner's row of
    ``colors`` (empty (0, 3): every pixel is ``colors[0]``); ``alphas`` (C,) float32 the rows'
    alpha (factor alpha × ``COLOR_0`` alpha; empty: 1). ``uvs`` (U, 2) float32 and
    ``uv_index`` (F, 3) int32 (empty: no UVs). ``face_texture`` (F,) int32: the texture of
    each face, -1 none (empty: none at all). ``face_mode`` (F,) int8: each face's alpha mode,
    an index of :data:`ALPHA_MODES`, and ``cutoff`` (F,) float32 its ``MASK`` cutoff (both
    empty: every face opaque). ``textures``: (H, W, 4) uint8 images, sRGB colour and linear
    alpha; ``wraps``: their ``(wrap_s, wrap_t)`` as indices of :data:`WRAPS`. ``colored``:
    whether the source had any colour (else :data:`DEFAULT_COLOR`, lit by the headlight).
    ``fallbacks``: the material files that could not be used (``"texture wood.png: not found
    beside the mesh"``), whose surfaces have the default material.

    What a light rig reads (:mod:`pipeline.geometry.lights`; none of it changes the unlit
    colour): ``normals`` (M, 3) float32 unit shading normals and ``normal_index`` (F, 3) int32
    each corner's row (both empty: the face normals, flat facets); ``metallic`` and
    ``roughness`` (F,) float32 per face (empty: :data:`~pipeline.geometry.brdf.DEFAULT_METALLIC`,
    :data:`~pipeline.geometry.brdf.DEFAULT_ROUGHNESS`); ``emissive`` (F, 3) float32 linear
    radiance added unlit (empty: none); ``maps`` (F, 3) int32 each face's
    ``metallicRoughnessTexture``, ``normalTexture`` and ``emissiveTexture`` (indices of
    ``textures``, -1 none; empty: none at all), sampled at the same UVs, and ``normal_scale``
    (F,) float32 the normal texture's ``scale`` (empty: 1); ``tangents`` (T, 4) float32 the
    file's unit tangents (glTF ``TANGENT``: xyz and the bitangent's sign w) and
    ``tangent_index`` (F, 3) int32 each corner's row (-1: none; both empty: every normal map in
    the tangent frame from the UVs); ``linear``: the indices of the
    textures that hold linear data (metallic-roughness, normals), not sRGB colour; ``unread``:
    what of the material files nothing reads (``"MTL Ks"``, ``"extension KHR_materials_sheen"``),
    named in the object's record.
    """

    colors: np.ndarray
    color_index: np.ndarray = field(default_factory=lambda: np.zeros((0, 3), np.int32))
    uvs: np.ndarray = field(default_factory=lambda: np.zeros((0, 2), np.float32))
    uv_index: np.ndarray = field(default_factory=lambda: np.zeros((0, 3), np.int32))
    face_texture: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int32))
    textures: tuple = ()
    wraps: tuple = ()
    colored: bool = True
    alphas: np.ndarray = field(default_factory=lambda: np.zeros(0, np.float32))
    face_mode: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int8))
    cutoff: np.ndarray = field(default_factory=lambda: np.zeros(0, np.float32))
    fallbacks: tuple = ()
    normals: np.ndarray = field(default_factory=lambda: np.zeros((0, 3), np.float32))
    normal_index: np.ndarray = field(default_factory=lambda: np.zeros((0, 3), np.int32))
    metallic: np.ndarray = field(default_factory=lambda: np.zeros(0, np.float32))
    roughness: np.ndarray = field(default_factory=lambda: np.zeros(0, np.float32))
    emissive: np.ndarray = field(default_factory=lambda: np.zeros((0, 3), np.float32))
    maps: np.ndarray = field(default_factory=lambda: np.zeros((0, 3), np.int32))
    normal_scale: np.ndarray = field(default_factory=lambda: np.zeros(0, np.float32))
    tangents: np.ndarray = field(default_factory=lambda: np.zeros((0, 4), np.float32))
    tangent_index: np.ndarray = field(default_factory=lambda: np.zeros((0, 3), np.int32))
    linear: tuple = ()
    unread: tuple = ()

    def __post_init__(self):
        self.textures = tuple(rgba(t) for t in self.textures)

    @classmethod
    def plain(cls) -> "Appearance":
        """A mesh without colour: :data:`DEFAULT_COLOR` everywhere."""
        return cls(colors=np.array([DEFAULT_COLOR], np.float32), colored=False)

    def blends(self) -> bool:
        """Whether any face is ``BLEND``."""
        return bool(len(self.face_mode) and (self.face_mode == 2).any())

    def cutout(self) -> tuple | None:
        """The rasterizer's alpha test of the ``MASK`` faces (:func:`pipeline.geometry.raster.rasterize`):
        ``(cutoff (F,) (-1: not cut), corner UVs (F, 6), corner alphas (F, 3), texture (F,),
        RGBA bytes, (T, 3) offset, height, width)``, or None when no face is ``MASK``."""
        if not len(self.face_mode) or not (self.face_mode == 1).any():
            return None
        n = len(self.face_mode)
        cut = np.where(self.face_mode == 1, self.cutoff, -1.0).astype(np.float64)
        cuv = (self.uvs[self.uv_index].reshape(n, 6).astype(np.float64) if len(self.uv_index)
               else np.zeros((n, 6)))
        rows = self.color_index if len(self.color_index) else np.zeros((n, 3), np.int64)
        calpha = (self.alphas[rows] if len(self.alphas) else np.ones((n, 3))).astype(np.float64)
        tex = (self.face_texture if len(self.face_texture) else np.full(n, -1)).astype(np.int64)
        texels, meta = self.packed_textures()
        return (cut, cuv, calpha, tex, texels, np.ascontiguousarray(meta[:, :3]))

    def packed_textures(self) -> tuple[np.ndarray, np.ndarray]:
        """``(texels, meta)``: every texture's RGBA bytes in one flat uint8 array, and (T, 5)
        int64 rows ``offset, height, width, wrap_s, wrap_t`` (the kernel's layout)."""
        meta = np.zeros((len(self.textures), 5), np.int64)
        offset = 0
        for i, (tex, wrap) in enumerate(zip(self.textures, self.wraps)):
            h, w = tex.shape[:2]
            meta[i] = offset, h, w, wrap[0], wrap[1]
            offset += h * w * 4
        texels = (np.concatenate([np.ascontiguousarray(t, np.uint8).reshape(-1) for t in self.textures])
                  if self.textures else np.zeros(0, np.uint8))
        return texels, meta


def rgba(texture: np.ndarray) -> np.ndarray:
    """(H, W, 4) uint8 of an (H, W, 3) or (H, W, 4) uint8 texture (alpha 255 when it has none)."""
    t = np.ascontiguousarray(texture, np.uint8)
    if t.ndim == 3 and t.shape[2] == 4:
        return t
    return np.ascontiguousarray(np.dstack([t[..., :3], np.full(t.shape[:2], 255, np.uint8)]))


def render_rgb(depth: np.ndarray, ids: np.ndarray, vertices: np.ndarray, faces: np.ndarray,
               appearance: Appearance, rig, shading: str = "none", views=None, antialias: bool = True,
               normals: np.ndarray | None = None, behind: np.ndarray | None = None) -> np.ndarray:
    """(N, H, W, 4) uint8 sRGB + alpha: the ``rgb`` channel of views ``views`` of ``rig``
    (default: all), from their z-depth (N, H, W) and the triangle behind each pixel (N, H, W)
    int32 (-1: none) of the normalized mesh ``vertices`` (V, 3), ``faces`` (F, 3); the colour
    pipeline of the module docstring. ``antialias``: each pixel the area average of what it
    sees, alpha its coverage (:mod:`pipeline.geometry.antialias`); False: one sample at the
    pixel centre, the texture bilinear there, alpha the mask. ``normals``: the mesh's
    :func:`~pipeline.geometry.shading.face_normals`, when the caller has them. ``behind``: the
    opaque triangle behind each pixel (the raster without the ``BLEND`` faces), which ``BLEND``
    surfaces are composited over (antialiased only; None: over the background)."""
    shading = check_shading(shading, "rgb shading")
    lights = rig_lights(shading)
    if lights is not None and not antialias:
        raise ValueError("a light rig (rgb shading other than none or headlight) needs the area-averaged pass: "
                         "render.antialias: true")
    poses = rig.poses() if views is None else rig.poses()[list(views)]
    lit = shading == "headlight" or not appearance.colored
    if normals is None and (lit or antialias):
        normals = face_normals(vertices, faces)
    if antialias:
        return area_channels(ids, depth, vertices, faces, normals, appearance, rig, poses, lit, True, False,
                             behind=behind, lights=None if lights is None else lights_array(lights))[0]
    d = np.ascontiguousarray(depth, np.float32)
    n, h, w = d.shape
    fx, fy, cx, cy = rig.intrinsics()
    texels, meta = appearance.packed_textures()
    out = np.zeros((n, h, w, 4), np.uint8)
    ids = np.ascontiguousarray(ids, np.int32)
    slot, bary = barycentric_rows(vertices, faces, ids)
    _rgb_kernel()(d, ids, slot, bary, normals if lit else np.zeros((0, 3)),
                  np.ascontiguousarray(poses[:, :3, :3]), np.ascontiguousarray(poses[:, :3, 3]),
                  float(fx), float(fy), float(cx), float(cy), rig.projection == "perspective",
                  np.ascontiguousarray(appearance.colors, np.float32),
                  np.ascontiguousarray(appearance.color_index, np.int32),
                  np.ascontiguousarray(appearance.uvs, np.float32), np.ascontiguousarray(appearance.uv_index, np.int32),
                  np.ascontiguousarray(appearance.face_texture, np.int32), texels, meta, SRGB8_TO_LINEAR,
                  ENCODE_START, ENCODE_FROM, lit, out)
    return out


def barycentric_rows(vertices: np.ndarray, faces: np.ndarray, ids: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """For the triangles that ``ids`` shows: ``slot`` (F,) int32, each triangle's row (-1: not
    shown), and ``rows`` (S, 9) float64: the corner ``a`` and the two vectors ``m1``, ``m2``
    with ``w1 = m1 . (p - a)``, ``w2 = m2 . (p - a)`` the barycentric weights of corners b, c
    for a point p on the triangle's plane (the least-squares solution; 0 for a degenerate one)."""
    v, f = np.asarray(vertices, np.float64), np.asarray(faces, np.int64)
    shown = np.flatnonzero(np.bincount(ids[ids >= 0], minlength=len(f)))
    slot = np.full(len(f), -1, np.int32)
    slot[shown] = np.arange(len(shown), dtype=np.int32)
    a = v[f[shown, 0]]
    e0, e1 = v[f[shown, 1]] - a, v[f[shown, 2]] - a
    d00, d01, d11 = (e0 * e0).sum(1), (e0 * e1).sum(1), (e1 * e1).sum(1)
    den = d00 * d11 - d01 * d01
    inv = np.divide(1.0, den, out=np.zeros_like(den), where=den > 0)[:, None]
    rows = np.hstack([a, (d11[:, None] * e0 - d01[:, None] * e1) * inv, (d00[:, None] * e1 - d01[:, None] * e0) * inv])
    return slot, np.ascontiguousarray(rows)


def rgb_agreement(ours: np.ndarray, reference: np.ndarray, edge: int = 1) -> dict:
    """How two (N, H, W, 4) RGBA renders of the same views agree: ``mae`` (mean absolute
    difference, 8-bit units, over R, G, B) and ``within8`` (the fraction of pixels whose three
    differences are all <= 8) on the pixels ``edge`` pixels inside both silhouettes (alpha
    255; a multisampled edge pixel has less), and ``mask``: the fraction of pixels where both
    say object or both say background, of those the reference covers fully or not at all."""
    from scipy import ndimage

    a, b = np.asarray(ours), np.asarray(reference)
    both = (a[..., 3] == 255) & (b[..., 3] == 255)
    inner = np.stack([ndimage.binary_erosion(m, iterations=edge) if edge else m for m in both])
    diff = np.abs(a[..., :3].astype(np.int16) - b[..., :3].astype(np.int16))[inner]
    sure = (b[..., 3] == 0) | (b[..., 3] == 255)
    same = ((a[..., 3] > 0) == (b[..., 3] > 0))[sure]
    return {"mae": float(diff.mean()) if diff.size else 0.0,
            "within8": float((diff.max(axis=1) <= 8).mean()) if diff.size else 1.0,
            "mask": float(same.mean()), "pixels": int(inner.sum())}


def _rgb_loop(d, ids, slot, bary, fn, rot, centre, fx, fy, cx, cy, perspective, colors, color_index, uvs,
              uv_index, face_texture, texels, meta, lut, start, threshold, lit,
              out):  # pragma: no cover - runs compiled
    n, h, w = d.shape
    has_uv, has_tex = uv_index.shape[0] > 0, face_texture.shape[0] > 0
    for v in range(n):
        # the view's camera in locals (the compiler cannot tell that the output does not alias it)
        r00, r01, r02, r10, r11, r12 = rot[v, 0, 0], rot[v, 0, 1], rot[v, 0, 2], rot[v, 1, 0], rot[v, 1, 1], rot[v, 1, 2]
        r20, r21, r22 = rot[v, 2, 0], rot[v, 2, 1], rot[v, 2, 2]
        ox, oy, oz = centre[v, 0], centre[v, 1], centre[v, 2]
        for r in range(h):
            for c in range(w):
                z = np.float64(d[v, r, c])
                t = ids[v, r, c]
                if not z > 0 or t < 0:
                    continue
                # the camera-frame point (x, y, -z) on the ray through the pixel centre, then the world's
                if perspective:
                    x, y = (c + 0.5 - cx) / fx * z, -(r + 0.5 - cy) / fy * z
                else:
                    x, y = (c + 0.5 - cx) / fx, -(r + 0.5 - cy) / fy
                px = r00 * x + r01 * y - r02 * z + ox
                py = r10 * x + r11 * y - r12 * z + oy
                pz = r20 * x + r21 * y - r22 * z + oz
                # barycentric coordinates of the point in its triangle (3D: perspective-correct)
                b = bary[slot[t]]
                qx, qy, qz = px - b[0], py - b[1], pz - b[2]
                w1 = min(max(b[3] * qx + b[4] * qy + b[5] * qz, 0.0), 1.0)
                w2 = min(max(b[6] * qx + b[7] * qy + b[8] * qz, 0.0), 1.0 - w1)
                w0 = 1.0 - w1 - w2
                cr, cg, cb = point_colour(t, w0, w1, w2, colors, color_index)
                k = face_texture[t] if has_tex else -1
                if k >= 0 and has_uv:
                    u, vv = point_uv(t, w0, w1, w2, uvs, uv_index)
                    off, th, tw, ws, wt = meta[k, 0], meta[k, 1], meta[k, 2], meta[k, 3], meta[k, 4]
                    p00, p01, p10, p11, ax, ay = corners(off, th, tw, ws, wt, u, vv)
                    tr = (1 - ay) * ((1 - ax) * lut[texels[p00]] + ax * lut[texels[p01]]) + \
                        ay * ((1 - ax) * lut[texels[p10]] + ax * lut[texels[p11]])
                    tg = (1 - ay) * ((1 - ax) * lut[texels[p00 + 1]] + ax * lut[texels[p01 + 1]]) + \
                        ay * ((1 - ax) * lut[texels[p10 + 1]] + ax * lut[texels[p11 + 1]])
                    tb = (1 - ay) * ((1 - ax) * lut[texels[p00 + 2]] + ax * lut[texels[p01 + 2]]) + \
                        ay * ((1 - ax) * lut[texels[p10 + 2]] + ax * lut[texels[p11 + 2]])
                    cr, cg, cb = cr * tr, cg * tg, cb * tb
                if lit:
                    # the shaded channel's term: the unit ray from the camera through the pixel centre
                    rx, ry, rz = px - ox, py - oy, pz - oz
                    if not perspective:
                        rx, ry, rz = -r02, -r12, -r22
                    s = headlight((fn[t, 0] * rx + fn[t, 1] * ry + fn[t, 2] * rz) / math.sqrt(rx * rx + ry * ry + rz * rz))
                    cr, cg, cb = cr * s, cg * s, cb * s
                out[v, r, c, 0] = encode8(cr, start, threshold)
                out[v, r, c, 1] = encode8(cg, start, threshold)
                out[v, r, c, 2] = encode8(cb, start, threshold)
                out[v, r, c, 3] = 255


_rgb_kernel = lazy_njit(_rgb_loop, helpers=(headlight, wrap_index, corners, encode8, point_colour, point_uv),
                        inline=(corners, point_colour, point_uv),
                        error_model="numpy")
