"""Depth rendering of a normalized mesh from every view of a :class:`~pipeline.geometry.rig.Rig`.

Three interchangeable backends (:data:`RENDERERS`; :func:`make_renderer`) return the same
thing: float32 z-depth images of shape ``(n_views, H, W)``, row ``view = n_azimuths*ring +
azimuth``, row 0 of each image at the top, 0.0 where the ray hits nothing (see
:mod:`pipeline.geometry.rig`).

* ``"raster"`` (the default): a z-buffer rasterizer for all views in one compiled pass
  (:mod:`pipeline.geometry.raster`), sampling the same pixel centres as the ray cast.
* ``"pyrender"``: OpenGL rasterization, headless through EGL (default) or OSMesa
  (``PYOPENGL_PLATFORM``); triangles are drawn in both windings (no culling).
* ``"open3d"``: Embree ray casting through Open3D's ``RaycastingScene``.
"""

from __future__ import annotations

import functools
import os

import numpy as np

from ..core.jit import lazy_njit
from .meshio import used_vertices
from .rig import Rig

RENDERERS = ("raster", "open3d", "pyrender")
TRIANGLE_BACKENDS = ("raster",)   # those whose render_ids reports the triangle behind each pixel


class DepthRenderer:
    """Base class: ``renderer(vertices, faces) -> (n_views, H, W) float32``."""

    name = ""
    makes_ids = False    # whether render_ids works (the channels that need the triangle per pixel)

    def __init__(self, rig: Rig):
        self.rig = rig

    def __call__(self, vertices: np.ndarray, faces: np.ndarray, views=None) -> np.ndarray:
        """Depth of every view, or of ``views`` (a list of view indices, in that order)."""
        raise NotImplementedError

    def render_ids(self, vertices: np.ndarray, faces: np.ndarray, views=None) -> tuple[np.ndarray, np.ndarray]:
        """``(depth, ids)``: the depth and (n_views, H, W) int32 the triangle each pixel shows (-1: none)."""
        raise ValueError(f"the {self.name} backend does not report the triangle behind a pixel")

    def close(self) -> None:
        pass

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


class RasterRenderer(DepthRenderer):
    """Z-buffer rasterization of every view in one numba pass (:func:`pipeline.geometry.raster.rasterize`):
    the ray cast's images without a ray table or a scene, in a few milliseconds."""

    name = "raster"
    makes_ids = True

    def __init__(self, rig: Rig):
        super().__init__(rig)
        self._poses = rig.poses()

    def __call__(self, vertices, faces, views=None):
        return self._rasterize(vertices, faces, views, False)

    def render_ids(self, vertices, faces, views=None, cutout=None):
        """``(depth, ids)``; ``cutout``: the alpha test of the mesh's ``MASK`` faces
        (:meth:`pipeline.geometry.color.Appearance.cutout`: holes in every channel)."""
        return self._rasterize(vertices, faces, views, True, cutout)

    def _rasterize(self, vertices, faces, views, ids, cutout=None):
        from .raster import rasterize

        poses = self._poses if views is None else self._poses[list(views)]
        rig = self.rig
        if rig.projection == "perspective":
            return rasterize(vertices, faces, poses, rig.image_size, focal_px=rig.focal_px(), return_ids=ids,
                             cutout=cutout)
        pixel = rig.ortho_half_extent / (rig.image_size / 2)
        return rasterize(vertices, faces, poses, rig.image_size, pixel_size=pixel, return_ids=ids, cutout=cutout)


class PyrenderRenderer(DepthRenderer):
    """OpenGL depth via pyrender's offscreen renderer (kept alive across meshes)."""

    name = "pyrender"

    def __init__(self, rig: Rig):
        super().__init__(rig)
        os.environ.setdefault("PYOPENGL_PLATFORM", "egl")
        import pyrender

        self._pr = pyrender
        self._renderer = _offscreen(rig.image_size)
        self._material = pyrender.MetallicRoughnessMaterial(doubleSided=True)
        if rig.projection == "perspective":
            self._camera = pyrender.PerspectiveCamera(yfov=np.radians(rig.yfov_deg), znear=rig.near,
                                                      zfar=rig.far, aspectRatio=1.0)
        else:
            h = rig.ortho_half_extent
            self._camera = pyrender.OrthographicCamera(xmag=h, ymag=h, znear=rig.near, zfar=rig.far)
        self._poses = rig.poses()

    def __call__(self, vertices, faces, views=None):
        pr = self._pr
        faces = np.asarray(faces, np.uint32)
        # pyrender's depth-only pass always culls back faces, whatever the material
        # says: draw every triangle in both windings instead.
        faces = np.concatenate([faces, faces[:, ::-1]])
        prim = pr.Primitive(positions=np.asarray(vertices, np.float32), indices=faces,
                            material=self._material, mode=pr.constants.GLTF.TRIANGLES)
        scene = pr.Scene()
        scene.add(pr.Mesh([prim]))
        poses = self._poses if views is None else self._poses[list(views)]
        cam = scene.add(self._camera, pose=poses[0])
        out = np.empty((len(poses), self.rig.image_size, self.rig.image_size), np.float32)
        for i, pose in enumerate(poses):
            scene.set_pose(cam, pose)
            out[i] = self._renderer.render(scene, flags=pr.RenderFlags.DEPTH_ONLY)
        if self.rig.projection == "orthographic":
            out = _undo_perspective_linearization(out, self.rig.near, self.rig.far)
        return out

    def flat_colour(self, vertices, faces, appearance, views=None) -> np.ndarray:
        """(n_views, H, W, 4) uint8: the mesh's base colour through OpenGL, unlit (pyrender's
        flat shader), the independent check of :func:`pipeline.geometry.color.render_rgb`.
        The triangles are unrolled to their corners: the corner colours as 8-bit sRGB vertex
        colours, the UVs, one primitive per texture, bilinear filtering without mipmaps, the
        textures' wrap modes. The flat shader multiplies colour and texel as stored (sRGB),
        where ``render_rgb`` multiplies them in linear light: the two agree exactly where one
        of them is white (a textured mesh without a colour factor, a flat-coloured one).
        pyrender draws colour with 4x multisampling: pixels on a silhouette edge have a
        partial alpha (the comparison leaves them out)."""
        from .color import linear_to_srgb8

        pr = self._pr
        f = np.asarray(faces, np.int64)
        look = appearance
        corners = np.asarray(vertices, np.float32)[f].reshape(-1, 3)
        rows = look.color_index if len(look.color_index) else np.zeros_like(f)
        colour = np.concatenate([linear_to_srgb8(look.colors[rows]).reshape(-1, 3),
                                 np.full((3 * len(f), 1), 255, np.uint8)], axis=1)
        tex = look.face_texture if len(look.face_texture) else np.full(len(f), -1)
        scene = pr.Scene(bg_color=np.zeros(4), ambient_light=np.ones(3))
        wrap = (pr.constants.GLTF.REPEAT, pr.constants.GLTF.CLAMP_TO_EDGE, pr.constants.GLTF.MIRRORED_REPEAT)
        prims = []
        for k in np.unique(tex):
            sel = np.repeat(tex == k, 3)
            kw = {}
            if k >= 0:
                ws, wt = look.wraps[k]
                sampler = pr.Sampler(magFilter=pr.constants.GLTF.LINEAR, minFilter=pr.constants.GLTF.LINEAR,
                                     wrapS=wrap[ws], wrapT=wrap[wt])
                kw["baseColorTexture"] = pr.Texture(source=look.textures[k], source_channels="RGB", sampler=sampler)
                uv = look.uvs[look.uv_index].reshape(-1, 2)[sel]
            material = pr.MetallicRoughnessMaterial(doubleSided=True, baseColorFactor=np.ones(4), **kw)
            prims.append(pr.Primitive(positions=corners[sel], color_0=colour[sel], material=material,
                                      texcoord_0=uv if k >= 0 else None, mode=pr.constants.GLTF.TRIANGLES))
        scene.add(pr.Mesh(prims))
        poses = self._poses if views is None else self._poses[list(views)]
        cam = scene.add(self._camera, pose=poses[0])
        out = np.empty((len(poses), self.rig.image_size, self.rig.image_size, 4), np.uint8)
        for i, pose in enumerate(poses):
            scene.set_pose(cam, pose)
            out[i] = self._renderer.render(scene, flags=pr.RenderFlags.FLAT | pr.RenderFlags.RGBA)[0]
        return out




def _undo_perspective_linearization(depth: np.ndarray, near: float, far: float) -> np.ndarray:
    """pyrender linearizes every depth buffer as if perspective; redo it for orthographic."""
    hit = depth > 0
    z_ndc = (far + near - 2.0 * near * far / np.where(hit, depth, 1.0)) / (far - near)
    return np.where(hit, near + (z_ndc + 1.0) / 2.0 * (far - near), 0.0).astype(np.float32)


_OFFSCREEN: dict[int, object] = {}


def _offscreen(size: int):
    """One pyrender OffscreenRenderer per image size and process, never deleted.

    Deleting an EGL renderer terminates the display that every other renderer
    in the process shares, so they are kept for the life of the process.
    """
    import pyrender

    if size not in _OFFSCREEN:
        _OFFSCREEN[size] = pyrender.OffscreenRenderer(size, size)
    return _OFFSCREEN[size]


class Open3DRenderer(DepthRenderer):
    """Ray-cast depth via Open3D's RaycastingScene, all views in one batched cast.

    With ``crop`` (the default) only the rays of the pixels inside each view's
    projection of the mesh's bounding box (plus one pixel) are cast; every other
    pixel cannot hit, so the images are identical to casting every ray
    (``crop=False``, the straightforward baseline), at a fraction of the rays.
    """

    name = "open3d"

    def __init__(self, rig: Rig, threads: int = 0, crop: bool = True):
        super().__init__(rig)
        import open3d as o3d

        self._o3d = o3d
        self.threads = threads
        self.crop = crop
        origins, dirs = rig.camera_rays()  # camera frame, (H, W, 3)
        self._poses = poses = rig.poses()
        rot = poses[:, :3, :3]
        n = rig.image_size
        # world = rot @ cam, one view at a time (no (views, H, W, 3) float64 temporaries)
        rays = np.empty((len(rot), n, n, 6), np.float32)
        d, o = dirs.reshape(-1, 3), origins.reshape(-1, 3)
        for v in range(len(rot)):
            rays[v, ..., 3:] = (d @ rot[v].T).reshape(n, n, 3)
            rays[v, ..., :3] = (o @ rot[v].T).reshape(n, n, 3) + poses[v, :3, 3]
        self._rays = rays

    def pixel_bounds(self, points: np.ndarray) -> np.ndarray:
        """(n_views, 4) ``row0, row1, col0, col1`` (half-open) of the pixels that anything
        inside the convex hull of ``points`` (P, 3) can cover in each view, with one
        pixel of margin: the extremes of the points' projections (a projection's extremes
        over a convex hull are at its vertices), one compiled pass, no (views, P) arrays."""
        rig, n = self.rig, self.rig.image_size
        perspective = rig.projection == "perspective"
        scale = rig.focal_px() if perspective else (n / 2) / rig.ortho_half_extent
        out = np.empty((len(self._poses), 4), np.int64)
        _bounds_kernel()(np.ascontiguousarray(points, np.float64), np.ascontiguousarray(self._poses[:, :3, :3]),
                         np.ascontiguousarray(self._poses[:, :3, 3]), float(scale), perspective, n, out)
        return out

    def __call__(self, vertices, faces, views=None):
        o3d = self._o3d
        v = np.asarray(vertices, np.float32)
        scene = o3d.t.geometry.RaycastingScene(nthreads=self.threads) if _has_nthreads_arg(o3d) else \
            o3d.t.geometry.RaycastingScene()
        scene.add_triangles(o3d.core.Tensor(v), o3d.core.Tensor(np.asarray(faces, np.uint32)))
        n = self.rig.image_size
        idx = np.arange(len(self._rays)) if views is None else np.asarray(list(views), dtype=np.int64)
        if not self.crop:
            t = scene.cast_rays(o3d.core.Tensor(self._rays[idx]), nthreads=self.threads)["t_hit"].numpy()
        else:
            bounds = self.pixel_bounds(np.asarray(vertices, np.float64)[used_vertices(faces, len(v))])[idx]
            parts = [self._rays[j, r0:r1, c0:c1].reshape(-1, 6) for j, (r0, r1, c0, c1) in zip(idx, bounds)]
            hits = scene.cast_rays(o3d.core.Tensor(np.concatenate(parts)), nthreads=self.threads)["t_hit"].numpy()
            t = np.full((len(bounds), n, n), np.inf, np.float32)
            start = 0
            for i, (r0, r1, c0, c1) in enumerate(bounds):
                k = (r1 - r0) * (c1 - c0)
                t[i, r0:r1, c0:c1] = hits[start:start + k].reshape(r1 - r0, c1 - c0)
                start += k
        # dirs have camera-z component -1, so the ray parameter is z-depth already
        t[~np.isfinite(t)] = 0.0
        return t.astype(np.float32, copy=False)


def _bounds_loop(points, rot, centre, scale, perspective, n, out):
    """Per view: project every point (camera frame = (p - centre) @ rot), pixel-centre
    coordinates, floor/ceil of their extremes with one pixel of margin, clipped to the image."""
    for v in range(rot.shape[0]):
        rmin, rmax, cmin, cmax = np.inf, -np.inf, np.inf, -np.inf
        for p in range(points.shape[0]):
            dx, dy, dz = points[p, 0] - centre[v, 0], points[p, 1] - centre[v, 1], points[p, 2] - centre[v, 2]
            cx = dx * rot[v, 0, 0] + dy * rot[v, 1, 0] + dz * rot[v, 2, 0]
            cy = dx * rot[v, 0, 1] + dy * rot[v, 1, 1] + dz * rot[v, 2, 1]
            if perspective:
                d = max(-(dx * rot[v, 0, 2] + dy * rot[v, 1, 2] + dz * rot[v, 2, 2]), 1e-9)
                x, y = scale * cx / d, scale * cy / d
            else:
                x, y = scale * cx, scale * cy
            col, row = n / 2 + x - 0.5, n / 2 - y - 0.5
            rmin, rmax, cmin, cmax = min(rmin, row), max(rmax, row), min(cmin, col), max(cmax, col)
        b = (np.floor(rmin) - 1, np.ceil(rmax) + 2, np.floor(cmin) - 1, np.ceil(cmax) + 2)
        for k in range(4):
            out[v, k] = int(min(max(b[k], 0), n))


_bounds_kernel = lazy_njit(_bounds_loop)


@functools.lru_cache(maxsize=None)
def _has_nthreads_arg(o3d) -> bool:
    try:
        o3d.t.geometry.RaycastingScene(nthreads=1)
        return True
    except TypeError:
        return False


def make_renderer(name: str, rig: Rig, **kwargs) -> DepthRenderer:
    """Create the named backend (``"raster"``, ``"open3d"`` or ``"pyrender"``) for ``rig``."""
    if name == "raster":
        return RasterRenderer(rig)
    if name == "pyrender":
        return PyrenderRenderer(rig)
    if name == "open3d":
        return Open3DRenderer(rig, **kwargs)
    raise ValueError(f"unknown renderer {name!r}; choose one of {', '.join(RENDERERS)}")
