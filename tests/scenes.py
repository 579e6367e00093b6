"""Scenes for tests: meshes of the embedded dataset on a table, seen by one depth camera."""

import numpy as np

from pipeline import normalize
from pipeline.data.synthetic import make_shape


def look_at(eye, target=(0, 0, 0)):
    eye = np.asarray(eye, float)
    f = np.asarray(target, float) - eye
    f /= np.linalg.norm(f)
    up = np.array([0, 0, 1.0]) - f[2] * f
    up /= np.linalg.norm(up)
    return f, up, np.cross(f, up)


def make_scene(objects, eye=(1.6, -1.3, 1.5), size=(640, 480), fov_deg=60, noise=0.002, seed=0, depth=False):
    """``objects``: [(class, (x, y), yaw_deg)]. Returns (points (N,3), [(vertices, faces)] as placed),
    and with ``depth`` also the camera's (H, W) z-depth image and its intrinsics (fx, fy, cx, cy)."""
    import open3d as o3d

    from pipeline.learn.pose import rotate_z

    rng = np.random.default_rng(seed)
    scene = o3d.t.geometry.RaycastingScene()
    table = np.array([[-1.2, -1.2, 0], [1.2, -1.2, 0], [1.2, 1.2, 0], [-1.2, 1.2, 0]], np.float32)
    scene.add_triangles(o3d.core.Tensor(table), o3d.core.Tensor(np.array([[0, 1, 2], [0, 2, 3]], np.uint32)))
    placed = []
    for i, (cls, (x, y), yaw) in enumerate(objects):
        v, f = make_shape(cls, np.random.default_rng([seed, i]))
        v, _ = normalize(v, f)
        v = rotate_z(v * 0.45, yaw)
        v = v - [0, 0, v[:, 2].min()] + [x, y, 0]
        scene.add_triangles(o3d.core.Tensor(v.astype(np.float32)), o3d.core.Tensor(f.astype(np.uint32)))
        placed.append((v, f))
    w, h = size
    fwd, up, right = look_at(eye)
    fpx = (h / 2) / np.tan(np.radians(fov_deg) / 2)
    c, r = np.meshgrid(np.arange(w) + 0.5 - w / 2, np.arange(h) + 0.5 - h / 2)
    d = fwd[None, None] + (c / fpx)[..., None] * right + (-r / fpx)[..., None] * up
    rays = np.concatenate([np.broadcast_to(np.asarray(eye, float), d.shape), d], -1).reshape(-1, 6)
    t = scene.cast_rays(o3d.core.Tensor(rays.astype(np.float32)))["t_hit"].numpy()
    hit = np.isfinite(t)
    pts = rays[hit, :3] + rays[hit, 3:] * t[hit, None]
    pts = pts + rng.normal(0, noise, pts.shape)
    if depth:  # the ray directions have forward component 1: t is z-depth
        z = np.where(hit, t, 0.0).reshape(h, w)
        return pts, placed, z, (fpx, fpx, w / 2 - 0.5, h / 2 - 0.5)
    return pts, placed
