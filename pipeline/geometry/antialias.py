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

import functools
import math
from collections import namedtuple

import numpy as np

from ..core.jit import lazy_njit
from . import texture
from .attributes import point_colour, point_uv
from .shading import headlight
from .srgb import ENCODE_FROM, ENCODE_START, encode8
from .texture import HELPERS, bilinear, filtered

SAMPLES = 8          # per axis at an edge pixel: 64 samples, one bit each of a uint64 mask
MAX_PARTS = 64       # exact parts held per colour-edge pixel (more: its samples are used)
DEPTH_STEP = 0.02    # neighbour pixels farther apart in depth (object units) are an occlusion edge
TILES = 1e-7         # |sum of the candidates' clipped areas - 1| within which they tile the pixel square
COLOUR_EDGE, GEOMETRY_EDGE = 1, 2   # the kinds of edge pixel (_mark_edges; a pixel of both is a geometry edge)
STEPS = ("classify", "interior", "rasterize", "exact", "resolve")   # the kernel's steps, in order (``upto``)

Camera = namedtuple("Camera", "rot centre fx fy cx cy perspective")
Camera.__doc__ = """The views: ``rot`` (N, 3, 3) camera-to-object rotations, ``centre`` (N, 3)
camera centres, the intrinsics ``fx, fy, cx, cy`` (pixels), ``perspective`` (else orthographic)."""
Mesh = namedtuple("Mesh", "v f patch distinct normals")
Mesh.__doc__ = """The normalized mesh: ``v`` (V, 3), ``f`` (F, 3) int64, each face's surface
``patch`` (F,) int64 (:func:`surface_patches`), ``distinct`` (F,) bool (False: a coincident
copy of an earlier face), unit face ``normals`` (F, 3)."""
Look = namedtuple("Look", "colors color_index alphas uvs uv_index face_texture face_mode cutoff texels levels meta sums")
Look.__doc__ = """An :class:`~pipeline.geometry.color.Appearance` as arrays (empty where it has
none) with its textures packed (:func:`pipeline.geometry.texture.pack_pyramids`)."""
Frame = namedtuple("Frame", "ids depth behind")
Frame.__doc__ = """The rasterizer's output: ``ids`` (N, H, W) int32 the triangle behind each
pixel centre (-1: none), ``depth`` (N, H, W) float32, ``behind`` (N, H, W) int32 the opaque
triangle behind each centre where the mesh has ``BLEND`` faces (else (0, 0, 0))."""
Target = namedtuple("Target", "rgb shaded start threshold counts")
Target.__doc__ = """The outputs, ``rgb`` (N, H, W, 4) and ``shaded`` (N, H, W) uint8 ((0, ...)
when not wanted), the sRGB encoder's tables (:func:`pipeline.geometry.srgb.encode8`) and
``counts`` (4,) int64 summed over the views: pixels hit, edge pixels, colour-edge pixels,
colour-edge pixels whose exact parts tile the square (:func:`pixel_kinds`)."""
Points = namedtuple("Points", "x y q front")
Points.__doc__ = """One view's screen points of every vertex (V,): ``x, y`` (pixel (row, col)'s
centre is (col, row)), ``q`` (1 / -z; orthographic: z) and ``front`` (False: behind the camera)."""
Grid = namedtuple("Grid", "offs spans pop xsum")
Grid.__doc__ = """The samples of an edge pixel: ``offs`` (8,) offsets from its centre along each
axis; ``spans`` (8, 8, 8) uint64 the mask of samples ``i0..i1`` of row ``j``; per 8-bit row
pattern ``pop`` (256,) its sample count and ``xsum`` (256,) the sum of its samples' x offsets."""


@functools.cache
def sample_grid() -> Grid:
    """The :class:`Grid` of ``SAMPLES × SAMPLES`` samples (row-major bits: sample (j, i) is bit
    ``8 j + i``)."""
    ns = SAMPLES
    offs = (np.arange(ns) + 0.5) / ns - 0.5
    spans = np.zeros((ns, ns, ns), np.uint64)
    for j in range(ns):
        for i0 in range(ns):
            for i1 in range(i0, ns):
                spans[j, i0, i1] = np.uint64(sum(1 << (8 * j + i) for i in range(i0, i1 + 1)))
    bits = (np.arange(256)[:, None] >> np.arange(8)[None, :]) & 1
    return Grid(offs, spans, bits.sum(1).astype(np.int64), (bits * offs[None, :]).sum(1))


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
                  look, rig, poses: np.ndarray, lit: bool, want_rgb: bool, want_shaded: bool, cutout=None, behind=None,
                  upto: int = len(STEPS), counts: np.ndarray | None = None):
    """``(rgb (N, H, W, 4) uint8 or None, shaded (N, H, W) uint8 or None)`` of the views
    ``poses`` (N, 4, 4) of ``rig``, from the triangle behind each pixel centre ``ids`` (N, H, W)
    (-1: none) of the normalized mesh, its unit face ``normals`` (F, 3) and its colour
    ``look`` (an :class:`~pipeline.geometry.color.Appearance`), its colour lit by the headlight
    or not (``shaded`` is the headlight term whatever ``lit`` says);
    the module docstring's rule. ``cutout``: the packed pyramids of ``look`` (computed here
    when None). ``behind`` (N, H, W) int32: the opaque triangle behind each pixel centre (the
    raster of the mesh without its ``BLEND`` faces), which a ``BLEND`` surface is composited over.
    ``upto``: run only the first ``upto`` of :data:`STEPS` (a profile's switch; the output is
    then partial); ``counts``: (4,) int64 that the pass adds its pixel counts to (:class:`Target`)."""
    n, h, w = ids.shape
    v = np.ascontiguousarray(vertices, np.float64)
    f = np.ascontiguousarray(faces, np.int64)
    weld = np.unique(v, axis=0, return_inverse=True)[1].reshape(-1).astype(np.int64)   # split vertices joined
    adjacent = edge_neighbours(weld[f])
    distinct = np.zeros(len(f), np.bool_)      # the first of coincident triangles (the same three corners)
    distinct[np.unique(np.sort(weld[f], axis=1), axis=0, return_index=True)[1]] = True
    mesh = Mesh(v, f, surface_patches(f, weld, adjacent, look), distinct, np.ascontiguousarray(normals, np.float64))
    fx, fy, cx, cy = rig.intrinsics()
    cam = Camera(np.ascontiguousarray(poses[:, :3, :3], np.float64), np.ascontiguousarray(poses[:, :3, 3], np.float64),
                 float(fx), float(fy), float(cx), float(cy), rig.projection == "perspective")
    frame = Frame(np.ascontiguousarray(ids, np.int32), np.ascontiguousarray(depth, np.float32),
                  np.ascontiguousarray(behind if behind is not None else np.zeros((0, 0, 0), np.int32), np.int32))
    target = Target(np.zeros((n, h, w, 4) if want_rgb else (0, 0, 0, 4), np.uint8),
                    np.zeros((n, h, w) if want_shaded else (0, 0, 0), np.uint8), ENCODE_START, ENCODE_FROM,
                    np.zeros(4, np.int64) if counts is None else counts)
    light = 2 if lit else (1 if want_shaded else 0)
    _area_kernel()(frame, cam, mesh, kernel_look(look, cutout), light, target, sample_grid(), int(upto))
    return (target.rgb if want_rgb else None), (target.shaded if want_shaded else None)


def pixel_kinds(ids, depth, vertices, faces, normals, look, rig, poses, lit: bool) -> dict:
    """``{"hits", "edge", "colour edge", "tiled"}``: :func:`area_channels`' pixel counts over the
    views ``poses``: pixels hit, edge pixels (those just outside the silhouette included),
    colour-edge pixels, and those of them whose exact parts tile the square."""
    counts = np.zeros(4, np.int64)
    area_channels(ids, depth, vertices, faces, normals, look, rig, poses, lit, True, False, counts=counts)
    return dict(zip(("hits", "edge", "colour edge", "tiled"), counts.tolist()))


def kernel_look(look, packed=None) -> Look:
    """The :class:`Look` of an :class:`~pipeline.geometry.color.Appearance` (``packed``: its
    :func:`~pipeline.geometry.texture.pack_pyramids`, computed here when None)."""
    texels, levels, meta, sums = texture.pack_pyramids(look.textures, look.wraps) if packed is None else packed

    def arr(x, dtype, shape=(0,)):
        return np.ascontiguousarray(x if x is not None and len(x) else np.zeros(shape, dtype), dtype)

    return Look(arr(look.colors, np.float32, (0, 3)), arr(look.color_index, np.int32, (0, 3)),
                arr(getattr(look, "alphas", None), np.float32), arr(look.uvs, np.float32, (0, 2)),
                arr(look.uv_index, np.int32, (0, 3)), arr(look.face_texture, np.int32), arr(look.face_mode, np.int8),
                arr(look.cutoff, np.float32), texels, levels, meta, sums)


def _screen_points(v, cam, view, pts):  # pragma: no cover - runs compiled
    """Every vertex's screen point in view ``view`` into ``pts`` (:class:`Points`)."""
    rot = cam.rot
    r00, r01, r02 = rot[view, 0, 0], rot[view, 0, 1], rot[view, 0, 2]
    r10, r11, r12 = rot[view, 1, 0], rot[view, 1, 1], rot[view, 1, 2]
    r20, r21, r22 = rot[view, 2, 0], rot[view, 2, 1], rot[view, 2, 2]
    ox, oy, oz = cam.centre[view, 0], cam.centre[view, 1], cam.centre[view, 2]
    for k in range(v.shape[0]):
        dx, dy, dz = v[k, 0] - ox, v[k, 1] - oy, v[k, 2] - oz
        x = dx * r00 + dy * r10 + dz * r20
        y = dx * r01 + dy * r11 + dz * r21
        z = dx * r02 + dy * r12 + dz * r22
        if z >= 0.0:
            pts.x[k], pts.y[k], pts.q[k], pts.front[k] = 0.0, 0.0, 0.0, False
        elif cam.perspective:
            q = 1.0 / -z
            pts.x[k], pts.y[k], pts.q[k], pts.front[k] = cam.cx + x * cam.fx * q - 0.5, cam.cy - y * cam.fy * q - 0.5, q, True
        else:
            pts.x[k], pts.y[k], pts.q[k], pts.front[k] = cam.cx + x * cam.fx - 0.5, cam.cy - y * cam.fy - 0.5, z, True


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


def _project(f, t, pts, col, row, coef):  # pragma: no cover - runs compiled
    """Triangle ``t``'s screen barycentrics relative to pixel (row, col)'s centre into ``coef``
    (:func:`_coefficients`), from the view's screen points ``pts``. False when it cannot be
    drawn (a corner behind the camera, or no area on screen)."""
    a, b, c = f[t, 0], f[t, 1], f[t, 2]
    if not (pts.front[a] and pts.front[b] and pts.front[c]):
        return False
    return _coefficients(pts.x[a] - col, pts.y[a] - row, pts.x[b] - col, pts.y[b] - row, pts.x[c] - col,
                         pts.y[c] - row, pts.q[a], pts.q[b], pts.q[c], coef)


def _depth_at(coef, x, y, perspective):  # pragma: no cover - runs compiled
    """The z-depth of a projected triangle's plane at screen offset (x, y) (inf behind the camera)."""
    l0 = coef[0] * x + coef[1] * y + coef[2]
    l1 = coef[3] * x + coef[4] * y + coef[5]
    k = l0 * coef[9] + l1 * coef[10] + (1.0 - l0 - l1) * coef[11]
    if not perspective:
        return -k
    return 1.0 / k if k > 0.0 else np.inf


def _q_plane(coef):  # pragma: no cover - runs compiled
    """``(a, b, c)``: a projected triangle's ``q`` (:class:`Points`) at screen offset (x, y)
    is ``a x + b y + c`` (``q`` is affine in screen space)."""
    return (coef[0] * coef[9] + coef[3] * coef[10] + coef[6] * coef[11],
            coef[1] * coef[9] + coef[4] * coef[10] + coef[7] * coef[11],
            coef[2] * coef[9] + coef[5] * coef[10] + coef[8] * coef[11])


def _ray_steps(cam, view):  # pragma: no cover - runs compiled
    """The (unnormalized) ray of view ``view`` through pixel (row, col) + (y, x) is
    ``b + (col + x) dc + (row + y) dr``: returns ``(b, dc, dr)`` as nine scalars (orthographic:
    the view direction, and no steps)."""
    rot, fx, fy, cx, cy = cam.rot, cam.fx, cam.fy, cam.cx, cam.cy
    r00, r01, r02 = rot[view, 0, 0], rot[view, 0, 1], rot[view, 0, 2]
    r10, r11, r12 = rot[view, 1, 0], rot[view, 1, 1], rot[view, 1, 2]
    r20, r21, r22 = rot[view, 2, 0], rot[view, 2, 1], rot[view, 2, 2]
    if not cam.perspective:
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
    inv = 1.0 / s
    return a0 * inv, a1 * inv, a2 * inv


def _surface_alpha(t, b0, b1, b2, look):  # pragma: no cover - runs compiled
    """The alpha (factor × COLOR_0 × texture, level 0 bilinear) of triangle ``t`` at weights ``b``."""
    a = 1.0
    if look.alphas.shape[0] > 0:
        if look.color_index.shape[0] > 0:
            ci = look.color_index
            a = b0 * look.alphas[ci[t, 0]] + b1 * look.alphas[ci[t, 1]] + b2 * look.alphas[ci[t, 2]]
        else:
            a = look.alphas[0]
    k = look.face_texture[t] if look.face_texture.shape[0] > 0 else -1
    if k >= 0 and look.uv_index.shape[0] > 0:
        u, vv = point_uv(t, b0, b1, b2, look.uvs, look.uv_index)
        a *= bilinear(look.texels, look.levels, look.meta[k, 0], look.meta[k, 2], look.meta[k, 3], u, vv)[3]
    return a


def _shade_point(t, coef, x, y, reach, perspective, ray, normals, light, look):  # pragma: no cover - runs compiled
    """Linear ``(r, g, b, shade)`` of projected triangle ``t`` at screen offset (x, y) from its
    pixel's centre, whose ray is ``ray`` (its direction at the centre, then its steps per
    column and row): corner colours × the texture filtered over a footprint ``reach`` pixels
    wide (the UV steps to ``reach`` columns and rows on; 1: the pixel's), × the headlight when
    ``light`` is 2 (``shade``: the headlight term when ``light`` > 0, else 1)."""
    b0, b1, b2 = _weights(coef, x, y, perspective)
    b0, b1 = min(max(b0, 0.0), 1.0), min(max(b1, 0.0), 1.0)
    b2 = 1.0 - b0 - b1
    if b2 < 0.0:
        b1 += b2
        b2 = 0.0
    cr, cg, cb = point_colour(t, b0, b1, b2, look.colors, look.color_index)
    k = look.face_texture[t] if look.face_texture.shape[0] > 0 else -1
    if k >= 0 and look.uv_index.shape[0] > 0:
        uvs, uv_index = look.uvs, look.uv_index
        u, vv = point_uv(t, b0, b1, b2, uvs, uv_index)
        # the footprint: where the rays ``reach`` of a column and a row on meet the plane
        e0, e1, e2 = _weights(coef, x + reach, y, perspective)
        ux, vx = point_uv(t, e0, e1, e2, uvs, uv_index)
        e0, e1, e2 = _weights(coef, x, y + reach, perspective)
        uy, vy = point_uv(t, e0, e1, e2, uvs, uv_index)
        tr, tg, tb = filtered(look.texels, look.levels, look.meta, look.sums, k, u, vv, ux - u, vx - vv, uy - u,
                                 vy - vv)
        cr, cg, cb = cr * tr, cg * tg, cb * tb
    s = 1.0
    if light > 0:
        rx, ry, rz = ray[0] + x * ray[3] + y * ray[6], ray[1] + x * ray[4] + y * ray[7], ray[2] + x * ray[5] + y * ray[8]
        s = headlight((normals[t, 0] * rx + normals[t, 1] * ry + normals[t, 2] * rz) /
                      math.sqrt(rx * rx + ry * ry + rz * rz))
        if light == 2:
            cr, cg, cb = cr * s, cg * s, cb * s
    return cr, cg, cb, s


def _pixel_ray(steps, r, c):  # pragma: no cover - runs compiled
    """The ray of pixel (r, c)'s centre and its steps per column and row (:func:`_ray_steps`)."""
    return (steps[0] + c * steps[3] + r * steps[6], steps[1] + c * steps[4] + r * steps[7],
            steps[2] + c * steps[5] + r * steps[8], steps[3], steps[4], steps[5], steps[6], steps[7], steps[8])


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


def _mark_edges(view, frame, f, pts, patch, normals, light, face_mode, steps, perspective, box, edge,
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
                elif not _joined(t, q, patch, normals, light, rx, ry, rz):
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


Edges = namedtuple("Edges", "list at marked near near_q")
Edges.__doc__ = """One view's edge pixels: ``list`` (E, 3) row, col, kind; ``at`` (H, W) each
one's index (-1: none); ``marked`` (H + 1, W + 1) their summed-area table; ``near`` (E, 2) the
least and greatest depth its 3×3 centres see; ``near_q`` (E,) the least ``q`` a candidate may
have (-inf where not all nine centres hit)."""
Fragments = namedtuple("Fragments", "tri mask count covered plane")
Fragments.__doc__ = """Per edge pixel (E,) its fragments: ``tri`` (E, 64) int64, ``mask`` (E, 64)
uint64 disjoint sample masks, ``count`` (E,) how many, ``covered`` (E,) uint64 their union; per
triangle ``plane`` (F, 3) its ``q`` plane on screen (:func:`_q_plane`, absolute coordinates)."""
Parts = namedtuple("Parts", "tri area x y count total ok")
Parts.__doc__ = """Per colour-edge pixel (E,) the exact parts of its square: ``tri`` (E, P) int64,
``area``, centroid ``x, y`` (E, P), ``count`` (E,), their ``total`` area (E,) and ``ok`` (E,)
False once they overlap or overflow ``MAX_PARTS``."""


def _rasterize_edges(f, distinct, pts, perspective, face_mode, cutoff, look, edges, at, marked, grid, exact, frags,
                     parts, coef, pc, tri_edges, clip):  # pragma: no cover - runs compiled
    """Every candidate triangle over the edge pixels ``at`` (H, W) (their indices, -1: none;
    ``marked``: their summed-area table) that its screen rows reach (the module docstring's
    step 3): each pixel's 64-sample coverage into ``frags`` or, at colour-edge pixels when
    ``exact``, the exact parts of its square into ``parts`` instead. ``coef``, ``pc``: scratch
    (16,); ``tri_edges`` (3, 5); ``clip`` (4, 8)."""
    near, near_q = edges.near, edges.near_q
    h, w = at.shape
    offs, spans = grid.offs, grid.spans
    ns = offs.shape[0]
    has_mode = face_mode.shape[0] > 0
    plane = frags.plane
    for t in range(f.shape[0]):
        a, b, c = f[t, 0], f[t, 1], f[t, 2]
        if not (distinct[t] and pts.front[a] and pts.front[b] and pts.front[c]):
            continue
        xa, ya, xb, yb, xc, yc = pts.x[a], pts.y[a], pts.x[b], pts.y[b], pts.x[c], pts.y[c]
        r_lo = max(int(math.ceil(min(ya, yb, yc) - 0.5)), 0)
        r_hi = min(int(math.floor(max(ya, yb, yc) + 0.5)), h - 1)
        c_lo = max(int(math.ceil(min(xa, xb, xc) - 0.5)), 0)
        c_hi = min(int(math.floor(max(xa, xb, xc) + 0.5)), w - 1)
        if r_lo > r_hi or c_lo > c_hi or marked[r_hi + 1, c_hi + 1] - marked[r_lo, c_hi + 1] - \
                marked[r_hi + 1, c_lo] + marked[r_lo, c_lo] == 0:
            continue                # no edge pixel in its box
        if not _coefficients(xa, ya, xb, yb, xc, yc, pts.q[a], pts.q[b], pts.q[c], coef):
            continue
        qa, qb, qc = _q_plane(coef)
        plane[t, 0], plane[t, 1], plane[t, 2] = qa, qb, qc
        q_half = 0.5 * (abs(qa) + abs(qb))
        a0, a1 = coef[0], coef[3]
        a2 = -a0 - a1
        b0_, b1_ = coef[1], coef[4]
        b2_ = -b0_ - b1_
        n0 = -1.0 / a0 if a0 != 0.0 else 0.0
        n1 = -1.0 / a1 if a1 != 0.0 else 0.0
        n2 = -1.0 / a2 if a2 != 0.0 else 0.0
        r0_half, r1_half, r2_half = 0.5 * (abs(a0) + abs(b0_)), 0.5 * (abs(a1) + abs(b1_)), 0.5 * (abs(a2) + abs(b2_))
        masked = has_mode and face_mode[t] == 1
        _edges_by_y(xa, ya, xb, yb, xc, yc, tri_edges)
        for r in range(r_lo, r_hi + 1):
            # the columns whose squares the triangle's part in this row's strip reaches
            x_lo, x_hi = _strip_span(tri_edges, r - 0.5, r + 0.5)
            for col in range(max(int(math.ceil(x_lo - 0.5)), c_lo), min(int(math.floor(x_hi + 0.5)), c_hi) + 1):
                k = at[r, col]
                if k < 0:
                    continue
                q_mid = qa * col + qb * r + qc
                if q_mid + q_half < near_q[k]:
                    continue        # behind the surface every centre around sees
                # the barycentrics relative to this pixel's centre
                c0 = coef[2] + a0 * col + b0_ * r
                c1 = coef[5] + a1 * col + b1_ * r
                c2 = 1.0 - c0 - c1
                if c0 + r0_half < 0.0 or c1 + r1_half < 0.0 or c2 + r2_half < 0.0:
                    continue        # no edge function reaches the square
                y_lo, y_hi = coef[14] - r, coef[15] - r
                if exact and edges.list[k, 2] == COLOUR_EDGE:
                    if parts.ok[k]:
                        _relative(coef, col, r, c0, c1, pc)
                        _add_part(k, t, pc, q_mid, q_half, near, perspective, parts, clip)
                    continue        # its samples only if its parts do not tile it (a second pass)
                # the samples it covers, row by row
                j0 = max(int(math.ceil((y_lo + 0.5) * ns - 0.5 - 1e-7)), 0)
                j1 = min(int(math.floor((y_hi + 0.5) * ns - 0.5 + 1e-7)), ns - 1)
                mask = np.uint64(0)
                for j in range(j0, j1 + 1):
                    y = offs[j]
                    e0, e1 = b0_ * y + c0, b1_ * y + c1
                    lo, hi = _clip_span(a0, e0, n0, -0.5, 0.5)
                    lo, hi = _clip_span(a1, e1, n1, lo, hi)
                    lo, hi = _clip_span(a2, 1.0 - e0 - e1, n2, lo, hi)
                    if lo > hi:
                        continue
                    i0 = max(int(math.ceil((lo + 0.5) * ns - 0.5 - 1e-7)), 0)
                    i1 = min(int(math.floor((hi + 0.5) * ns - 0.5 + 1e-7)), ns - 1)
                    if i0 <= i1:
                        mask |= spans[j, i0, i1]
                if mask == 0:
                    continue
                if masked:
                    _relative(coef, col, r, c0, c1, pc)
                    mask = _alpha_test(t, mask, pc, perspective, cutoff[t], look, offs)
                    if mask == 0:
                        continue
                _merge(k, t, mask, col, r, plane, frags, offs)


def _relative(coef, col, row, c0, c1, pc):  # pragma: no cover - runs compiled
    """``pc`` (16,): ``coef`` (absolute screen coordinates) relative to pixel (row, col)'s centre,
    whose constant terms ``c0, c1`` are given."""
    for i in range(16):
        pc[i] = coef[i]
    pc[2], pc[5], pc[8] = c0, c1, coef[8] + coef[6] * col + coef[7] * row
    pc[12], pc[13], pc[14], pc[15] = coef[12] - col, coef[13] - col, coef[14] - row, coef[15] - row


def _add_part(k, t, pc, q_mid, q_half, near, perspective, parts, clip):  # pragma: no cover - runs compiled
    """Triangle ``t``'s exact part of colour-edge pixel ``k``'s square (``pc``: its coefficients
    relative to the centre), kept when it lies within ``DEPTH_STEP`` of the depths the 3×3
    centres see (``near[k]``); the pixel's parts marked not ``ok`` once they overlap."""
    lo, hi = near[k, 0], near[k, 1]
    q_lo, q_hi = q_mid - q_half, q_mid + q_half
    if perspective:   # its plane's depths over the square, 1 / q, against the neighbourhood's
        if q_hi <= 0.0 or 1.0 / q_hi > hi + DEPTH_STEP or (q_lo > 0.0 and 1.0 / q_lo < lo - DEPTH_STEP):
            return
    elif -q_hi > hi + DEPTH_STEP or -q_lo < lo - DEPTH_STEP:
        return
    area, x, y = _square_clip(pc, clip[0], clip[1], clip[2], clip[3])
    if area <= 0.0:
        return
    z = _depth_at(pc, x, y, perspective)
    if z < lo - DEPTH_STEP or z > hi + DEPTH_STEP:
        return            # a surface behind (or in front of) the one the centres see
    m = parts.count[k]
    if m >= parts.tri.shape[1]:
        parts.ok[k] = False
        return
    parts.tri[k, m], parts.area[k, m], parts.x[k, m], parts.y[k, m] = t, area, x, y
    parts.count[k] = m + 1
    parts.total[k] += area
    if parts.total[k] > 1.0 + TILES:
        parts.ok[k] = False   # overlapping parts: a fold, or a surface close behind


def _alpha_test(t, mask, pc, perspective, cutoff, look, offs):  # pragma: no cover - runs compiled
    """``mask`` less the samples where ``MASK`` triangle ``t`` (``pc``: relative to the pixel's
    centre) is below its alpha ``cutoff``."""
    ns = offs.shape[0]
    for s in range(ns * ns):
        bit = np.uint64(1) << np.uint64(s)
        if mask & bit:
            w0, w1, w2 = _weights(pc, offs[s % ns], offs[s // ns], perspective)
            if _surface_alpha(t, w0, w1, w2, look) < cutoff:
                mask &= ~bit
    return mask


def _merge(k, t, mask, col, row, plane, frags, offs):  # pragma: no cover - runs compiled
    """Triangle ``t``'s samples ``mask`` of edge pixel ``k`` (at (row, col)) into its fragments:
    where a kept fragment holds some of them, the nearer plane takes each shared sample (the
    kept one on a tie)."""
    ns = offs.shape[0]
    qa, qb, qc = plane[t, 0], plane[t, 1], plane[t, 2]
    shared = mask & frags.covered[k]
    if shared != 0:
        i = 0
        while i < frags.count[k]:
            common = frags.mask[k, i] & shared
            if common != 0:
                o = frags.tri[k, i]
                # the two planes' difference on the square: one nearer everywhere, or sample by sample
                da, db = qa - plane[o, 0], qb - plane[o, 1]
                dc = da * col + db * row + qc - plane[o, 2]
                half = 0.5 * (abs(da) + abs(db))
                if dc - half > 0.0:
                    lose = common               # the new one is nearer over the whole square
                elif dc + half <= 0.0:
                    lose = np.uint64(0)
                    mask &= ~common
                else:
                    lose = np.uint64(0)
                    for j in range(ns):
                        row_bits = (common >> np.uint64(ns * j)) & np.uint64(255)
                        if row_bits == 0:
                            continue
                        y = db * offs[j] + dc
                        for i_ in range(ns):
                            if (row_bits >> np.uint64(i_)) & np.uint64(1):
                                bit = np.uint64(1) << np.uint64(ns * j + i_)
                                if da * offs[i_] + y > 0.0:
                                    lose |= bit
                                else:
                                    mask &= ~bit
                left = frags.mask[k, i] & ~lose
                if left == 0:           # the kept fragment lost every sample: the last one takes its place
                    last = frags.count[k] - 1
                    frags.tri[k, i], frags.mask[k, i] = frags.tri[k, last], frags.mask[k, last]
                    frags.count[k] = last
                    continue
                frags.mask[k, i] = left
            i += 1
    if mask != 0:
        m = frags.count[k]
        frags.tri[k, m], frags.mask[k, m] = t, mask
        frags.count[k] = m + 1
        frags.covered[k] |= mask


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
                a = min(max(_surface_alpha(p, w0, w1, w2, look), 0.0), 1.0)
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
        _mark_edges(view, frame, mesh.f, pts, mesh.patch, mesh.normals, light, look.face_mode, steps, perspective, box,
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


_HELPERS = (headlight, *HELPERS, point_colour, point_uv, encode8, _screen_points, _coefficients, _project, _depth_at,
            _q_plane, _ray_steps, _joined, _plane_depth, _continuous, _weights, _surface_alpha, _shade_point,
            _pixel_ray, _square_clip, _clip_span, _mark_edges, _shade_interior, _neighbourhood, _edges_by_y,
            _strip_span, _relative, _add_part, _alpha_test, _merge, _rasterize_edges, _resolve_edges)
_area_kernel = lazy_njit(_area_loop, helpers=_HELPERS,
                         inline=(headlight, *HELPERS, point_colour, point_uv, encode8, _coefficients, _project,
                                 _depth_at, _q_plane, _joined, _plane_depth, _continuous, _weights, _shade_point,
                                 _pixel_ray, _square_clip, _clip_span, _neighbourhood, _edges_by_y, _strip_span,
                                 _relative, _add_part, _merge),
                         error_model="numpy")
