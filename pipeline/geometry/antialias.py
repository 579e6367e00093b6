"""Area-averaged ``rgb`` and ``shaded``: each pixel the average of what its square sees.

The default (``render.antialias: true``; docs/conventions.md "Colour"). The geometric
channels (depth, metric depth, normals, mask) stay one sample at the pixel centre; these two
image channels are, per pixel:

* **inside a surface** (the pixel and its 8 neighbours see one surface patch,
  :func:`surface_patches`: triangles joined across edges along which colour, texture
  coordinates, texture and alpha mode continue; with no occlusion between neighbour
  centres, :func:`_continuous`: depths within ``DEPTH_STEP``, or one centre's depth within
  ``DEPTH_STEP`` of the other triangle's plane; and, lit, at a shade within 1/510 of it):
  one sample at the pixel centre, its texture filtered over the pixel's footprint
  (:func:`pipeline.geometry.texture.filtered`: the box average over the footprint);
* **where only colour changes** (a crease under the headlight, a texture seam, a material
  border: every neighbour centre sees the surface without an occlusion): the exact area of
  the pixel square each candidate triangle covers (:func:`_square_clip`), of the candidates
  whose part lies within ``DEPTH_STEP`` of the depths the 3×3 neighbourhood's centres see,
  taken when the areas add up to the whole square (the triangles tile it: nothing overlaps,
  nothing is missing), else the samples below;
* **where an edge crosses** (a silhouette, an occlusion, a cut-out): ``SAMPLES × SAMPLES``
  samples on a regular grid inside the pixel square, each the nearest candidate that covers
  it and passes its ``MASK`` alpha test; a sample none covers is background.

The candidates of an edge pixel are every triangle whose part in the pixel's row of the
screen reaches its square, whether or not a pixel centre sees it, less all but the first of
coincident triangles (the same three corners) and, where all of the 3×3 neighbourhood's
centres hit, the triangles whose plane lies everywhere on the square more than
``DEPTH_STEP`` behind the farthest of their depths.

The pass runs in a rasterizer's order, one kernel a step, per view:

1. **classify** (:func:`_mark_edges`): each pixel interior, colour edge or geometry edge;
2. **interior** (:func:`_shade_interior`): the one sample of each interior pixel;
3. **rasterize** (:func:`_rasterize_edges`): every candidate triangle walks the edge pixels
   its screen rows reach, once per view: its coverage of each pixel's 64 samples is a bit mask
   (``uint64``, row by row from the spans its three edges leave), kept per pixel as
   *fragments*, (triangle, mask) with disjoint masks; where a new mask overlaps a kept one,
   the nearer plane takes the shared samples (the whole overlap at once where one plane is
   nearer over the whole square, else sample by sample). At colour-edge pixels it also clips
   the square exactly (:func:`_square_clip`) while the parts do not overlap;
4. **resolve** (:func:`_resolve_edges`): each triangle that covers part of an edge pixel is
   shaded once, at the centroid of its part (of its samples, or of its clipped polygon), with
   the pixel's footprint scaled by the square root of its share of the square (so that a
   texture atlas's neighbouring islands stay out); the pixel is their average weighted by
   area (sample count), in linear light.

``rgb``: colour = the average over the covered part (straight alpha, as PNG stores it),
alpha = ``round(255 * covered share of the square)``. ``shaded``: ``round(255 * the
area-weighted sum of the shades)``, the grey over a black background.

All in screen space: a triangle's corners are projected with the rig's intrinsics (pixel
(row, col) centre at screen ``(col, row)``), its screen barycentrics are linear there, and
``1 / z`` (perspective) or ``z`` (orthographic) with them; the perspective-correct barycentric
weights of a point are ``λ_i q_i / Σ λ_j q_j`` (``q = 1 / z``). The kernels take their inputs
as named bundles (:class:`Camera`, :class:`Mesh`, :class:`Look`, :class:`Frame`,
:class:`Target`), so that a step's signature names what it reads.
"""

from __future__ import annotations

import math
from collections import namedtuple

import numpy as np

from ..core.jit import lazy_njit
from . import texture
from .attributes import point_alpha, point_colour, point_uv
from .brdf import DEFAULT_METALLIC, DEFAULT_ROUGHNESS, MIN_ROUGHNESS, lit_radiance
from .coverage import (COLOUR_EDGE, DEPTH_STEP, GEOMETRY_EDGE, MAX_PARTS, SAMPLES, TILES, Edges, Fragments,  # noqa: F401
                       Grid, Parts, _add_part, _alpha_test, _clip_span, _edges_by_y, _merge, _rasterize_edges,
                       _relative, _square_clip, _strip_span, sample_grid)
from .screen import (Camera, Points, _coefficients, _depth_at, _pixel_ray, _project, _q_plane, _ray_steps,  # noqa: F401
                     _screen_points, _weights)
from .shading import headlight
from .srgb import ENCODE_FROM, ENCODE_START, encode8
from .texture import HELPERS, filtered

STEPS = ("classify", "interior", "rasterize", "exact", "resolve")   # the kernel's steps, in order (``upto``)
LIGHT_SAMPLES, MAX_LIGHT_SAMPLES = 4, 16   # a highlight narrower than a pixel: its light over 4² to 16² points
                                            # (a normal-mapped face: over 4² at least)
SPECULAR_STEP = 0.004                       # ... where its GGX term bends by more than this across the pixel

Mesh = namedtuple("Mesh", "v f patch distinct normals")
Mesh.__doc__ = """The normalized mesh: ``v`` (V, 3), ``f`` (F, 3) int64, each face's surface
``patch`` (F,) int64 (:func:`surface_patches`), ``distinct`` (F,) bool (False: a coincident
copy of an earlier face), unit face ``normals`` (F, 3)."""
Look = namedtuple("Look", "colors color_index alphas uvs uv_index face_texture face_mode cutoff texels levels meta "
                         "sums snormals snormal_index metallic roughness emissive maps normal_scale tangents vtangents "
                         "vtangent_index spread lights")
Look.__doc__ = """An :class:`~pipeline.geometry.color.Appearance` as arrays (empty where it has
none) with its textures packed (:func:`pipeline.geometry.texture.pack_pyramids`), each face's
``tangents`` (F, 6) ``dP/du, dP/dv`` (:func:`face_tangents`; (0, 6) without a normal map), the
file's vertex tangents ``vtangents`` (T, 4) and their corners' rows ``vtangent_index`` (F, 3)
(:attr:`~pipeline.geometry.color.Appearance.tangents`; empty: none), the
angle ``spread`` (F,) its corner normals make at most with their mean (:func:`normal_spread`;
(0,) without corner normals or a rig) and
the ``lights`` (L, 6) of a light rig (:func:`pipeline.geometry.lights.lights_array`; (0, 6): none)."""
Frame = namedtuple("Frame", "ids depth behind")
Frame.__doc__ = """The rasterizer's output: ``ids`` (N, H, W) int32 the triangle behind each
pixel centre (-1: none), ``depth`` (N, H, W) float32, ``behind`` (N, H, W) int32 the opaque
triangle behind each centre where the mesh has ``BLEND`` faces (else (0, 0, 0))."""
Target = namedtuple("Target", "rgb shaded start threshold counts")
Target.__doc__ = """The outputs, ``rgb`` (N, H, W, 4) and ``shaded`` (N, H, W) uint8 ((0, ...)
when not wanted), the sRGB encoder's tables (:func:`pipeline.geometry.srgb.encode8`) and
``counts`` (4,) int64 summed over the views: pixels hit, edge pixels, colour-edge pixels,
colour-edge pixels whose exact parts tile the square (:func:`pixel_kinds`)."""
def edge_neighbours(faces: np.ndarray) -> np.ndarray:
    """(F, 3) int32: the triangle across each edge (edge ``e`` joins corners ``e`` and
    ``(e + 1) % 3``) sharing both corner indices (give the faces by vertex position to join
    split vertices), -1 for none (a border, or an edge of more
    than two triangles: its first other one)."""
    f = np.asarray(faces, np.int64)
    n = len(f)
    a = f[:, [0, 1, 2]].reshape(-1)
    b = f[:, [1, 2, 0]].reshape(-1)
    lo, hi = np.minimum(a, b), np.maximum(a, b)
    key = lo * (int(f.max(initial=0)) + 1) + hi
    order = np.argsort(key, kind="stable")
    k = key[order]
    same = np.flatnonzero(k[1:] == k[:-1])
    out = np.full(3 * n, -1, np.int64)
    first, second = order[same], order[same + 1]
    out[first] = second // 3
    out[second] = first // 3
    return out.reshape(n, 3).astype(np.int32)


def surface_patches(faces: np.ndarray, weld: np.ndarray, adjacent: np.ndarray, look,
                    rig: bool = False) -> np.ndarray:
    """(F,) int64: the patch of each triangle, the connected parts of the mesh whose colour is
    continuous: triangles joined across an edge (``adjacent``, by vertex position ``weld``)
    with the same texture and alpha mode and the same colour and texture coordinates at both
    corners of the edge (a UV seam, a material border or a crease of face colours splits them).
    Under a light rig (``rig``) the material must be the same too, and the
    shading normal continue where the mesh has corner normals (``look.normal_index``: the same
    at both corners); a mesh of flat facets is split at its creases pixel by pixel instead
    (:func:`_joined`)."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    f = np.asarray(faces, np.int64)
    n = len(f)
    t = np.repeat(np.arange(n), 3)
    e = np.tile(np.arange(3), n)
    q = adjacent.reshape(-1).astype(np.int64)
    ok = q >= 0
    t, e, q = t[ok], e[ok], q[ok]
    per_faces = [look.face_texture, look.face_mode]
    if rig:
        per_faces += [look.metallic, look.roughness, *(np.asarray(look.emissive).T if len(look.emissive) else ())]
    for per_face in per_faces:
        if len(per_face):
            keep = np.asarray(per_face)[t] == np.asarray(per_face)[q]
            t, e, q = t[keep], e[keep], q[keep]
    wq = weld[f[q]]                                   # (E, 3) the neighbour's corners by position
    sampled = np.asarray(look.face_texture) >= 0 if len(look.face_texture) else np.zeros(n, bool)
    if rig and len(look.maps):
        sampled = sampled | (np.asarray(look.maps) >= 0).any(axis=1)
        per_faces += list(np.asarray(look.maps).T) + ([look.normal_scale] if len(look.normal_scale) else [])
    for step in (0, 1):
        corner = (e + step) % 3
        at = f[t, corner]
        j = np.argmax(wq == weld[at][:, None], axis=1)
        same = np.ones(len(t), bool)
        pairs = [(look.color_index, look.colors), (look.uv_index, look.uvs)]
        if rig:
            pairs.append((look.normal_index, look.normals))
        for index, values in pairs:
            if len(index):
                equal = np.all(values[index[t, corner]] == values[index[q, j]], axis=1)
                if index is look.uv_index:      # UVs matter only where a face samples a texture
                    equal |= ~sampled[t] & ~sampled[q]
                same &= equal
        t, e, q, wq = t[same], e[same], q[same], wq[same]
    graph = coo_matrix((np.ones(len(t), np.int8), (t, q)), shape=(n, n))
    return connected_components(graph, directed=False)[1].astype(np.int64)


def area_channels(ids: np.ndarray, depth: np.ndarray, vertices: np.ndarray, faces: np.ndarray, normals: np.ndarray,
                  look, rig, poses: np.ndarray, lit: bool, want_rgb: bool, want_shaded: bool, cutout=None, behind=None,
                  upto: int = len(STEPS), counts: np.ndarray | None = None, lights: np.ndarray | None = None):
    """``(rgb (N, H, W, 4) uint8 or None, shaded (N, H, W) uint8 or None)`` of the views
    ``poses`` (N, 4, 4) of ``rig``, from the triangle behind each pixel centre ``ids`` (N, H, W)
    (-1: none) of the normalized mesh, its unit face ``normals`` (F, 3) and its colour
    ``look`` (an :class:`~pipeline.geometry.color.Appearance`), its colour lit by the headlight
    or not (``shaded`` is the headlight term whatever ``lit`` says);
    the module docstring's rule. ``cutout``: the packed pyramids of ``look`` (computed here
    when None). ``behind`` (N, H, W) int32: the opaque triangle behind each pixel centre (the
    raster of the mesh without its ``BLEND`` faces), which a ``BLEND`` surface is composited over.
    ``upto``: run only the first ``upto`` of :data:`STEPS` (a profile's switch; the output is
    then partial); ``counts``: (4,) int64 that the pass adds its pixel counts to (:class:`Target`).
    ``lights`` (L, 6) (:func:`pipeline.geometry.lights.lights_array`): the colour lit by that rig
    through the glTF BRDF (:func:`_shade_point`) instead, ``lit`` then unused (and ``shaded``
    not made: it is the headlight's, a pass of its own)."""
    n, h, w = ids.shape
    if lights is not None and want_shaded:
        raise ValueError("area_channels: shaded is the headlight's, not a light rig's: its own pass without lights")
    if len(poses) != n or depth.shape != ids.shape:
        raise ValueError(f"area_channels: {len(poses)} poses and depth {depth.shape} for ids {ids.shape}: one pose and "
                         f"one depth image per view")
    v = np.ascontiguousarray(vertices, np.float64)
    f = np.ascontiguousarray(faces, np.int64)
    weld = np.unique(v, axis=0, return_inverse=True)[1].reshape(-1).astype(np.int64)   # split vertices joined
    adjacent = edge_neighbours(weld[f])
    distinct = np.zeros(len(f), np.bool_)      # the first of coincident triangles (the same three corners)
    distinct[np.unique(np.sort(weld[f], axis=1), axis=0, return_index=True)[1]] = True
    normals = np.ascontiguousarray(normals, np.float64)
    mesh = Mesh(v, f, surface_patches(f, weld, adjacent, look, lights is not None), distinct,
                normals)
    fx, fy, cx, cy = rig.intrinsics()
    cam = Camera(np.ascontiguousarray(poses[:, :3, :3], np.float64), np.ascontiguousarray(poses[:, :3, 3], np.float64),
                 float(fx), float(fy), float(cx), float(cy), rig.projection == "perspective")
    frame = Frame(np.ascontiguousarray(ids, np.int32), np.ascontiguousarray(depth, np.float32),
                  np.ascontiguousarray(behind if behind is not None else np.zeros((0, 0, 0), np.int32), np.int32))
    target = Target(np.zeros((n, h, w, 4) if want_rgb else (0, 0, 0, 4), np.uint8),
                    np.zeros((n, h, w) if want_shaded else (0, 0, 0), np.uint8), ENCODE_START, ENCODE_FROM,
                    np.zeros(4, np.int64) if counts is None else counts)
    light = 3 if lights is not None else (2 if lit else (1 if want_shaded else 0))
    _area_kernel()(frame, cam, mesh, kernel_look(look, cutout, lights, v, f), light, target, sample_grid(), int(upto))
    return (target.rgb if want_rgb else None), (target.shaded if want_shaded else None)


def pixel_kinds(ids, depth, vertices, faces, normals, look, rig, poses, lit: bool) -> dict:
    """``{"hits", "edge", "colour edge", "tiled"}``: :func:`area_channels`' pixel counts over the
    views ``poses``: pixels hit, edge pixels (those just outside the silhouette included),
    colour-edge pixels, and those of them whose exact parts tile the square."""
    counts = np.zeros(4, np.int64)
    area_channels(ids, depth, vertices, faces, normals, look, rig, poses, lit, True, False, counts=counts)
    return dict(zip(("hits", "edge", "colour edge", "tiled"), counts.tolist()))


def face_tangents(vertices: np.ndarray, faces: np.ndarray, uvs: np.ndarray, uv_index: np.ndarray) -> np.ndarray:
    """(F, 6) float64 each triangle's ``dP/du`` and ``dP/dv`` (the surface's steps per unit of
    u and of v, v up the image), from its corners and UVs: the tangent frame of its normal
    map, one per triangle (0 where the UVs are degenerate)."""
    v, f = np.asarray(vertices, np.float64), np.asarray(faces, np.int64)
    uv = np.asarray(uvs, np.float64)[np.asarray(uv_index, np.int64)]       # (F, 3, 2)
    e1, e2 = v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]]
    d1, d2 = uv[:, 1] - uv[:, 0], uv[:, 2] - uv[:, 0]
    det = d1[:, 0] * d2[:, 1] - d2[:, 0] * d1[:, 1]
    inv = np.divide(1.0, det, out=np.zeros_like(det), where=np.abs(det) > 1e-20)[:, None]
    dpdu = (e1 * d2[:, 1:2] - e2 * d1[:, 1:2]) * inv
    dpdv = (e2 * d1[:, 0:1] - e1 * d2[:, 0:1]) * inv
    return np.ascontiguousarray(np.hstack([dpdu, dpdv]))


def normal_spread(normals: np.ndarray, normal_index: np.ndarray) -> np.ndarray:
    """(F,) float64 the largest angle (radians) between a triangle's corner normals and their
    mean: 0 for a flat facet, and an upper bound on how far its interpolated normal turns."""
    n = np.asarray(normals, np.float64)[np.asarray(normal_index, np.int64)]          # (F, 3, 3)
    mean = n.sum(axis=1)
    mean /= np.maximum(np.linalg.norm(mean, axis=1, keepdims=True), 1e-300)
    unit = n / np.maximum(np.linalg.norm(n, axis=2, keepdims=True), 1e-300)
    cos = np.clip(np.einsum("fkc,fc->fk", unit, mean), -1.0, 1.0)
    return np.ascontiguousarray(np.arccos(cos.min(axis=1)))


def kernel_look(look, packed=None, lights=None, vertices=None, faces=None) -> Look:
    """The :class:`Look` of an :class:`~pipeline.geometry.color.Appearance` (``packed``: its
    :func:`~pipeline.geometry.texture.pack_pyramids`, computed here when None) under ``lights``
    (L, 6) (None: no rig); ``vertices`` and ``faces``: the normalized mesh, for the tangents of
    a normal map (:func:`face_tangents`)."""
    maps = getattr(look, "maps", None)
    tangents = np.zeros((0, 6))
    spread = (normal_spread(look.normals, look.normal_index) if lights is not None and len(look.normal_index)
              else np.zeros(0))
    if lights is not None and maps is not None and len(maps) and (np.asarray(maps)[:, 1] >= 0).any():
        tangents = face_tangents(vertices, faces, look.uvs, look.uv_index)
    texels, levels, meta, sums = (texture.pack_pyramids(look.textures, look.wraps, getattr(look, "linear", ()))
                                  if packed is None else packed)

    def arr(x, dtype, shape=(0,)):
        return np.ascontiguousarray(x if x is not None and len(x) else np.zeros(shape, dtype), dtype)

    return Look(arr(look.colors, np.float32, (0, 3)), arr(look.color_index, np.int32, (0, 3)),
                arr(getattr(look, "alphas", None), np.float32), arr(look.uvs, np.float32, (0, 2)),
                arr(look.uv_index, np.int32, (0, 3)), arr(look.face_texture, np.int32), arr(look.face_mode, np.int8),
                arr(look.cutoff, np.float32), texels, levels, meta, sums, arr(look.normals, np.float32, (0, 3)),
                arr(look.normal_index, np.int32, (0, 3)), arr(look.metallic, np.float32),
                arr(look.roughness, np.float32), arr(look.emissive, np.float32, (0, 3)),
                arr(getattr(look, "maps", None), np.int32, (0, 3)), arr(getattr(look, "normal_scale", None), np.float32),
                tangents, arr(getattr(look, "tangents", None), np.float32, (0, 4)),
                arr(getattr(look, "tangent_index", None), np.int32, (0, 3)), spread, arr(lights, np.float64, (0, 6)))


def _joined(t, q, patch, normals, light, rx, ry, rz, look):  # pragma: no cover - runs compiled
    """Whether triangles ``t`` and ``q`` (-1: none) seen by neighbour pixels have one continuous
    colour: the same patch, and, under the headlight (``light`` 1 or 2), shades within 1/510
    along the ray ``(rx, ry, rz)`` (the depths: :func:`_continuous`); under a rig (3), where
    the mesh has corner normals, the patch says it (its shading normal continues:
    :func:`surface_patches`), else (flat facets) the light on a white surface of each face's
    material along the ray within 1/510 in every channel."""
    if t < 0 or q < 0 or patch[t] != patch[q]:
        return False
    if light == 0:
        return True
    if light == 3:
        if look.snormal_index.shape[0] > 0:
            return True
        flat, white, ray, tn = (1.0, 0.0, 0.0), (1.0, 1.0, 1.0), (rx, ry, rz), (0.0, 0.0, 0.0)
        sn, si, tangents, lights = look.snormals, look.snormal_index, look.tangents, look.lights
        vt, vti = look.vtangents, look.vtangent_index
        t1, t2, t3 = _lit(t, flat, white, ray, _factors(t, look), tn, normals, sn, si, tangents, vt, vti, lights)
        q1, q2, q3 = _lit(q, flat, white, ray, _factors(q, look), tn, normals, sn, si, tangents, vt, vti, lights)
        return max(abs(t1 - q1), abs(t2 - q2), abs(t3 - q3)) <= 1.0 / 510.0
    norm = math.sqrt(rx * rx + ry * ry + rz * rz)
    s1 = headlight((normals[t, 0] * rx + normals[t, 1] * ry + normals[t, 2] * rz) / norm)
    s2 = headlight((normals[q, 0] * rx + normals[q, 1] * ry + normals[q, 2] * rz) / norm)
    return abs(s1 - s2) <= 1.0 / 510.0


def _plane_depth(f, t, pts, perspective, col, row, x, y, coef):  # pragma: no cover - runs compiled
    """The z-depth of triangle ``t``'s plane at screen offset (x, y) from pixel (row, col)'s
    centre (inf when it cannot be drawn or the offset lies behind the camera)."""
    if not _project(f, t, pts, col, row, coef):
        return np.inf
    return _depth_at(coef, x, y, perspective)


def _continuous(t, q, dt, dq, r, c, rr, cc, f, pts, perspective, coef):  # pragma: no cover - runs compiled
    """Whether pixel (r, c), which sees triangle ``t`` at depth ``dt``, and its neighbour (rr, cc),
    which sees ``q`` at ``dq``, see one surface without an occlusion between them: the depths
    within ``DEPTH_STEP``, or one pixel's depth within ``DEPTH_STEP`` of the other triangle's
    plane there (a steep surface: its depth changes fast, but along its plane)."""
    if abs(dt - dq) <= DEPTH_STEP:
        return True
    pt = _plane_depth(f, t, pts, perspective, c, r, float(cc - c), float(rr - r), coef)
    if abs(pt - dq) <= DEPTH_STEP:
        return True
    pq = _plane_depth(f, q, pts, perspective, cc, rr, float(c - cc), float(r - rr), coef)
    return abs(pq - dt) <= DEPTH_STEP


def _shade_point(t, coef, x, y, reach, perspective, ray, normals, light, look):  # pragma: no cover - runs compiled
    """Linear ``(r, g, b, shade)`` of projected triangle ``t`` at screen offset (x, y) from its
    pixel's centre, whose ray is ``ray`` (its direction at the centre, then its steps per
    column and row): corner colours × the texture filtered over a footprint ``reach`` pixels
    wide (the UV steps to ``reach`` columns and rows on; 1: the pixel's), × the headlight when
    ``light`` is 2, or lit by ``look.lights`` through the glTF BRDF when it is 3
    (:func:`_lit`: the shading normal the corners' normals interpolated, else the face's,
    turned to the side seen; plus the face's emissive) (``shade``: the headlight term when
    ``light`` is 1 or 2, else 1). The lighting's helpers take only the arrays they read (a call
    that is not inlined counts references to every array it is passed)."""
    b0, b1, b2 = _weights(coef, x, y, perspective)
    b0, b1 = min(max(b0, 0.0), 1.0), min(max(b1, 0.0), 1.0)
    b2 = 1.0 - b0 - b1
    if b2 < 0.0:
        b1 += b2
        b2 = 0.0
    cr, cg, cb = point_colour(t, b0, b1, b2, look.colors, look.color_index)
    k = look.face_texture[t] if look.face_texture.shape[0] > 0 else -1
    mapped = light == 3 and look.maps.shape[0] > 0 and (look.maps[t, 0] >= 0 or look.maps[t, 1] >= 0 or
                                                         look.maps[t, 2] >= 0)
    u = vv = dux = dvx = duy = dvy = 0.0
    if (k >= 0 or mapped) and look.uv_index.shape[0] > 0:
        uvs, uv_index = look.uvs, look.uv_index
        u, vv = point_uv(t, b0, b1, b2, uvs, uv_index)
        # the footprint: where the rays ``reach`` of a column and a row on meet the plane
        e0, e1, e2 = _weights(coef, x + reach, y, perspective)
        ux, vx = point_uv(t, e0, e1, e2, uvs, uv_index)
        e0, e1, e2 = _weights(coef, x, y + reach, perspective)
        uy, vy = point_uv(t, e0, e1, e2, uvs, uv_index)
        dux, dvx, duy, dvy = ux - u, vx - vv, uy - u, vy - vv
        if k >= 0:
            tr, tg, tb = filtered(look.texels, look.levels, look.meta, look.sums, k, u, vv, dux, dvx, duy, dvy)
            cr, cg, cb = cr * tr, cg * tg, cb * tb
    s = 1.0
    if light > 0:
        rx = ray[0] + x * ray[3] + y * ray[6]
        ry = ray[1] + x * ray[4] + y * ray[7]
        rz = ray[2] + x * ray[5] + y * ray[8]
        if light != 3:
            s = headlight((normals[t, 0] * rx + normals[t, 1] * ry + normals[t, 2] * rz) /
                          math.sqrt(rx * rx + ry * ry + rz * rz))
        if light == 2:
            cr, cg, cb = cr * s, cg * s, cb * s
        elif light == 3:
            m0, rough0, er0, eg0, eb0 = _factors(t, look)
            m, rough, er, eg, eb = m0, rough0, er0, eg0, eb0
            tn = (0.0, 0.0, 0.0)        # the normal map's tangent-space value (zeros: none)
            bumped = False
            if mapped and look.uv_index.shape[0] > 0:
                m, rough, er, eg, eb, tn = _maps(t, u, vv, dux, dvx, duy, dvy, m0, rough0, er0, eg0, eb0, look)
                bumped = tn[0] != 0.0 or tn[1] != 0.0 or tn[2] != 0.0
            mat = (m, rough, er, eg, eb)
            sn, si, lights = look.snormals, look.snormal_index, look.lights
            a = max(rough, MIN_ROUGHNESS) ** 2
            ns = 0
            if si.shape[0] > 0 and lights.shape[0] > 0 and 2.0 * look.spread[t] > 0.25 * a:
                ns = _sharp(t, coef, x, y, reach, perspective, b0, b1, b2, rx, ry, rz, normals, sn, si, lights, a)
            if bumped:
                ns = max(ns, LIGHT_SAMPLES)
            if ns > 0:
                # a highlight narrower than the square, or a normal map's normals turning within it:
                # the light averaged over ns × ns points of it (a normal map's maps each filtered
                # over its own part of the footprint)
                ar = ag = ab = 0.0
                part = 1.0 / ns
                smat, stn = mat, tn
                for i in range(ns):
                    for j in range(ns):
                        sx = x + reach * ((j + 0.5) / ns - 0.5)
                        sy = y + reach * ((i + 0.5) / ns - 0.5)
                        w0, w1, w2 = _weights(coef, sx, sy, perspective)
                        if bumped:
                            su, sv = point_uv(t, w0, w1, w2, look.uvs, look.uv_index)
                            sm, sr, se0, se1, se2, stn = _maps(t, su, sv, dux * part, dvx * part, duy * part,
                                                               dvy * part, m0, rough0, er0, eg0, eb0, look)
                            smat = (sm, sr, se0, se1, se2)
                        lr, lg, lb = _lit(t, (w0, w1, w2), (cr, cg, cb), (ray[0] + sx * ray[3] + sy * ray[6],
                                          ray[1] + sx * ray[4] + sy * ray[7], ray[2] + sx * ray[5] + sy * ray[8]),
                                          smat, stn, normals, sn, si, look.tangents, look.vtangents,
                                          look.vtangent_index, lights)
                        ar, ag, ab = ar + lr, ag + lg, ab + lb
                k2 = 1.0 / (ns * ns)
                cr, cg, cb = ar * k2, ag * k2, ab * k2
            else:
                cr, cg, cb = _lit(t, (b0, b1, b2), (cr, cg, cb), (rx, ry, rz), mat, tn, normals, sn, si,
                                  look.tangents, look.vtangents, look.vtangent_index, lights)
    return cr, cg, cb, s


def _factors(t, look):  # pragma: no cover - runs compiled
    """Face ``t``'s ``(metallic, roughness, emissive r, g, b)`` factors (the defaults of
    :mod:`pipeline.geometry.brdf` where the look has none)."""
    m = look.metallic[t] if look.metallic.shape[0] > 0 else DEFAULT_METALLIC
    rough = look.roughness[t] if look.roughness.shape[0] > 0 else DEFAULT_ROUGHNESS
    er = eg = eb = 0.0
    if look.emissive.shape[0] > 0:
        er, eg, eb = look.emissive[t, 0], look.emissive[t, 1], look.emissive[t, 2]
    return m, rough, er, eg, eb


def _maps(t, u, vv, dux, dvx, duy, dvy, m, rough, er, eg, eb, look):  # pragma: no cover - runs compiled
    """Face ``t``'s material maps at ``(u, v)`` filtered over the footprint's UV steps along the
    column and row (``du, dv``), like the colour: metallic (B) and roughness (G) times the
    factors ``m``, ``rough``, the emissive texture times the factor ``e``, and the normal map's
    tangent-space value scaled by ``normalTexture.scale`` (zeros where the face has none):
    ``(m, rough, er, eg, eb, (x, y, z))``."""
    mr, nm, em = look.maps[t, 0], look.maps[t, 1], look.maps[t, 2]
    if mr >= 0:
        _, g_, b_ = filtered(look.texels, look.levels, look.meta, look.sums, mr, u, vv, dux, dvx, duy, dvy)
        rough, m = rough * g_, m * b_
    if em >= 0:
        e0, e1, e2 = filtered(look.texels, look.levels, look.meta, look.sums, em, u, vv, dux, dvx, duy, dvy)
        er, eg, eb = er * e0, eg * e1, eb * e2
    tn = (0.0, 0.0, 0.0)
    if nm >= 0 and look.tangents.shape[0] > 0:
        tx_, ty_, tz_ = filtered(look.texels, look.levels, look.meta, look.sums, nm, u, vv, dux, dvx, duy, dvy)
        scale = look.normal_scale[t] if look.normal_scale.shape[0] > 0 else 1.0
        tn = ((2.0 * tx_ - 1.0) * scale, (2.0 * ty_ - 1.0) * scale, 2.0 * tz_ - 1.0)
    return m, rough, er, eg, eb, tn


def _corner_normal(t, w0, w1, w2, sn, si):  # pragma: no cover - runs compiled
    """The corner normals ``sn[si[t]]`` of triangle ``t`` mixed at weights ``w`` (not normalized)."""
    i0, i1, i2 = si[t, 0], si[t, 1], si[t, 2]
    return (w0 * sn[i0, 0] + w1 * sn[i1, 0] + w2 * sn[i2, 0], w0 * sn[i0, 1] + w1 * sn[i1, 1] + w2 * sn[i2, 1],
            w0 * sn[i0, 2] + w1 * sn[i1, 2] + w2 * sn[i2, 2])


def _unit_normal(t, w0, w1, w2, side, sn, si):  # pragma: no cover - runs compiled
    """The unit corner-normal mix of triangle ``t`` at weights ``w``, times ``side`` (zeros when
    it vanishes)."""
    mx, my, mz = _corner_normal(t, w0, w1, w2, sn, si)
    ml = math.sqrt(mx * mx + my * my + mz * mz)
    if not ml > 0.0:
        return 0.0, 0.0, 0.0
    return side * mx / ml, side * my / ml, side * mz / ml


def _ggx(nx, ny, nz, lx, ly, lz, hx, hy, hz, a2):  # pragma: no cover - runs compiled
    """GGX's ``D`` at unit normal ``n`` and unit half vector ``h`` (0 where ``n . l <= 0``)."""
    if nx * lx + ny * ly + nz * lz <= 0.0:
        return 0.0
    nh = max(nx * hx + ny * hy + nz * hz, 0.0)
    q = nh * nh * (a2 - 1.0) + 1.0
    return a2 / (math.pi * q * q)


def _sharp(t, coef, x, y, reach, perspective, b0, b1, b2, rx, ry, rz, normals, sn, si, lights,
           a):  # pragma: no cover - runs compiled
    """How many points a side (0: one, the centre) the light of the square ``reach`` wide about
    (x, y) on triangle ``t`` (corner normals ``sn[si[t]]``, lobe width ``a`` = alpha) is
    averaged over: where the shading normal turns across the square (``theta``: the most its
    normals at the square's corners differ from the centre's) by more than a quarter of ``a``
    and some light's GGX term ``D E / 4`` is not linear across the square: the mean of its
    values at the four corners differs from the centre's by more than ``SPECULAR_STEP`` (a
    highlight, or the heavy tail of a narrow one, within the pixel; where the term changes
    linearly, as a broad lobe does across a pixel, the centre's value is the square's average): ``LIGHT_SAMPLES`` to ``MAX_LIGHT_SAMPLES`` points a side, two per lobe width. The
    caller tests first that the triangle's normals turn by more than ``a / 8`` anywhere in it
    (``Look.spread``)."""
    norm = math.sqrt(rx * rx + ry * ry + rz * rz)
    vx, vy, vz = -rx / norm, -ry / norm, -rz / norm
    side = 1.0 if normals[t, 0] * vx + normals[t, 1] * vy + normals[t, 2] * vz >= 0.0 else -1.0
    cx, cy, cz = _unit_normal(t, b0, b1, b2, side, sn, si)
    half = 0.5 * reach
    w0, w1, w2 = _weights(coef, x - half, y - half, perspective)
    ax, ay, az = _unit_normal(t, w0, w1, w2, side, sn, si)
    w0, w1, w2 = _weights(coef, x + half, y + half, perspective)
    dx, dy, dz = _unit_normal(t, w0, w1, w2, side, sn, si)
    w0, w1, w2 = _weights(coef, x + half, y - half, perspective)
    bx, by, bz = _unit_normal(t, w0, w1, w2, side, sn, si)
    w0, w1, w2 = _weights(coef, x - half, y + half, perspective)
    ex, ey, ez = _unit_normal(t, w0, w1, w2, side, sn, si)
    worst = min(ax * cx + ay * cy + az * cz, dx * cx + dy * cy + dz * cz, bx * cx + by * cy + bz * cz,
                ex * cx + ey * cy + ez * cz)
    theta = math.acos(max(min(worst, 1.0), -1.0))
    if not theta > 0.25 * a:
        return 0
    a2 = a * a
    for i in range(lights.shape[0]):
        lx, ly, lz = lights[i, 0], lights[i, 1], lights[i, 2]
        hx, hy, hz = lx + vx, ly + vy, lz + vz
        hn = math.sqrt(hx * hx + hy * hy + hz * hz)
        if not hn > 0.0:
            continue
        hx, hy, hz = hx / hn, hy / hn, hz / hn
        d0 = _ggx(cx, cy, cz, lx, ly, lz, hx, hy, hz, a2)
        d1 = _ggx(ax, ay, az, lx, ly, lz, hx, hy, hz, a2)
        d2 = _ggx(bx, by, bz, lx, ly, lz, hx, hy, hz, a2)
        d3 = _ggx(dx, dy, dz, lx, ly, lz, hx, hy, hz, a2)
        d4 = _ggx(ex, ey, ez, lx, ly, lz, hx, hy, hz, a2)
        e = max(lights[i, 3], lights[i, 4], lights[i, 5]) * 0.25
        if abs(0.25 * (d1 + d2 + d3 + d4) - d0) * e > SPECULAR_STEP:
            return min(MAX_LIGHT_SAMPLES, max(LIGHT_SAMPLES, int(math.ceil(2.0 * theta / a))))
    return 0


def _lit(t, w, c, ray, mat, tn, normals, sn, si, tangents, vt, vti, lights):  # pragma: no cover - runs compiled
    """Linear ``(r, g, b)`` radiance of triangle ``t`` at weights ``w`` (3,) with base colour
    ``c`` (3,) seen along ``ray`` (3,) (from the camera) under ``lights``
    (:func:`pipeline.geometry.brdf.lit_radiance`), of material ``mat`` ``(metallic,
    roughness, emissive r, g, b)`` (:func:`_factors`, :func:`_maps`): the shading normal the
    corner normals ``sn[si[t]]`` interpolated (the face's ``normals[t]`` where there are none),
    tilted by the normal map's tangent-space value ``tn`` (zeros: none) in the tangent frame
    (:func:`_mapped_normal`): the file's tangents ``vt[vti[t]]`` interpolated, the bitangent
    their sign w times ``N × T``, else the face's ``dP/du`` and ``dP/dv`` (``tangents``);
    turned to the side seen; plus the emissive."""
    fx, fy, fz = normals[t, 0], normals[t, 1], normals[t, 2]
    nx, ny, nz = fx, fy, fz
    if si.shape[0] > 0:
        mx, my, mz = _corner_normal(t, w[0], w[1], w[2], sn, si)
        length = math.sqrt(mx * mx + my * my + mz * mz)
        if length > 0.0:
            nx, ny, nz = mx / length, my / length, mz / length
    if tn[2] != 0.0 or tn[0] != 0.0 or tn[1] != 0.0:
        if vti.shape[0] > 0 and vti[t, 0] >= 0:
            i0, i1, i2 = vti[t, 0], vti[t, 1], vti[t, 2]
            ax = w[0] * vt[i0, 0] + w[1] * vt[i1, 0] + w[2] * vt[i2, 0]
            ay = w[0] * vt[i0, 1] + w[1] * vt[i1, 1] + w[2] * vt[i2, 1]
            az = w[0] * vt[i0, 2] + w[1] * vt[i1, 2] + w[2] * vt[i2, 2]
            sign = vt[i0, 3]
            nx, ny, nz = _mapped_normal(nx, ny, nz, ax, ay, az, sign * (ny * az - nz * ay), sign * (nz * ax - nx * az),
                                        sign * (nx * ay - ny * ax), tn[0], tn[1], tn[2])
        elif tangents.shape[0] > 0:
            nx, ny, nz = _mapped_normal(nx, ny, nz, tangents[t, 0], tangents[t, 1], tangents[t, 2], tangents[t, 3],
                                        tangents[t, 4], tangents[t, 5], tn[0], tn[1], tn[2])
    inv = -1.0 / math.sqrt(ray[0] * ray[0] + ray[1] * ray[1] + ray[2] * ray[2])
    vx, vy, vz = ray[0] * inv, ray[1] * inv, ray[2] * inv
    if fx * vx + fy * vy + fz * vz < 0.0:       # seen from behind: lit on the side seen
        nx, ny, nz = -nx, -ny, -nz
    lr, lg, lb = lit_radiance(c[0], c[1], c[2], mat[0], mat[1], nx, ny, nz, vx, vy, vz, lights)
    return lr + mat[2], lg + mat[3], lb + mat[4]


def _mapped_normal(nx, ny, nz, ax, ay, az, sx, sy, sz, x, y, z):  # pragma: no cover - runs compiled
    """The unit normal ``x T + y B + z N`` of a normal map's tangent-space value ``(x, y, z)``
    at shading normal ``N``: ``T`` the tangent ``a`` made orthogonal to ``N``, ``B`` =
    ``N × T`` turned to the side of ``s`` (the face's ``dP/dv``: v up the image, glTF's +Y;
    or ``w N × a`` of a file's tangent)."""
    d = ax * nx + ay * ny + az * nz
    ax, ay, az = ax - d * nx, ay - d * ny, az - d * nz
    length = math.sqrt(ax * ax + ay * ay + az * az)
    if not length > 1e-20:
        return nx, ny, nz
    ax, ay, az = ax / length, ay / length, az / length
    bx, by, bz = ny * az - nz * ay, nz * ax - nx * az, nx * ay - ny * ax
    if bx * sx + by * sy + bz * sz < 0.0:
        bx, by, bz = -bx, -by, -bz
    ox, oy, oz = x * ax + y * bx + z * nx, x * ay + y * by + z * ny, x * az + y * bz + z * nz
    length = math.sqrt(ox * ox + oy * oy + oz * oz)
    if not length > 0.0:
        return nx, ny, nz
    return ox / length, oy / length, oz / length


def _mark_edges(view, frame, f, pts, patch, normals, light, look, steps, perspective, box, edge,
                coef):  # pragma: no cover - runs compiled
    """``edge`` (H, W) int8 over the rows and columns ``box`` (r_lo, r_hi, c_lo, c_hi) of view
    ``view``: the kind of edge at both ends of each link (to the right, down-left, down,
    down-right) whose two pixels do not see one continuous surface, the larger kind kept:
    ``GEOMETRY_EDGE`` where they do not see one surface without an occlusion between them
    (background, outside the image, or not :func:`_continuous`), else ``COLOUR_EDGE`` where
    its colour does not continue (not :func:`_joined`); and ``GEOMETRY_EDGE`` at pixels of a
    ``MASK`` or ``BLEND`` triangle. ``coef``: scratch (16,)."""
    ids, depth = frame.ids, frame.depth
    h, w = ids.shape[1], ids.shape[2]
    r_lo, r_hi, c_lo, c_hi = box
    face_mode = look.face_mode
    has_mode = face_mode.shape[0] > 0
    for r in range(r_lo, r_hi + 1):
        for c in range(c_lo, c_hi + 1):
            edge[r, c] = 0
    for r in range(r_lo, r_hi + 1):
        for c in range(c_lo, c_hi + 1):
            t = ids[view, r, c]
            if t >= 0 and has_mode and face_mode[t] != 0:
                edge[r, c] = GEOMETRY_EDGE
            rx, ry, rz = steps[0] + c * steps[3] + r * steps[6], steps[1] + c * steps[4] + r * steps[7], \
                steps[2] + c * steps[5] + r * steps[8]
            for link in range(4):
                rr = r if link == 0 else r + 1
                cc = c + 1 if link == 0 or link == 3 else (c - 1 if link == 1 else c)
                inside = rr < h and 0 <= cc < w
                q = ids[view, rr, cc] if inside else -1
                if q == t:
                    continue
                if t < 0 or q < 0 or not _continuous(t, q, depth[view, r, c], depth[view, rr, cc], r, c, rr, cc, f,
                                                     pts, perspective, coef):
                    kind = GEOMETRY_EDGE
                elif not _joined(t, q, patch, normals, light, rx, ry, rz, look):
                    kind = COLOUR_EDGE
                else:
                    continue
                edge[r, c] = max(edge[r, c], kind)
                if inside:
                    edge[rr, cc] = max(edge[rr, cc], kind)


def _shade_interior(view, frame, mesh, look, pts, light, perspective, steps, box, edge, target, elist,
                    coef):  # pragma: no cover - runs compiled
    """The interior pixels of view ``view`` (``edge`` 0, a hit) within ``box``: one sample at the
    centre, its texture filtered over the pixel's footprint, into ``target``; the edge pixels
    listed in ``elist`` (row, col, kind). Returns how many edge pixels it listed."""
    ids = frame.ids
    want_rgb, want_s = target.rgb.shape[0] > 0, target.shaded.shape[0] > 0
    r_lo, r_hi, c_lo, c_hi = box
    last_t, last_r, last_c, last_ok = -1, 0, 0, False
    ne = 0
    for r in range(r_lo, r_hi + 1):
        for c in range(c_lo, c_hi + 1):
            t = ids[view, r, c]
            if edge[r, c] != 0:
                elist[ne, 0], elist[ne, 1], elist[ne, 2] = r, c, edge[r, c]
                ne += 1
                continue
            if t < 0:
                continue
            if t == last_t and last_ok:
                # the same triangle as the last interior pixel: its coefficients moved to this centre
                mx, my = float(c - last_c), float(r - last_r)
                for e in range(3):
                    coef[3 * e + 2] += coef[3 * e] * mx + coef[3 * e + 1] * my
                coef[12] -= mx
                coef[13] -= mx
                coef[14] -= my
                coef[15] -= my
            else:
                last_t = t
                last_ok = _project(mesh.f, t, pts, c, r, coef)
            last_r, last_c = r, c
            if not last_ok:
                continue
            cr, cg, cb, s = _shade_point(t, coef, 0.0, 0.0, 1.0, perspective, _pixel_ray(steps, r, c), mesh.normals,
                                         light, look)
            if want_rgb:
                target.rgb[view, r, c, 0] = encode8(cr, target.start, target.threshold)
                target.rgb[view, r, c, 1] = encode8(cg, target.start, target.threshold)
                target.rgb[view, r, c, 2] = encode8(cb, target.start, target.threshold)
                target.rgb[view, r, c, 3] = 255
            if want_s:
                target.shaded[view, r, c] = int(255.0 * s + 0.5)
    return ne


def _neighbourhood(view, r, c, ids, depth):  # pragma: no cover - runs compiled
    """Pixel (r, c)'s 3×3 neighbourhood in view ``view``: ``(lo, hi, full)``, the least and
    greatest depth its centres see and whether all nine hit (none lies outside the image)."""
    h, w = ids.shape[1], ids.shape[2]
    lo, hi = np.inf, -np.inf
    hits = 0
    for rr in range(r - 1, r + 2):
        for cc in range(c - 1, c + 2):
            if 0 <= rr < h and 0 <= cc < w and ids[view, rr, cc] >= 0:
                lo, hi = min(lo, depth[view, rr, cc]), max(hi, depth[view, rr, cc])
                hits += 1
    return lo, hi, hits == 9


def _resolve_edges(view, frame, mesh, look, pts, light, perspective, steps, edges, ne, frags, parts, grid, target,
                   coef, cand, count, sumx, sumy):  # pragma: no cover - runs compiled
    """The edge pixels ``edges.list[:ne]`` of view ``view`` (the module docstring's step 4):
    each one's parts (exact, where they tile the square) or fragments shaded once at their
    centroids, averaged by area in linear light, a ``BLEND`` part composited over the opaque
    surface behind the pixel centre; into ``target``. ``coef`` (16,), ``cand``, ``count``,
    ``sumx``, ``sumy`` (64 or more,): scratch."""
    offs, pop, xsum = grid.offs, grid.pop, grid.xsum
    ns = offs.shape[0]
    total = ns * ns
    want_rgb, want_s = target.rgb.shape[0] > 0, target.shaded.shape[0] > 0
    face_mode, behind = look.face_mode, frame.behind
    has_mode = face_mode.shape[0] > 0
    for e_ in range(ne):
        r, c = edges.list[e_, 0], edges.list[e_, 1]
        m = 0
        if edges.list[e_, 2] == COLOUR_EDGE and parts.ok[e_]:
            for i in range(parts.count[e_]):      # only colour changes here, and the parts tile the square
                cand[m] = parts.tri[e_, i]
                count[m] = parts.area[e_, i] * total
                sumx[m] = parts.x[e_, i] * count[m]
                sumy[m] = parts.y[e_, i] * count[m]
                m += 1
        else:
            for i in range(frags.count[e_]):
                mk = frags.mask[e_, i]
                n_, sx_, sy_ = 0, 0.0, 0.0
                for j in range(ns):
                    bits = int((mk >> np.uint64(ns * j)) & np.uint64(255))
                    if bits:
                        n_ += pop[bits]
                        sx_ += xsum[bits]
                        sy_ += pop[bits] * offs[j]
                cand[m], count[m], sumx[m], sumy[m] = frags.tri[e_, i], n_, sx_, sy_
                m += 1
        if m == 0:
            continue
        ray = _pixel_ray(steps, r, c)
        # premultiplied sums: an opaque triangle adds its colour per sample; a BLEND one adds
        # alpha x its colour + (1 - alpha) x the opaque surface behind the pixel centre
        ar = ag = ab = asum = weight = 0.0
        behind_done = False
        br = bg = bb = bcov = 0.0
        for k in range(m):
            if count[k] <= 0.0:
                continue
            p = cand[k]
            if not _project(mesh.f, p, pts, c, r, coef):
                continue
            x, y = sumx[k] / count[k], sumy[k] / count[k]
            cr, cg, cb, s = _shade_point(p, coef, x, y, math.sqrt(count[k] / total), perspective, ray, mesh.normals,
                                         light, look)
            a = 1.0
            if has_mode and face_mode[p] == 2:
                w0, w1, w2 = _weights(coef, x, y, perspective)
                a = min(max(point_alpha(p, w0, w1, w2, look), 0.0), 1.0)
                if not behind_done:
                    behind_done = True
                    tb = behind[view, r, c] if behind.shape[0] > 0 else -1
                    if tb >= 0 and _project(mesh.f, tb, pts, c, r, coef):
                        br, bg, bb, _ = _shade_point(tb, coef, 0.0, 0.0, 1.0, perspective, ray, mesh.normals, light,
                                                     look)
                        bcov = 1.0
                cr = a * cr + (1.0 - a) * bcov * br
                cg = a * cg + (1.0 - a) * bcov * bg
                cb = a * cb + (1.0 - a) * bcov * bb
                a = a + (1.0 - a) * bcov
            ar += count[k] * cr
            ag += count[k] * cg
            ab += count[k] * cb
            asum += count[k] * s
            weight += count[k] * a
        if want_rgb and weight > 0.0:
            target.rgb[view, r, c, 0] = encode8(ar / weight, target.start, target.threshold)
            target.rgb[view, r, c, 1] = encode8(ag / weight, target.start, target.threshold)
            target.rgb[view, r, c, 2] = encode8(ab / weight, target.start, target.threshold)
            target.rgb[view, r, c, 3] = int(255.0 * weight / total + 0.5)
        if want_s:
            target.shaded[view, r, c] = int(255.0 * asum / total + 0.5)


def _area_loop(frame, cam, mesh, look, light, target, grid, upto):  # pragma: no cover - runs compiled
    """Every view through the module docstring's steps (the first ``upto`` of :data:`STEPS`)."""
    ids, depth = frame.ids, frame.depth
    n, h, w = ids.shape
    perspective = cam.perspective
    nv, nf = mesh.v.shape[0], mesh.f.shape[0]
    pts = Points(np.empty(nv), np.empty(nv), np.empty(nv), np.empty(nv, np.bool_))
    coef, pc = np.empty(16), np.empty(16)
    tri_edges = np.empty((3, 5))
    clip = np.empty((4, 8))         # _square_clip's polygons
    edge = np.zeros((h, w), np.int8)
    elist = np.empty((h * w, 3), np.int64)
    at = np.full((h, w), -1, np.int64)
    marked = np.zeros((h + 1, w + 1), np.int64)
    again = np.full((h, w), -1, np.int64)       # the colour-edge pixels sampled in the second pass
    marked2 = np.zeros((h + 1, w + 1), np.int64)
    near = np.empty((h * w, 2))
    near_q = np.empty(h * w)
    plane = np.empty((nf, 3))
    total = grid.offs.shape[0] ** 2
    cand = np.empty(max(total, MAX_PARTS), np.int64)
    count, sumx, sumy = np.empty(cand.shape[0]), np.empty(cand.shape[0]), np.empty(cand.shape[0])
    cap = 0
    frags = Fragments(np.empty((0, total), np.int64), np.empty((0, total), np.uint64), np.zeros(0, np.int64),
                      np.zeros(0, np.uint64), plane)
    parts = Parts(np.empty((0, MAX_PARTS), np.int64), np.empty((0, MAX_PARTS)), np.empty((0, MAX_PARTS)),
                  np.empty((0, MAX_PARTS)), np.zeros(0, np.int64), np.zeros(0), np.ones(0, np.bool_))
    for view in range(n):
        _screen_points(mesh.v, cam, view, pts)
        steps = _ray_steps(cam, view)
        # the rows and columns that hold hits, and one more around them
        r_lo, r_hi, c_lo, c_hi = h, -1, w, -1
        for r in range(h):
            for c in range(w):
                if ids[view, r, c] >= 0:
                    r_lo, r_hi = min(r_lo, r), max(r_hi, r)
                    c_lo, c_hi = min(c_lo, c), max(c_hi, c)
        if r_hi < 0:
            continue
        box = (max(r_lo - 1, 0), min(r_hi + 1, h - 1), max(c_lo - 1, 0), min(c_hi + 1, w - 1))
        if upto < 1:
            continue
        _mark_edges(view, frame, mesh.f, pts, mesh.patch, mesh.normals, light, look, steps, perspective, box,
                    edge, coef)
        if upto < 2:
            continue
        ne = _shade_interior(view, frame, mesh, look, pts, light, perspective, steps, box, edge, target, elist, coef)
        for r in range(box[0], box[1] + 1):
            for c in range(box[2], box[3] + 1):
                if ids[view, r, c] >= 0:
                    target.counts[0] += 1
        target.counts[1] += ne
        if upto < 3 or ne == 0:
            continue
        for k in range(ne):
            r, c = elist[k, 0], elist[k, 1]
            at[r, c] = k
            lo, hi, full = _neighbourhood(view, r, c, ids, depth)
            near[k, 0], near[k, 1] = lo, hi
            near_q[k] = -np.inf if not full else (1.0 / (hi + DEPTH_STEP) if perspective else -(hi + DEPTH_STEP))
        for r in range(h):
            for c in range(w):
                marked[r + 1, c + 1] = marked[r, c + 1] + marked[r + 1, c] - marked[r, c] + (1 if at[r, c] >= 0 else 0)
        edges = Edges(elist, at, marked, near, near_q)
        if ne > cap:        # the per-pixel buffers grow (and are kept: fresh pages cost more than the work)
            cap = max(ne, cap + cap // 2)
            frags = Fragments(np.empty((cap, total), np.int64), np.empty((cap, total), np.uint64),
                              np.zeros(cap, np.int64), np.zeros(cap, np.uint64), plane)
            parts = Parts(np.empty((cap, MAX_PARTS), np.int64), np.empty((cap, MAX_PARTS)),
                          np.empty((cap, MAX_PARTS)), np.empty((cap, MAX_PARTS)), np.zeros(cap, np.int64),
                          np.zeros(cap), np.ones(cap, np.bool_))
        exact = upto >= 4
        for k in range(ne):
            frags.count[k], frags.covered[k] = 0, 0
            parts.count[k], parts.total[k], parts.ok[k] = 0, 0.0, exact
        _rasterize_edges(mesh.f, mesh.distinct, pts, perspective, look.face_mode, look.cutoff, look, edges, at, marked,
                         grid, exact, frags, parts, coef, pc, tri_edges, clip)
        # the colour-edge pixels whose parts do not tile the square: their samples, in a second pass
        redo = colour = 0
        for k in range(ne):
            if elist[k, 2] == COLOUR_EDGE:
                colour += 1
            if exact and elist[k, 2] == COLOUR_EDGE and not (parts.ok[k] and abs(parts.total[k] - 1.0) <= TILES):
                again[elist[k, 0], elist[k, 1]] = k
                parts.ok[k] = False
                redo += 1
        target.counts[2] += colour
        if exact:
            target.counts[3] += colour - redo
        if redo > 0:
            for r in range(h):
                for c in range(w):
                    marked2[r + 1, c + 1] = marked2[r, c + 1] + marked2[r + 1, c] - marked2[r, c] + \
                        (1 if again[r, c] >= 0 else 0)
            _rasterize_edges(mesh.f, mesh.distinct, pts, perspective, look.face_mode, look.cutoff, look, edges, again,
                             marked2, grid, False, frags, parts, coef, pc, tri_edges, clip)
            for k in range(ne):
                again[elist[k, 0], elist[k, 1]] = -1
        if upto >= 5:
            _resolve_edges(view, frame, mesh, look, pts, light, perspective, steps, edges, ne, frags, parts, grid,
                           target, coef, cand, count, sumx, sumy)
        for k in range(ne):
            at[elist[k, 0], elist[k, 1]] = -1


_HELPERS = (headlight, lit_radiance, _mapped_normal, *HELPERS, _corner_normal, _unit_normal, _ggx, _sharp, _lit,
            _factors, _maps, point_colour, point_uv, point_alpha, encode8, _screen_points, _coefficients, _project,
            _depth_at, _q_plane, _ray_steps, _joined, _plane_depth, _continuous, _weights, _shade_point,
            _pixel_ray, _square_clip, _clip_span, _mark_edges, _shade_interior, _neighbourhood, _edges_by_y,
            _strip_span, _relative, _add_part, _alpha_test, _merge, _rasterize_edges, _resolve_edges)
_area_kernel = lazy_njit(_area_loop, helpers=_HELPERS,
                         inline=(headlight, lit_radiance, _corner_normal, _unit_normal, _ggx, _factors, *HELPERS,
                                 point_colour, point_uv, encode8, _coefficients, _project,
                                 _depth_at, _q_plane, _joined, _plane_depth, _continuous, _weights, _shade_point,
                                 _pixel_ray, _square_clip, _clip_span, _neighbourhood, _edges_by_y, _strip_span,
                                 _relative, _add_part, _merge),
                         error_model="numpy")
