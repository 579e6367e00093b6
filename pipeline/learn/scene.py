"""Scenes: find the objects on a table in a point cloud and recognize them (paper sec. 4.6).

The dominant plane is removed with RANSAC (Open3D ``segment_plane``), the rest is
split by Euclidean clustering (``cluster_dbscan``), and each cluster is an object
candidate: expressed in a frame whose +Z is the plane's normal (towards the objects),
normalized, voxelized from its points and rendered as splat depth views, then
classified with the best-view votes of :class:`pipeline.learn.infer.Predictor`. Each
candidate's oriented bounding box is upright on the plane and turned about its
normal by the predicted azimuth.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..config import SceneConfig
from ..core.errors import DatasetError


def load_points(path: str | Path, intrinsics: tuple[float, float, float, float] | None = None,
                depth_scale: float = 1000.0) -> np.ndarray:
    """(N, 3) points from a PLY/PCD/XYZ point cloud, or from a depth image (PNG, 16-bit
    millimetres by default) back-projected with pinhole ``intrinsics`` (fx, fy, cx, cy)."""
    import open3d as o3d

    path = Path(path)
    if not path.is_file():
        raise DatasetError(f"{path}: scene file not found")
    if path.suffix.lower() in (".png", ".tif", ".tiff"):
        if intrinsics is None:
            raise DatasetError(f"{path}: a depth image needs --intrinsics fx,fy,cx,cy")
        from PIL import Image

        with Image.open(path) as im:
            d = np.asarray(im, np.float64) / depth_scale
        fx, fy, cx, cy = intrinsics
        r, c = np.nonzero(d > 0)
        z = d[r, c]
        return np.stack([(c - cx) * z / fx, (r - cy) * z / fy, z], axis=1)
    pc = o3d.io.read_point_cloud(str(path))
    pts = np.asarray(pc.points)
    if len(pts) == 0:
        raise DatasetError(f"{path}: no points read (is it a PLY/PCD/XYZ point cloud?)")
    if not np.all(np.isfinite(pts)):
        pts = pts[np.all(np.isfinite(pts), axis=1)]
    return pts


def segment(points: np.ndarray, p: SceneConfig) -> tuple[np.ndarray, list[np.ndarray]]:
    """``(plane (a, b, c, d) with unit normal towards the objects, [index arrays of clusters])``."""
    import open3d as o3d

    o3d.utility.random.seed(p.seed)
    pc = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(np.asarray(points, np.float64)))
    plane, inliers = pc.segment_plane(p.plane_distance, 3, p.ransac_iterations)
    plane = np.asarray(plane, np.float64)
    plane /= np.linalg.norm(plane[:3])
    rest = np.setdiff1d(np.arange(len(points)), np.asarray(inliers))
    side = np.asarray(points)[rest] @ plane[:3] + plane[3]
    if np.median(side) < 0:  # orient the normal towards the objects
        plane = -plane
        side = -side
    rest = rest[side > p.plane_distance]  # what lies above the plane
    if len(rest) == 0:
        return plane, []
    sub = pc.select_by_index(rest.tolist())
    labels = np.asarray(sub.cluster_dbscan(eps=p.cluster_eps, min_points=10))
    clusters = [rest[labels == k] for k in range(labels.max() + 1) if (labels == k).sum() >= p.min_points]
    clusters.sort(key=lambda idx: -len(idx))
    return plane, clusters


def plane_frame(plane: np.ndarray) -> np.ndarray:
    """(3, 3) rotation whose rows are the object frame's x, y, z in scene coordinates:
    z = the plane normal, x = scene +X projected on the plane (or +Y if X is the normal)."""
    z = plane[:3] / np.linalg.norm(plane[:3])
    ref = np.array([1.0, 0, 0]) if abs(z[0]) < 0.9 else np.array([0, 1.0, 0])
    x = ref - (ref @ z) * z
    x /= np.linalg.norm(x)
    return np.stack([x, np.cross(z, x), z])


def oriented_box(points_obj: np.ndarray, yaw_deg: float, frame: np.ndarray) -> dict:
    """The upright box of object-frame points, turned by the predicted yaw; in scene coordinates."""
    from .pose import rotate_z

    local = rotate_z(points_obj, -yaw_deg)  # into the object's own canonical heading
    lo, hi = local.min(0), local.max(0)
    centre_local = rotate_z(((lo + hi) / 2)[None], yaw_deg)[0]
    t = np.radians(yaw_deg)
    yaw = np.array([[np.cos(t), -np.sin(t), 0], [np.sin(t), np.cos(t), 0], [0, 0, 1.0]])
    rot = frame.T @ yaw  # columns: the box axes in scene coordinates
    return {"center": (frame.T @ centre_local).tolist(), "rotation": rot.tolist(), "extent": (hi - lo).tolist()}


def recognize(points: np.ndarray, predictor, p: SceneConfig, source: str = "") -> dict:
    """Segment a scene and predict every candidate; the JSON-ready result."""
    plane, clusters = segment(points, p)
    frame = plane_frame(plane)
    out = {"source": source, "points": int(len(points)), "plane": plane.tolist(), "candidates": []}
    for k, idx in enumerate(clusters):
        obj = (np.asarray(points)[idx]) @ frame.T  # object frame: +Z up from the table
        r = predictor.predict_points(obj, source=f"{source}#{k}")
        box = oriented_box(obj, r.pose["yaw_deg"], frame)
        out["candidates"].append({"id": k, "n_points": int(len(idx)), "class": r.class_name,
                                  "confidence": r.confidence, "pose": r.pose, "box": box,
                                  "views_used": r.views_used, "per_view": r.per_view})
    return out
