"""Depth rendering of a normalized mesh from every view of a :class:`~pipeline.rig.Rig`.

Two interchangeable backends return the same thing: float32 z-depth images of
shape ``(n_views, H, W)``, row ``view = n_azimuths*ring + azimuth``, row 0 of
each image at the top, 0.0 where the ray hits nothing (see :mod:`pipeline.rig`).

* ``"pyrender"``: OpenGL rasterization, headless through EGL (default) or OSMesa
  (``PYOPENGL_PLATFORM``); triangles are drawn in both windings (no culling).
* ``"open3d"``: Embree ray casting through Open3D's ``RaycastingScene``.
"""

from __future__ import annotations

import os

import numpy as np

from .rig import Rig

RENDERERS = ("pyrender", "open3d")


class DepthRenderer:
    """Base class: ``renderer(vertices, faces) -> (n_views, H, W) float32``."""

    name = ""

    def __init__(self, rig: Rig):
        self.rig = rig

    def __call__(self, vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
        raise NotImplementedError

    def close(self) -> None:
        pass

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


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

    def __call__(self, vertices, faces):
        pr = self._pr
        faces = np.asarray(faces, np.uint32)
        # pyrender's depth-only pass always culls back faces, whatever the material
        # says: draw every triangle in both windings instead.
        faces = np.concatenate([faces, faces[:, ::-1]])
        prim = pr.Primitive(positions=np.asarray(vertices, np.float32), indices=faces,
                            material=self._material, mode=pr.constants.GLTF.TRIANGLES)
        scene = pr.Scene()
        scene.add(pr.Mesh([prim]))
        cam = scene.add(self._camera, pose=self._poses[0])
        out = np.empty((len(self._poses), self.rig.image_size, self.rig.image_size), np.float32)
        for i, pose in enumerate(self._poses):
            scene.set_pose(cam, pose)
            out[i] = self._renderer.render(scene, flags=pr.RenderFlags.DEPTH_ONLY)
        if self.rig.projection == "orthographic":
            out = _undo_perspective_linearization(out, self.rig.near, self.rig.far)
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
    """Ray-cast depth via Open3D's RaycastingScene, all views in one batched cast."""

    name = "open3d"

    def __init__(self, rig: Rig, threads: int = 0):
        super().__init__(rig)
        import open3d as o3d

        self._o3d = o3d
        self.threads = threads
        origins, dirs = rig.camera_rays()  # camera frame, (H, W, 3)
        poses = rig.poses()
        rot = poses[:, :3, :3]
        o = np.einsum("vij,hwj->vhwi", rot, origins) + poses[:, None, None, :3, 3]
        d = np.einsum("vij,hwj->vhwi", rot, dirs)
        self._rays = o3d.core.Tensor(np.concatenate([o, d], axis=-1).astype(np.float32))

    def __call__(self, vertices, faces):
        o3d = self._o3d
        scene = o3d.t.geometry.RaycastingScene(nthreads=self.threads) if _has_nthreads_arg(o3d) else \
            o3d.t.geometry.RaycastingScene()
        scene.add_triangles(o3d.core.Tensor(np.asarray(vertices, np.float32)),
                            o3d.core.Tensor(np.asarray(faces, np.uint32)))
        t = scene.cast_rays(self._rays, nthreads=self.threads)["t_hit"].numpy()
        # dirs have camera-z component -1, so the ray parameter is z-depth already
        t[~np.isfinite(t)] = 0.0
        return t.astype(np.float32, copy=False)


def _has_nthreads_arg(o3d) -> bool:
    try:
        o3d.t.geometry.RaycastingScene(nthreads=1)
        return True
    except TypeError:
        return False


def make_renderer(name: str, rig: Rig, **kwargs) -> DepthRenderer:
    """Create the named backend (``"pyrender"`` or ``"open3d"``) for ``rig``."""
    if name == "pyrender":
        return PyrenderRenderer(rig)
    if name == "open3d":
        return Open3DRenderer(rig, **kwargs)
    raise ValueError(f"unknown renderer {name!r}; choose one of {', '.join(RENDERERS)}")
