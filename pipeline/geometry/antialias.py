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
  (:func:`pipeline.geometry.texture.filtered`: mip-mapped, anisotropic);
* **where only colour changes** (a crease under the headlight, a texture seam, a material
  border: every neighbour centre sees the surface without an occlusion): the exact area of
  the pixel square each candidate triangle covers (:func:`_square_clip`), of the candidates
  whose part lies within ``DEPTH_STEP`` of the depths the 3×3 neighbourhood's centres see,
  taken when the areas add up to the whole square (the triangles tile it: nothing overlaps,
  nothing is missing), else the samples below;
* **where an edge crosses** (a silhouette, an occlusion, a cut-out): ``SAMPLES × SAMPLES``
  samples on a regular grid inside the pixel square, each the nearest candidate that covers
  it and passes its ``MASK`` alpha test; a sample none covers is background.

The candidates of an edge pixel (:func:`_candidates`) are every triangle whose part in the
pixel's row of the screen reaches its square, whether or not a pixel centre sees it, less
all but the first of coincident triangles (the same three corners) and, where all of the 3×3
neighbourhood's centres hit, the triangles whose plane lies everywhere on the square more
than ``DEPTH_STEP`` behind the farthest of their depths.

Each triangle that covers part of an edge pixel is shaded once, at the centroid of its part
(of its samples, or of its clipped polygon), with the pixel's footprint scaled by the square
root of its share of the square (so that a texture atlas's neighbouring islands stay out);
the pixel is their average weighted by area (sample count), in linear light.

``rgb``: colour = the average over the covered part (straight alpha, as PNG stores it),
alpha = ``round(255 * covered share of the square)``. ``shaded``: ``round(255 * the
area-weighted sum of the shades)``, the grey over a black background.

All in screen space: a triangle's corners are projected with the rig's intrinsics (pixel
(row, col) centre at screen ``(col, row)``), its screen barycentrics are linear there, and
``1 / z`` (perspective) or ``z`` (orthographic) with them; the perspective-correct barycentric
weights of a point are ``λ_i q_i / Σ λ_j q_j`` (``q = 1 / z``).
"""

from __future__ import annotations

import math

import numpy as np

from ..core.jit import lazy_njit
from . import texture
from .attributes import point_colour, point_uv
from .shading import headlight
from .srgb import ENCODE_FROM, ENCODE_START, encode8
from .texture import HELPERS, bilinear, filtered

SAMPLES = 8          # per axis at an edge pixel: 64 samples
MAX_CANDIDATES = 128  # triangles held per edge pixel at once (more: in batches; > SAMPLES ** 2)
DEPTH_STEP = 0.02    # neighbour pixels farther apart in depth (object units) are an occlusion edge
TILES = 1e-7         # |sum of the candidates' clipped areas - 1| within which they tile the pixel square
COLOUR_EDGE, GEOMETRY_EDGE = 1, 2   # the kinds of edge pixel (_mark_edges; a pixel of both is a geometry edge)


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


def surface_patches(faces: np.ndarray, weld: np.ndarray, adjacent: np.ndarray, look) -> np.ndarray:
    """(F,) int64: the patch of each triangle, the connected parts of the mesh whose colour is
    continuous: triangles joined across an edge (``adjacent``, by vertex position ``weld``)
    with the same texture and alpha mode and the same colour and texture coordinates at both
    corners of the edge (a UV seam, a material border or a crease of face colours splits them)."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    f = np.asarray(faces, np.int64)
    n = len(f)
    t = np.repeat(np.arange(n), 3)
    e = np.tile(np.arange(3), n)
    q = adjacent.reshape(-1).astype(np.int64)
    ok = q >= 0
    t, e, q = t[ok], e[ok], q[ok]
    for per_face in (look.face_texture, look.face_mode):
        if len(per_face):
            keep = np.asarray(per_face)[t] == np.asarray(per_face)[q]
            t, e, q = t[keep], e[keep], q[keep]
    wq = weld[f[q]]                                   # (E, 3) the neighbour's corners by position
    for step in (0, 1):
        corner = (e + step) % 3
        at = f[t, corner]
        j = np.argmax(wq == weld[at][:, None], axis=1)
        same = np.ones(len(t), bool)
        for index, values in ((look.color_index, look.colors), (look.uv_index, look.uvs)):
            if len(index):
                same &= np.all(values[index[t, corner]] == values[index[q, j]], axis=1)
        t, e, q, wq = t[same], e[same], q[same], wq[same]
    graph = coo_matrix((np.ones(len(t), np.int8), (t, q)), shape=(n, n))
    return connected_components(graph, directed=False)[1].astype(np.int64)


def area_channels(ids: np.ndarray, depth: np.ndarray, vertices: np.ndarray, faces: np.ndarray, normals: np.ndarray,
                  look, rig, poses: np.ndarray, lit: bool, want_rgb: bool, want_shaded: bool, cutout=None, behind=None):
    """``(rgb (N, H, W, 4) uint8 or None, shaded (N, H, W) uint8 or None)`` of the views
    ``poses`` (N, 4, 4) of ``rig``, from the triangle behind each pixel centre ``ids`` (N, H, W)
    (-1: none) of the normalized mesh, its unit face ``normals`` (F, 3) and its colour
    ``look`` (an :class:`~pipeline.geometry.color.Appearance`), its colour lit by the headlight
    or not (``shaded`` is the headlight term whatever ``lit`` says);
    the module docstring's rule. ``cutout``: the packed pyramids of ``look`` (computed here
    when None). ``behind`` (N, H, W) int32: the opaque triangle behind each pixel centre (the
    raster of the mesh without its ``BLEND`` faces), which a ``BLEND`` surface is composited over."""
    n, h, w = ids.shape
    v = np.ascontiguousarray(vertices, np.float64)
    f = np.ascontiguousarray(faces, np.int64)
    weld = np.unique(v, axis=0, return_inverse=True)[1].reshape(-1).astype(np.int64)   # split vertices joined
    adjacent = edge_neighbours(weld[f])
    patch = surface_patches(f, weld, adjacent, look)
    distinct = np.zeros(len(f), np.bool_)      # the first of coincident triangles (the same three corners)
    distinct[np.unique(np.sort(weld[f], axis=1), axis=0, return_index=True)[1]] = True
    texels, levels, meta = texture.pack_pyramids(look.textures, look.wraps) if cutout is None else cutout
    fx, fy, cx, cy = rig.intrinsics()
    rgb = np.zeros((n, h, w, 4) if want_rgb else (0, 0, 0, 4), np.uint8)
    shaded = np.zeros((n, h, w) if want_shaded else (0, 0, 0), np.uint8)
    empty_f = np.zeros(0, np.int32)
    _area_kernel()(np.ascontiguousarray(ids, np.int32), np.ascontiguousarray(depth, np.float32), v, f, patch, distinct,
                   np.ascontiguousarray(normals, np.float64),
                   np.ascontiguousarray(poses[:, :3, :3], np.float64),
                   np.ascontiguousarray(poses[:, :3, 3], np.float64), float(fx), float(fy), float(cx), float(cy),
                   rig.projection == "perspective", 2 if lit else (1 if want_shaded else 0),
                   np.ascontiguousarray(look.colors, np.float32), np.ascontiguousarray(look.color_index, np.int32),
                   _alphas(look), np.ascontiguousarray(look.uvs, np.float32),
                   np.ascontiguousarray(look.uv_index, np.int32),
                   np.ascontiguousarray(look.face_texture if len(look.face_texture) else empty_f, np.int32),
                   np.ascontiguousarray(look.face_mode if len(look.face_mode) else np.zeros(0, np.int8), np.int8),
                   np.ascontiguousarray(look.cutoff if len(look.cutoff) else np.zeros(0, np.float32), np.float32),
                   texels, levels, meta, ENCODE_START, ENCODE_FROM, SAMPLES, MAX_CANDIDATES, rgb, shaded,
                   np.ascontiguousarray(behind if behind is not None else np.zeros((0, 0, 0), np.int32), np.int32))
    return (rgb if want_rgb else None), (shaded if want_shaded else None)


def _alphas(look) -> np.ndarray:
    a = getattr(look, "alphas", None)
    return np.ascontiguousarray(a if a is not None and len(a) else np.zeros(0, np.float32), np.float32)


def _screen_point(v, k, r00, r01, r02, r10, r11, r12, r20, r21, r22, ox, oy, oz, fx, fy, cx, cy,
                  perspective):  # pragma: no cover - runs compiled
    """Vertex ``k``'s screen point ``(x, y, q, ok)``: pixel (row, col)'s centre is screen
    (col, row); ``q`` is 1 / -z (z orthographic: larger is nearer); ``ok`` False behind the camera."""
    dx, dy, dz = v[k, 0] - ox, v[k, 1] - oy, v[k, 2] - oz
    x = dx * r00 + dy * r10 + dz * r20
    y = dx * r01 + dy * r11 + dz * r21
    z = dx * r02 + dy * r12 + dz * r22
    if z >= 0.0:
        return 0.0, 0.0, 0.0, False
    if perspective:
        q = 1.0 / -z
        return cx + x * fx * q - 0.5, cy - y * fy * q - 0.5, q, True
    return cx + x * fx - 0.5, cy - y * fy - 0.5, z, True


def _coefficients(sx0, sy0, sx1, sy1, sx2, sy2, q0, q1, q2, coef):  # pragma: no cover - runs compiled
    """A screen triangle (corners relative to a pixel centre, their ``q``) into ``coef`` (16,):
    ``λ_i = coef[3i] x + coef[3i+1] y + coef[3i+2]`` for i = 0, 1, 2, then ``q_0..q_2``, then its
    screen box (x min, x max, y min, y max). False when it has no area on screen."""
    area = (sx1 - sx0) * (sy2 - sy0) - (sy1 - sy0) * (sx2 - sx0)
    if area == 0.0:
        return False
    inv = 1.0 / area
    # λ_i: the edge function of the edge opposite corner i, over the area (1 at corner i)
    coef[0], coef[1], coef[2] = -(sy2 - sy1) * inv, (sx2 - sx1) * inv, ((sy2 - sy1) * sx1 - (sx2 - sx1) * sy1) * inv
    coef[3], coef[4], coef[5] = -(sy0 - sy2) * inv, (sx0 - sx2) * inv, ((sy0 - sy2) * sx2 - (sx0 - sx2) * sy2) * inv
    coef[6], coef[7], coef[8] = -(sy1 - sy0) * inv, (sx1 - sx0) * inv, ((sy1 - sy0) * sx0 - (sx1 - sx0) * sy0) * inv
    coef[9], coef[10], coef[11] = q0, q1, q2
    coef[12], coef[13] = min(sx0, sx1, sx2), max(sx0, sx1, sx2)
    coef[14], coef[15] = min(sy0, sy1, sy2), max(sy0, sy1, sy2)
    return True


def _project(v, f, t, r00, r01, r02, r10, r11, r12, r20, r21, r22, ox, oy, oz, fx, fy, cx, cy, perspective, col,
             row, coef):  # pragma: no cover - runs compiled
    """Triangle ``t``'s screen barycentrics relative to pixel (row, col)'s centre into ``coef``
    (:func:`_coefficients`). False when it cannot be drawn (a corner behind the camera, or no
    area on screen)."""
    x0, y0, q0, ok0 = _screen_point(v, f[t, 0], r00, r01, r02, r10, r11, r12, r20, r21, r22, ox, oy, oz, fx, fy, cx,
                                    cy, perspective)
    x1, y1, q1, ok1 = _screen_point(v, f[t, 1], r00, r01, r02, r10, r11, r12, r20, r21, r22, ox, oy, oz, fx, fy, cx,
                                    cy, perspective)
    x2, y2, q2, ok2 = _screen_point(v, f[t, 2], r00, r01, r02, r10, r11, r12, r20, r21, r22, ox, oy, oz, fx, fy, cx,
                                    cy, perspective)
    if not (ok0 and ok1 and ok2):
        return False
    return _coefficients(x0 - col, y0 - row, x1 - col, y1 - row, x2 - col, y2 - row, q0, q1, q2, coef)


def _screen_coefficients(f, t, sx, sy, sq, front, col, row, coef):  # pragma: no cover - runs compiled
    """:func:`_project` from the view's screen points ``sx, sy, sq, front`` (V,) of every vertex."""
    a, b, c = f[t, 0], f[t, 1], f[t, 2]
    if not (front[a] and front[b] and front[c]):
        return False
    return _coefficients(sx[a] - col, sy[a] - row, sx[b] - col, sy[b] - row, sx[c] - col, sy[c] - row,
                         sq[a], sq[b], sq[c], coef)


def _depth_at(coef, x, y, perspective):  # pragma: no cover - runs compiled
    """The z-depth of a projected triangle's plane at screen offset (x, y) (inf behind the camera)."""
    l0 = coef[0] * x + coef[1] * y + coef[2]
    l1 = coef[3] * x + coef[4] * y + coef[5]
    k = l0 * coef[9] + l1 * coef[10] + (1.0 - l0 - l1) * coef[11]
    if not perspective:
        return -k
    return 1.0 / k if k > 0.0 else np.inf


def _reaches_square(coef):  # pragma: no cover - runs compiled
    """Whether a projected triangle can reach the pixel square (``|x|, |y| <= 0.5``): no edge
    function is negative over the whole square (a test of the three edges' lines, exact for
    the lines, conservative at the square's corners)."""
    for e in range(3):
        if e < 2:
            a, b, c = coef[3 * e], coef[3 * e + 1], coef[3 * e + 2]
        else:
            a, b, c = -coef[0] - coef[3], -coef[1] - coef[4], 1.0 - coef[2] - coef[5]
        if c + 0.5 * (abs(a) + abs(b)) < 0.0:
            return False
    return True


def _q_plane(coef):  # pragma: no cover - runs compiled
    """``(a, b, c)``: a projected triangle's ``q`` (:func:`_screen_point`) at screen offset (x, y)
    is ``a x + b y + c`` (``q`` is affine in screen space)."""
    return (coef[0] * coef[9] + coef[3] * coef[10] + coef[6] * coef[11],
            coef[1] * coef[9] + coef[4] * coef[10] + coef[7] * coef[11],
            coef[2] * coef[9] + coef[5] * coef[10] + coef[8] * coef[11])


def _q_range(coef):  # pragma: no cover - runs compiled
    """``(lowest, highest)`` ``q`` of a projected triangle's plane over the pixel square
    (:func:`_q_plane`)."""
    a, b, c = _q_plane(coef)
    half = 0.5 * (abs(a) + abs(b))
    return c - half, c + half


def _ray_steps(rot, view, fx, fy, cx, cy, perspective):  # pragma: no cover - runs compiled
    """The (unnormalized) ray of view ``view`` through pixel (row, col) + (y, x) is
    ``b + (col + x) dc + (row + y) dr``: returns ``b, dc, dr`` as nine scalars (orthographic:
    the view direction, and no steps)."""
    r00, r01, r02 = rot[view, 0, 0], rot[view, 0, 1], rot[view, 0, 2]
    r10, r11, r12 = rot[view, 1, 0], rot[view, 1, 1], rot[view, 1, 2]
    r20, r21, r22 = rot[view, 2, 0], rot[view, 2, 1], rot[view, 2, 2]
    if not perspective:
        return -r02, -r12, -r22, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0
    return ((0.5 - cx) / fx * r00 - (0.5 - cy) / fy * r01 - r02, (0.5 - cx) / fx * r10 - (0.5 - cy) / fy * r11 - r12,
            (0.5 - cx) / fx * r20 - (0.5 - cy) / fy * r21 - r22, r00 / fx, r10 / fx, r20 / fx,
            -r01 / fy, -r11 / fy, -r21 / fy)


def _joined(t, q, patch, normals, light, rx, ry, rz):  # pragma: no cover - runs compiled
    """Whether triangles ``t`` and ``q`` (-1: none) seen by neighbour pixels have one continuous
    colour: the same patch, and, lit (``light`` > 0), shades within 1/510 along the ray
    ``(rx, ry, rz)`` (the depths: :func:`_continuous`)."""
    if t < 0 or q < 0 or patch[t] != patch[q]:
        return False
    if light == 0:
        return True
    norm = math.sqrt(rx * rx + ry * ry + rz * rz)
    s1 = headlight((normals[t, 0] * rx + normals[t, 1] * ry + normals[t, 2] * rz) / norm)
    s2 = headlight((normals[q, 0] * rx + normals[q, 1] * ry + normals[q, 2] * rz) / norm)
    return abs(s1 - s2) <= 1.0 / 510.0


def _plane_depth(v, f, t, r00, r01, r02, r10, r11, r12, r20, r21, r22, ox, oy, oz, fx, fy, cx, cy, perspective, col,
                 row, x, y, coef):  # pragma: no cover - runs compiled
    """The z-depth of triangle ``t``'s plane at screen offset (x, y) from pixel (row, col)'s
    centre (inf when it cannot be drawn or the offset lies behind the camera)."""
    if not _project(v, f, t, r00, r01, r02, r10, r11, r12, r20, r21, r22, ox, oy, oz, fx, fy, cx, cy, perspective,
                    col, row, coef):
        return np.inf
    return _depth_at(coef, x, y, perspective)


def _continuous(t, q, dt, dq, r, c, rr, cc, v, f, r00, r01, r02, r10, r11, r12, r20, r21, r22, ox, oy, oz, fx, fy,
                cx, cy, perspective, coef):  # pragma: no cover - runs compiled
    """Whether pixel (r, c), which sees triangle ``t`` at depth ``dt``, and its neighbour (rr, cc),
    which sees ``q`` at ``dq``, see one surface without an occlusion between them: the depths
    within ``DEPTH_STEP``, or one pixel's depth within ``DEPTH_STEP`` of the other triangle's
    plane there (a steep surface: its depth changes fast, but along its plane)."""
    if abs(dt - dq) <= DEPTH_STEP:
        return True
    pt = _plane_depth(v, f, t, r00, r01, r02, r10, r11, r12, r20, r21, r22, ox, oy, oz, fx, fy, cx, cy, perspective,
                      c, r, float(cc - c), float(rr - r), coef)
    if abs(pt - dq) <= DEPTH_STEP:
        return True
    pq = _plane_depth(v, f, q, r00, r01, r02, r10, r11, r12, r20, r21, r22, ox, oy, oz, fx, fy, cx, cy, perspective,
                      cc, rr, float(c - cc), float(r - rr), coef)
    return abs(pq - dt) <= DEPTH_STEP


def _weights(coef, x, y, perspective):  # pragma: no cover - runs compiled
    """The perspective-correct barycentric weights at screen offset (x, y) of a projected triangle."""
    l0 = coef[0] * x + coef[1] * y + coef[2]
    l1 = coef[3] * x + coef[4] * y + coef[5]
    l2 = 1.0 - l0 - l1
    if not perspective:
        return l0, l1, l2
    a0, a1, a2 = l0 * coef[9], l1 * coef[10], l2 * coef[11]
    s = a0 + a1 + a2
    if s == 0.0:
        return l0, l1, l2
    return a0 / s, a1 / s, a2 / s


def _surface_alpha(t, b0, b1, b2, alphas, color_index, uvs, uv_index, face_texture, texels, levels,
                   meta):  # pragma: no cover - runs compiled
    """The alpha (factor × COLOR_0 × texture, level 0 bilinear) of triangle ``t`` at weights ``b``."""
    a = 1.0
    if alphas.shape[0] > 0:
        if color_index.shape[0] > 0:
            a = b0 * alphas[color_index[t, 0]] + b1 * alphas[color_index[t, 1]] + b2 * alphas[color_index[t, 2]]
        else:
            a = alphas[0]
    k = face_texture[t] if face_texture.shape[0] > 0 else -1
    if k >= 0 and uv_index.shape[0] > 0:
        u, vv = point_uv(t, b0, b1, b2, uvs, uv_index)
        a *= bilinear(texels, levels, meta[k, 0], meta[k, 2], meta[k, 3], u, vv)[3]
    return a


def _shade_point(t, coef, x, y, reach, perspective, dx0, dy0, dz0, dcx, dcy, dcz, drx, dry, drz, normals, light,
                 colors, color_index, uvs, uv_index, face_texture, texels, levels,
                 meta):  # pragma: no cover - runs compiled
    """Linear ``(r, g, b, shade)`` of projected triangle ``t`` at screen offset (x, y) from its
    pixel's centre: corner colours × the texture filtered over a footprint ``reach`` pixels
    wide (the UV steps to ``reach`` columns and rows on; 1: the pixel's), × the headlight when
    ``light`` is 2 (``shade``: the headlight term when ``light`` > 0, else 1)."""
    b0, b1, b2 = _weights(coef, x, y, perspective)
    b0, b1 = min(max(b0, 0.0), 1.0), min(max(b1, 0.0), 1.0)
    b2 = 1.0 - b0 - b1
    if b2 < 0.0:
        b1 += b2
        b2 = 0.0
    cr, cg, cb = point_colour(t, b0, b1, b2, colors, color_index)
    k = face_texture[t] if face_texture.shape[0] > 0 else -1
    if k >= 0 and uv_index.shape[0] > 0:
        u, vv = point_uv(t, b0, b1, b2, uvs, uv_index)
        # the footprint: where the rays ``reach`` of a column and a row on meet the plane
        e0, e1, e2 = _weights(coef, x + reach, y, perspective)
        ux, vx = point_uv(t, e0, e1, e2, uvs, uv_index)
        e0, e1, e2 = _weights(coef, x, y + reach, perspective)
        uy, vy = point_uv(t, e0, e1, e2, uvs, uv_index)
        dux, dvx, duy, dvy = ux - u, vx - vv, uy - u, vy - vv
        tr, tg, tb, _ = filtered(texels, levels, meta, k, u, vv, dux, dvx, duy, dvy)
        cr, cg, cb = cr * tr, cg * tg, cb * tb
    s = 1.0
    if light > 0:
        rx, ry, rz = dx0 + x * dcx + y * drx, dy0 + x * dcy + y * dry, dz0 + x * dcz + y * drz
        s = headlight((normals[t, 0] * rx + normals[t, 1] * ry + normals[t, 2] * rz) /
                      math.sqrt(rx * rx + ry * ry + rz * rz))
        if light == 2:
            cr, cg, cb = cr * s, cg * s, cb * s
    return cr, cg, cb, s


def _square_clip(cf, px, py, qx, qy):  # pragma: no cover - runs compiled
    """The part of the pixel square (offsets ``|x|, |y| <= 0.5`` from its centre) inside projected
    triangle ``cf`` (:func:`_project`'s coefficients): ``(area, x, y)``, its area (the square's is
    1) and centroid, by clipping the square with the triangle's three edges (where each
    ``λ_i >= 0``). ``px, py, qx, qy``: scratch (8,)."""
    px[0], py[0], px[1], py[1] = -0.5, -0.5, 0.5, -0.5
    px[2], py[2], px[3], py[3] = 0.5, 0.5, -0.5, 0.5
    n = 4
    for e in range(3):
        if e < 2:
            a, b, c = cf[3 * e], cf[3 * e + 1], cf[3 * e + 2]
        else:
            a, b, c = -cf[0] - cf[3], -cf[1] - cf[4], 1.0 - cf[2] - cf[5]
        m = 0
        for i in range(n):
            j = i + 1 if i + 1 < n else 0
            di, dj = a * px[i] + b * py[i] + c, a * px[j] + b * py[j] + c
            if di >= 0.0:
                qx[m], qy[m] = px[i], py[i]
                m += 1
            if (di >= 0.0) != (dj >= 0.0):
                s = di / (di - dj)
                qx[m], qy[m] = px[i] + s * (px[j] - px[i]), py[i] + s * (py[j] - py[i])
                m += 1
        if m < 3:
            return 0.0, 0.0, 0.0
        for i in range(m):
            px[i], py[i] = qx[i], qy[i]
        n = m
    twice, sx, sy = 0.0, 0.0, 0.0
    for i in range(n):
        j = i + 1 if i + 1 < n else 0
        cross = px[i] * py[j] - px[j] * py[i]
        twice += cross
        sx += (px[i] + px[j]) * cross
        sy += (py[i] + py[j]) * cross
    if twice <= 0.0:
        return 0.0, 0.0, 0.0
    return 0.5 * twice, sx / (3.0 * twice), sy / (3.0 * twice)


def _clip_span(a, b, neg_inv, lo, hi):  # pragma: no cover - runs compiled
    """The span ``[lo, hi]`` of a sample row clipped to where ``a x + b >= 0`` (``neg_inv``:
    ``-1 / a``); ``lo > hi`` when nothing is left."""
    if a > 0.0:
        return max(lo, b * neg_inv), hi
    if a < 0.0:
        return lo, min(hi, b * neg_inv)
    if b < 0.0:
        return 1.0, 0.0
    return lo, hi


def _cover(ccoef, cand, k0, k1, offs, best_key, best_of, perspective, face_mode, cutoff, alphas, color_index, uvs,
           uv_index, face_texture, texels, levels, meta):  # pragma: no cover - runs compiled
    """Candidates ``k0..k1`` over the pixel's ``ns × ns`` samples (at offsets ``offs`` (ns,) from
    its centre along each axis): each sample keeps the nearest that covers it (and passes its
    ``MASK`` test) in ``best_key`` (its ``q``) and ``best_of`` (the candidate)."""
    ns = offs.shape[0]
    has_mode = face_mode.shape[0] > 0
    for k in range(k0, k1):
        cf = ccoef[k]
        p = cand[k]
        masked = has_mode and face_mode[p] == 1
        a0, a1 = cf[0], cf[3]
        a2 = -a0 - a1
        n0 = -1.0 / a0 if a0 != 0.0 else 0.0
        n1 = -1.0 / a1 if a1 != 0.0 else 0.0
        n2 = -1.0 / a2 if a2 != 0.0 else 0.0
        # the rows its screen box reaches (each sample is tested exactly below; the bounds only skip)
        j0 = max(int(math.ceil((cf[14] + 0.5) * ns - 0.5 - 1e-7)), 0)
        j1 = min(int(math.floor((cf[15] + 0.5) * ns - 0.5 + 1e-7)), ns - 1)
        for j in range(j0, j1 + 1):
            y = offs[j]
            # the samples of this row inside the triangle: lambda_e = a_e x + b_e >= 0
            b0, b1 = cf[1] * y + cf[2], cf[4] * y + cf[5]
            b2 = 1.0 - b0 - b1
            lo, hi = _clip_span(a0, b0, n0, -0.5, 0.5)
            lo, hi = _clip_span(a1, b1, n1, lo, hi)
            lo, hi = _clip_span(a2, b2, n2, lo, hi)
            if lo > hi:
                continue
            i0 = max(int(math.ceil((lo + 0.5) * ns - 0.5 - 1e-7)), 0)
            i1 = min(int(math.floor((hi + 0.5) * ns - 0.5 + 1e-7)), ns - 1)
            for i in range(i0, i1 + 1):
                slot = j * ns + i
                x = offs[i]
                l0, l1 = a0 * x + b0, a1 * x + b1
                l2 = 1.0 - l0 - l1
                if l0 < 0.0 or l1 < 0.0 or l2 < 0.0:
                    continue
                kk = l0 * cf[9] + l1 * cf[10] + l2 * cf[11]
                if kk <= best_key[slot]:
                    continue
                if masked:
                    w0, w1, w2 = _weights(cf, x, y, perspective)
                    if _surface_alpha(p, w0, w1, w2, alphas, color_index, uvs, uv_index, face_texture, texels,
                                      levels, meta) < cutoff[p]:
                        continue
                best_key[slot] = kk
                best_of[slot] = k


def _mark_edges(view, ids, depth, v, f, patch, normals, light, face_mode, rot, centre, fx, fy, cx, cy, perspective,
                r_lo, r_hi, c_lo, c_hi, edge, coef):  # pragma: no cover - runs compiled
    """``edge`` (H, W) int8 over rows ``r_lo..r_hi``, columns ``c_lo..c_hi`` of view ``view``:
    the kind of edge at both ends of each link (to the right, down-left, down, down-right)
    whose two pixels do not see one continuous surface, the larger kind kept:
    ``GEOMETRY_EDGE`` where they do not see one surface without an occlusion between them
    (background, outside the image, or not :func:`_continuous`), else ``COLOUR_EDGE`` where
    its colour does not continue (not :func:`_joined`); and ``GEOMETRY_EDGE`` at pixels of a
    ``MASK`` or ``BLEND`` triangle. ``coef``: scratch (16,)."""
    h, w = ids.shape[1], ids.shape[2]
    has_mode = face_mode.shape[0] > 0
    r00, r01, r02 = rot[view, 0, 0], rot[view, 0, 1], rot[view, 0, 2]
    r10, r11, r12 = rot[view, 1, 0], rot[view, 1, 1], rot[view, 1, 2]
    r20, r21, r22 = rot[view, 2, 0], rot[view, 2, 1], rot[view, 2, 2]
    ox, oy, oz = centre[view, 0], centre[view, 1], centre[view, 2]
    bx, by, bz, dcx, dcy, dcz, drx, dry, drz = _ray_steps(rot, view, fx, fy, cx, cy, perspective)
    for r in range(r_lo, r_hi + 1):
        for c in range(c_lo, c_hi + 1):
            edge[r, c] = 0
    for r in range(r_lo, r_hi + 1):
        for c in range(c_lo, c_hi + 1):
            t = ids[view, r, c]
            if t >= 0 and has_mode and face_mode[t] != 0:
                edge[r, c] = GEOMETRY_EDGE
            rx, ry, rz = bx + c * dcx + r * drx, by + c * dcy + r * dry, bz + c * dcz + r * drz
            for link in range(4):
                rr = r if link == 0 else r + 1
                cc = c + 1 if link == 0 or link == 3 else (c - 1 if link == 1 else c)
                inside = rr < h and 0 <= cc < w
                q = ids[view, rr, cc] if inside else -1
                if q == t:
                    continue
                if t < 0 or q < 0 or not _continuous(t, q, depth[view, r, c], depth[view, rr, cc], r, c, rr, cc, v,
                                                     f, r00, r01, r02, r10, r11, r12, r20, r21, r22, ox, oy, oz,
                                                     fx, fy, cx, cy, perspective, coef):
                    kind = GEOMETRY_EDGE
                elif not _joined(t, q, patch, normals, light, rx, ry, rz):
                    kind = COLOUR_EDGE
                else:
                    continue
                edge[r, c] = max(edge[r, c], kind)
                if inside:
                    edge[rr, cc] = max(edge[rr, cc], kind)


def _area_loop(ids, depth, v, f, patch, distinct, normals, rot, centre, fx, fy, cx, cy, perspective, light, colors,
               color_index, alphas, uvs, uv_index, face_texture, face_mode, cutoff, texels, levels, meta, start,
               threshold, ns, max_cand, rgb, shaded, behind):  # pragma: no cover - runs compiled
    n, h, w = ids.shape
    want_rgb, want_s = rgb.shape[0] > 0, shaded.shape[0] > 0
    has_mode = face_mode.shape[0] > 0
    coef = np.empty(16)
    cand = np.empty(max_cand, np.int64)
    ccoef = np.empty((max_cand, 16))
    count = np.empty(max_cand)      # per candidate: its share of the pixel, in samples
    sumx = np.empty(max_cand)
    sumy = np.empty(max_cand)
    total = ns * ns
    best_key = np.empty(total)
    best_of = np.empty(total, np.int64)
    offs = np.empty(ns)             # the samples' offsets from the pixel centre along each axis
    for i in range(ns):
        offs[i] = (i + 0.5) / ns - 0.5
    elist = np.empty((h * w, 3), np.int64)
    edge = np.zeros((h, w), np.int8)
    at = np.full((h, w), -1, np.int64)   # each edge pixel's place in elist
    near_q = np.empty(h * w)             # per edge pixel: the least q a candidate may have (_candidates)
    near = np.empty((h * w, 2))          # per edge pixel: the least and greatest depth its 3x3 centres see
    seen = np.empty((h * w, 9), np.int64)   # per edge pixel: the triangles its 3x3 centres see
    nseen = np.empty(h * w, np.int64)
    marked = np.zeros((h + 1, w + 1), np.int64)
    edges = np.empty((3, 5))
    clip = np.empty((4, 8))         # _square_clip's polygons
    nv = v.shape[0]
    sx, sy, sq = np.empty(nv), np.empty(nv), np.empty(nv)   # the view's screen points of every vertex
    front = np.empty(nv, np.bool_)
    for view in range(n):
        r00, r01, r02 = rot[view, 0, 0], rot[view, 0, 1], rot[view, 0, 2]
        r10, r11, r12 = rot[view, 1, 0], rot[view, 1, 1], rot[view, 1, 2]
        r20, r21, r22 = rot[view, 2, 0], rot[view, 2, 1], rot[view, 2, 2]
        ox, oy, oz = centre[view, 0], centre[view, 1], centre[view, 2]
        bx, by, bz, dcx, dcy, dcz, drx, dry, drz = _ray_steps(rot, view, fx, fy, cx, cy, perspective)
        # the rows and columns that hold hits, and one more around them
        r_lo, r_hi, c_lo, c_hi = h, -1, w, -1
        for r in range(h):
            for c in range(w):
                if ids[view, r, c] >= 0:
                    r_lo, r_hi = min(r_lo, r), max(r_hi, r)
                    c_lo, c_hi = min(c_lo, c), max(c_hi, c)
        r_lo, r_hi = max(r_lo - 1, 0), min(r_hi + 1, h - 1)
        c_lo, c_hi = max(c_lo - 1, 0), min(c_hi + 1, w - 1)
        _mark_edges(view, ids, depth, v, f, patch, normals, light, face_mode, rot, centre, fx, fy, cx, cy,
                    perspective, r_lo, r_hi, c_lo, c_hi, edge, coef)
        last_t, last_r, last_c, last_ok = -1, 0, 0, False
        ne = 0
        for r in range(r_lo, r_hi + 1):
            for c in range(c_lo, c_hi + 1):
                t = ids[view, r, c]
                if edge[r, c] == 0 and t < 0:
                    continue
                uniform = edge[r, c] == 0
                dx0, dy0, dz0 = bx + c * dcx + r * drx, by + c * dcy + r * dry, bz + c * dcz + r * drz
                if uniform and t == last_t and last_ok:
                    # the same triangle as the last uniform pixel: its coefficients moved to this centre
                    mx, my = float(c - last_c), float(r - last_r)
                    for e in range(3):
                        coef[3 * e + 2] += coef[3 * e] * mx + coef[3 * e + 1] * my
                    coef[12] -= mx
                    coef[13] -= mx
                    coef[14] -= my
                    coef[15] -= my
                    last_r, last_c = r, c
                elif uniform:
                    last_t, last_r, last_c = t, r, c
                    last_ok = _project(v, f, t, r00, r01, r02, r10, r11, r12, r20, r21, r22, ox, oy, oz,
                                       fx, fy, cx, cy, perspective, c, r, coef)
                if uniform and last_ok:
                    cr, cg, cb, s = _shade_point(t, coef, 0.0, 0.0, 1.0, perspective, dx0, dy0, dz0, dcx, dcy, dcz,
                                                 drx, dry, drz, normals, light, colors, color_index, uvs, uv_index,
                                                 face_texture, texels, levels, meta)
                    if want_rgb:
                        rgb[view, r, c, 0] = encode8(cr, start, threshold)
                        rgb[view, r, c, 1] = encode8(cg, start, threshold)
                        rgb[view, r, c, 2] = encode8(cb, start, threshold)
                        rgb[view, r, c, 3] = 255
                    if want_s:
                        shaded[view, r, c] = int(255.0 * s + 0.5)
                    continue
                # an edge pixel: done after the view's other pixels (_edge_pixels)
                last_t = -1      # coef is overwritten there
                elist[ne, 0] = r
                elist[ne, 1] = c
                elist[ne, 2] = edge[r, c]
                ne += 1
        for k in range(nv):
            sx[k], sy[k], sq[k], front[k] = _screen_point(v, k, r00, r01, r02, r10, r11, r12, r20, r21, r22, ox, oy,
                                                          oz, fx, fy, cx, cy, perspective)
        for k in range(ne):
            r, c = elist[k, 0], elist[k, 1]
            at[r, c] = k
            lo, hi, nseen[k], full = _neighbourhood(view, r, c, ids, depth, seen[k])
            near[k, 0], near[k, 1] = lo, hi
            near_q[k] = -np.inf if not full else (1.0 / (hi + DEPTH_STEP) if perspective else -(hi + DEPTH_STEP))
        for r in range(h):
            for c in range(w):
                marked[r + 1, c + 1] = marked[r, c + 1] + marked[r + 1, c] - marked[r, c] + (1 if at[r, c] >= 0 else 0)
        first, tris = _candidates(ne, f, distinct, sx, sy, sq, front, at, marked, near_q, perspective, coef, edges)
        _edge_pixels(view, elist, ne, first, tris, near, seen, nseen, v, f, normals, rot, centre, fx, fy, cx, cy,
                     perspective, light, colors, color_index, alphas, uvs, uv_index, face_texture, face_mode, cutoff,
                     texels, levels, meta, start, threshold, offs, max_cand, rgb, shaded, coef, cand, ccoef, count,
                     sumx, sumy, best_key, best_of, sx, sy, sq, front, behind, clip)
        for k in range(ne):
            at[elist[k, 0], elist[k, 1]] = -1


def _neighbourhood(view, r, c, ids, depth, seen):  # pragma: no cover - runs compiled
    """Pixel (r, c)'s 3×3 neighbourhood in view ``view``, walked once: ``(lo, hi, hits, full)``,
    the least and greatest depth its centres see, how many of them hit, and whether all nine
    hit (none lies outside the image); the triangles they see into ``seen`` (9,), row by row."""
    h, w = ids.shape[1], ids.shape[2]
    lo, hi = np.inf, -np.inf
    hits = 0
    for rr in range(r - 1, r + 2):
        for cc in range(c - 1, c + 2):
            if 0 <= rr < h and 0 <= cc < w and ids[view, rr, cc] >= 0:
                lo, hi = min(lo, depth[view, rr, cc]), max(hi, depth[view, rr, cc])
                seen[hits] = ids[view, rr, cc]
                hits += 1
    return lo, hi, hits, hits == 9


def _edges_by_y(x0, y0, x1, y1, x2, y2, edges):  # pragma: no cover - runs compiled
    """A screen triangle's three edges into ``edges`` (3, 5): per edge ``(x, y)`` of its upper
    end, ``(x, y)`` of its lower, and its ``dx / dy`` (0 for a level edge)."""
    for e in range(3):
        if e == 0:
            ax, ay, bx, by = x0, y0, x1, y1
        elif e == 1:
            ax, ay, bx, by = x1, y1, x2, y2
        else:
            ax, ay, bx, by = x2, y2, x0, y0
        if ay > by:
            ax, ay, bx, by = bx, by, ax, ay
        edges[e, 0], edges[e, 1], edges[e, 2], edges[e, 3] = ax, ay, bx, by
        edges[e, 4] = (bx - ax) / (by - ay) if by > ay else 0.0


def _strip_span(edges, lo, hi):  # pragma: no cover - runs compiled
    """``(x min, x max)`` of a screen triangle's part in the strip ``lo <= y <= hi`` (``min > max``
    when it has none): the ends of its three edges (:func:`_edges_by_y`) clipped to the strip."""
    x_lo, x_hi = np.inf, -np.inf
    for e in range(3):
        ax, ay, bx, by, slope = edges[e, 0], edges[e, 1], edges[e, 2], edges[e, 3], edges[e, 4]
        if by < lo or ay > hi:
            continue
        if by == ay:
            x_lo, x_hi = min(x_lo, ax, bx), max(x_hi, ax, bx)
            continue
        xa = ax + (max(ay, lo) - ay) * slope
        xb = ax + (min(by, hi) - ay) * slope
        x_lo, x_hi = min(x_lo, xa, xb), max(x_hi, xa, xb)
    return x_lo, x_hi


def _candidates(ne, f, distinct, sx, sy, sq, front, at, marked, near_q, perspective, coef,
                edges):  # pragma: no cover - runs compiled
    """The triangles that may be seen in each edge pixel's square: ``(first (ne + 1,), tris)``,
    edge pixel ``k``'s ``tris[first[k]:first[k + 1]]`` in triangle order: every triangle whose
    part in the pixel's row reaches its square (:func:`_strip_span`), except all but the first
    of coincident triangles (``distinct`` (F,) False: the same three corners) and those whose
    plane's nearest ``q`` over the square is below ``near_q[k]`` (more than ``DEPTH_STEP``
    behind the farthest surface the 3×3 neighbourhood's centres see, where all of them hit;
    else -inf). ``sx, sy, sq, front`` (V,): the view's screen points; ``at`` (H, W): each edge
    pixel's index (-1: none); ``marked`` (H + 1, W + 1): the edge pixels' summed-area table;
    ``coef``, ``edges``: scratch (16,), (3, 5)."""
    h, w = at.shape
    cap = 16 * ne + 16
    pair_k = np.empty(cap, np.int64)
    pair_t = np.empty(cap, np.int64)
    pairs = 0
    for t in range(f.shape[0]):
        a, b, c = f[t, 0], f[t, 1], f[t, 2]
        if not (distinct[t] and front[a] and front[b] and front[c]):
            continue
        r_lo = max(int(math.ceil(min(sy[a], sy[b], sy[c]) - 0.5)), 0)
        r_hi = min(int(math.floor(max(sy[a], sy[b], sy[c]) + 0.5)), h - 1)
        c_lo = max(int(math.ceil(min(sx[a], sx[b], sx[c]) - 0.5)), 0)
        c_hi = min(int(math.floor(max(sx[a], sx[b], sx[c]) + 0.5)), w - 1)
        if r_lo > r_hi or c_lo > c_hi or marked[r_hi + 1, c_hi + 1] - marked[r_lo, c_hi + 1] - \
                marked[r_hi + 1, c_lo] + marked[r_lo, c_lo] == 0:
            continue                # no edge pixel in its box
        if not _coefficients(sx[a], sy[a], sx[b], sy[b], sx[c], sy[c], sq[a], sq[b], sq[c], coef):
            continue
        # its plane's q on screen; the nearest over a pixel square is at a corner
        qa, qb, qc = _q_plane(coef)
        qc += 0.5 * (abs(qa) + abs(qb))
        _edges_by_y(sx[a], sy[a], sx[b], sy[b], sx[c], sy[c], edges)
        for r in range(r_lo, r_hi + 1):
            # the columns whose squares the triangle's part in this row's strip reaches
            x_lo, x_hi = _strip_span(edges, r - 0.5, r + 0.5)
            for col in range(max(int(math.ceil(x_lo - 0.5)), c_lo), min(int(math.floor(x_hi + 0.5)), c_hi) + 1):
                k = at[r, col]
                if k < 0 or qa * col + qb * r + qc < near_q[k]:
                    continue        # not an edge pixel, or behind the surface every centre around sees
                if pairs == cap:
                    cap *= 2
                    grown_k, grown_t = np.empty(cap, np.int64), np.empty(cap, np.int64)
                    grown_k[:pairs], grown_t[:pairs] = pair_k[:pairs], pair_t[:pairs]
                    pair_k, pair_t = grown_k, grown_t
                pair_k[pairs], pair_t[pairs] = k, t
                pairs += 1
    first = np.zeros(ne + 1, np.int64)
    for i in range(pairs):
        first[pair_k[i] + 1] += 1
    for k in range(ne):
        first[k + 1] += first[k]
    tris = np.empty(pairs, np.int64)
    fill = first[:ne].copy()
    for i in range(pairs):
        tris[fill[pair_k[i]]] = pair_t[i]
        fill[pair_k[i]] += 1
    return first, tris


def _project_candidates(mine, f, sx, sy, sq, front, c, r, pcoef, pok):  # pragma: no cover - runs compiled
    """An edge pixel's candidates ``mine`` (M,), projected relative to its centre (r, c) once for
    both of its paths: ``pcoef[i]`` (:func:`_coefficients`) and ``pok[i]``, whether candidate
    ``i`` can be drawn and reaches the pixel square (:func:`_reaches_square`)."""
    for i in range(mine.shape[0]):
        pok[i] = _screen_coefficients(f, mine[i], sx, sy, sq, front, c, r, pcoef[i]) and _reaches_square(pcoef[i])


def _exact_areas(mine, pcoef, pok, lo, hi, perspective, total, cand, ccoef, count, sumx, sumy,
                 clip):  # pragma: no cover - runs compiled
    """An edge pixel by exact areas: its candidates ``mine`` (projected: :func:`_project_candidates`)
    clipped to the pixel square (:func:`_square_clip`), those whose part's centroid lies within
    ``DEPTH_STEP`` of the depths ``lo..hi`` the 3×3 neighbourhood's centres see, when their areas
    add up to the square's (within ``TILES``). Fills ``cand``, ``ccoef`` and, in samples of
    ``total``, ``count`` and the centroid sums ``sumx``, ``sumy`` as the sampling does; returns
    how many candidates it kept, 0 when they do not tile the square."""
    m = 0
    area = 0.0
    for i in range(mine.shape[0]):
        if not pok[i]:
            continue
        coef = pcoef[i]
        q_lo, q_hi = _q_range(coef)
        if perspective:   # its plane's depths over the square, 1 / q, against the neighbourhood's
            if q_hi <= 0.0 or 1.0 / q_hi > hi + DEPTH_STEP or (q_lo > 0.0 and 1.0 / q_lo < lo - DEPTH_STEP):
                continue
        elif -q_hi > hi + DEPTH_STEP or -q_lo < lo - DEPTH_STEP:
            continue
        a, x, y = _square_clip(coef, clip[0], clip[1], clip[2], clip[3])
        if a <= 0.0:
            continue
        z = _depth_at(coef, x, y, perspective)
        if z < lo - DEPTH_STEP or z > hi + DEPTH_STEP:
            continue          # a surface behind (or in front of) the one the centres see
        if m >= cand.shape[0]:
            return 0
        cand[m] = mine[i]
        ccoef[m, :] = coef
        count[m] = a * total
        sumx[m] = x * a * total
        sumy[m] = y * a * total
        area += a
        m += 1
        if area > 1.0 + TILES:
            return 0          # overlapping parts: a fold, or a surface close behind
    return m if abs(area - 1.0) <= TILES else 0


def _compact(m, cand, ccoef, best_of, keep):  # pragma: no cover - runs compiled
    """Drop the candidates ``0..m`` that hold no sample (``best_of``), keeping the order;
    ``keep``: scratch (m,). Returns how many are left."""
    for k in range(m):
        keep[k] = 0
    for slot in range(best_of.shape[0]):
        if best_of[slot] >= 0:
            keep[best_of[slot]] = 1
    left = 0
    for k in range(m):
        if keep[k] > 0:
            cand[left] = cand[k]
            ccoef[left, :] = ccoef[k]
            keep[k] = left
            left += 1
    for slot in range(best_of.shape[0]):
        if best_of[slot] >= 0:
            best_of[slot] = keep[best_of[slot]]
    return left


def _edge_pixels(view, elist, ne, first, tris, near, seen, nseen, v, f, normals, rot, centre, fx, fy, cx, cy,
                 perspective, light, colors, color_index, alphas, uvs, uv_index, face_texture, face_mode, cutoff,
                 texels, levels, meta, start, threshold, offs, max_cand, rgb, shaded, coef, cand, ccoef, count, sumx,
                 sumy, best_key, best_of, sx, sy, sq, front, behind, clip):  # pragma: no cover - runs compiled
    """The edge pixels ``elist[:ne]`` (row, col, kind) of view ``view``, each over its candidate
    triangles ``tris[first[k]:first[k + 1]]`` (:func:`_candidates`): the module docstring's
    exact areas (``COLOUR_EDGE``, when they tile the square) or samples (at offsets ``offs``
    from the pixel centre along each axis). ``near[k]``, ``seen[k, :nseen[k]]``: the least and
    greatest depth and the triangles edge pixel ``k``'s 3×3 centres see (:func:`_neighbourhood`)."""
    ns = offs.shape[0]
    want_rgb, want_s = rgb.shape[0] > 0, shaded.shape[0] > 0
    has_mode = face_mode.shape[0] > 0
    total = ns * ns
    r00, r01, r02 = rot[view, 0, 0], rot[view, 0, 1], rot[view, 0, 2]
    r10, r11, r12 = rot[view, 1, 0], rot[view, 1, 1], rot[view, 1, 2]
    r20, r21, r22 = rot[view, 2, 0], rot[view, 2, 1], rot[view, 2, 2]
    ox, oy, oz = centre[view, 0], centre[view, 1], centre[view, 2]
    bx, by, bz, dcx, dcy, dcz, drx, dry, drz = _ray_steps(rot, view, fx, fy, cx, cy, perspective)
    keep = np.empty(max_cand, np.int64)
    most = 0
    for e_ in range(ne):
        most = max(most, first[e_ + 1] - first[e_])
    pcoef = np.empty((most, 16))     # the pixel's candidates projected (_project_candidates)
    pok = np.empty(most, np.bool_)
    for e_ in range(ne):
        r, c = elist[e_, 0], elist[e_, 1]
        dx0, dy0, dz0 = bx + c * dcx + r * drx, by + c * dcy + r * dry, bz + c * dcz + r * drz
        mine = tris[first[e_]:first[e_ + 1]]
        _project_candidates(mine, f, sx, sy, sq, front, c, r, pcoef, pok)
        m = 0
        if elist[e_, 2] == COLOUR_EDGE:
            # only colour changes here: the exact areas, when the candidates tile the square
            m = _exact_areas(mine, pcoef, pok, near[e_, 0], near[e_, 1], perspective, total, cand, ccoef, count,
                             sumx, sumy, clip)
        if m == 0:
            # SAMPLES x SAMPLES samples, each the nearest candidate that covers it; the
            # candidates in batches of max_cand, those that hold no sample dropped between
            for k in range(total):
                best_key[k] = -np.inf
                best_of[k] = -1
            # first the triangles the 3x3 neighbourhood's centres see (the likely winners), then the
            # rest, each skipped when its plane over the square is nowhere nearer than every
            # sample's winner so far
            for second in range(2):
                floor = -np.inf
                if second == 1:
                    floor = np.inf
                    for k in range(total):
                        floor = min(floor, best_key[k])
                j, j_end = 0, mine.shape[0]
                while True:
                    k0 = m
                    while j < j_end and m < max_cand:
                        p = mine[j]
                        j += 1
                        known = False
                        for i in range(nseen[e_]):
                            if seen[e_, i] == p:
                                known = True
                        if known == (second == 1) or not pok[j - 1] or _q_range(pcoef[j - 1])[1] <= floor:
                            continue
                        cand[m] = p
                        ccoef[m, :] = pcoef[j - 1]
                        m += 1
                    _cover(ccoef, cand, k0, m, offs, best_key, best_of, perspective, face_mode, cutoff, alphas,
                           color_index, uvs, uv_index, face_texture, texels, levels, meta)
                    if j >= j_end:
                        break
                    m = _compact(m, cand, ccoef, best_of, keep)
                    if second == 1:
                        floor = np.inf
                        for k in range(total):
                            floor = min(floor, best_key[k])
            covered = 0
            for k in range(m):
                count[k] = 0
                sumx[k] = 0.0
                sumy[k] = 0.0
            for jj in range(ns):
                for i in range(ns):
                    k = best_of[jj * ns + i]
                    if k >= 0:
                        count[k] += 1
                        sumx[k] += offs[i]
                        sumy[k] += offs[jj]
                        covered += 1
            if covered == 0:
                continue
        # premultiplied sums: an opaque triangle adds its colour per sample; a BLEND one adds
        # alpha x its colour + (1 - alpha) x the opaque surface behind the pixel centre
        ar = ag = ab = asum = weight = 0.0
        behind_done = False
        br = bg = bb = bcov = 0.0
        for k in range(m):
            if count[k] == 0:
                continue
            p = cand[k]
            x, y = sumx[k] / count[k], sumy[k] / count[k]
            cr, cg, cb, s = _shade_point(p, ccoef[k], x, y, math.sqrt(count[k] / total), perspective, dx0, dy0, dz0,
                                         dcx, dcy, dcz, drx, dry, drz, normals, light, colors, color_index, uvs,
                                         uv_index, face_texture, texels, levels, meta)
            a = 1.0
            if has_mode and face_mode[p] == 2:
                w0, w1, w2 = _weights(ccoef[k], x, y, perspective)
                a = min(max(_surface_alpha(p, w0, w1, w2, alphas, color_index, uvs, uv_index, face_texture, texels,
                                           levels, meta), 0.0), 1.0)
                if not behind_done:
                    behind_done = True
                    tb = behind[view, r, c] if behind.shape[0] > 0 else -1
                    if tb >= 0 and _project(v, f, tb, r00, r01, r02, r10, r11, r12, r20, r21, r22, ox, oy, oz, fx, fy,
                                            cx, cy, perspective, c, r, coef):
                        br, bg, bb, _ = _shade_point(tb, coef, 0.0, 0.0, 1.0, perspective, dx0, dy0, dz0, dcx, dcy, dcz,
                                                     drx, dry, drz, normals, light, colors, color_index, uvs, uv_index,
                                                     face_texture, texels, levels, meta)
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
            rgb[view, r, c, 0] = encode8(ar / weight, start, threshold)
            rgb[view, r, c, 1] = encode8(ag / weight, start, threshold)
            rgb[view, r, c, 2] = encode8(ab / weight, start, threshold)
            rgb[view, r, c, 3] = int(255.0 * weight / total + 0.5)
        if want_s:
            shaded[view, r, c] = int(255.0 * asum / total + 0.5)


_area_kernel = lazy_njit(_area_loop, helpers=(headlight, *HELPERS, point_colour, point_uv, _screen_point, _coefficients,
                                              _project, _screen_coefficients, _depth_at, _reaches_square, _q_plane,
                                              _q_range, _ray_steps, _joined, _plane_depth, _continuous, _weights,
                                              _surface_alpha, _shade_point, _square_clip, _clip_span, _cover, encode8,
                                              _mark_edges, _neighbourhood, _edges_by_y, _strip_span, _candidates,
                                              _project_candidates, _exact_areas, _compact, _edge_pixels),
                         inline=(headlight, *HELPERS, point_colour, point_uv, _screen_point, _coefficients, _project,
                                 _screen_coefficients, _depth_at, _reaches_square, _q_plane, _q_range, _ray_steps,
                                 _joined, _plane_depth, _continuous, _weights, encode8, _shade_point, _square_clip,
                                 _clip_span, _neighbourhood, _edges_by_y, _strip_span, _project_candidates),
                         error_model="numpy")
