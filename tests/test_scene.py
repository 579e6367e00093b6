"""Scenes: a table with meshes of the embedded dataset, seen by one depth camera, with noise."""

import json

import numpy as np
import pytest

from pipeline import Rig, make_renderer, normalize
from pipeline.geometry.points import normalize_points, render_points, voxelize_points
from pipeline.config import SceneConfig
from pipeline.learn.scene import plane_frame, segment

from .scenes import make_scene

OBJECTS = [("chair", (-0.5, 0.4), 0), ("monitor", (0.45, 0.35), 90), ("bed", (0.0, -0.5), 30)]


@pytest.fixture(scope="module")
def scene():
    return make_scene(OBJECTS)


def test_segmentation_finds_each_object(scene):
    pts, placed = scene
    plane, clusters = segment(pts, SceneConfig())
    np.testing.assert_allclose(np.abs(plane[:3]), [0, 0, 1], atol=0.02)
    assert plane[2] > 0, "the normal points towards the objects"
    assert len(clusters) == len(OBJECTS)
    centres = [np.asarray(v)[:, :2].mean(0) for v, _ in placed]
    for idx in clusters:
        c = pts[idx][:, :2].mean(0)
        assert min(np.linalg.norm(c - x) for x in centres) < 0.15
    assert len({int(np.argmin([np.linalg.norm(pts[i][:, :2].mean(0) - x) for x in centres])) for i in clusters}) == 3


def test_a_depth_image_with_intrinsics_is_a_scene_too(tmp_path):
    from PIL import Image

    from pipeline.learn.scene import load_points

    _, _, z, intr = make_scene(OBJECTS, depth=True)
    Image.fromarray(np.round(z * 1000).astype(np.uint16)).save(tmp_path / "depth.png")
    pts = load_points(tmp_path / "depth.png", intr, depth_scale=1000.0)
    assert len(pts) == (z > 0).sum()
    plane, clusters = segment(pts, SceneConfig())  # camera frame: the plane is tilted, still found
    assert len(clusters) == len(OBJECTS)
    with pytest.raises(Exception, match="intrinsics"):
        load_points(tmp_path / "depth.png")


def test_point_views_resemble_mesh_views_of_the_same_object(scene):
    import trimesh

    rig = Rig()
    renderer = make_renderer("open3d", rig)
    # fully sampled: every view matches the mesh's silhouette closely
    v, f = scene[1][0]
    n, _ = normalize(v, f)
    full, _ = trimesh.sample.sample_surface(trimesh.Trimesh(n, f), 30000, seed=0)
    pv = render_points(normalize_points(full)[0], rig)
    mv = renderer(n, f)
    iou = [((a > 0) & (b > 0)).sum() / ((a > 0) | (b > 0)).sum() for a, b in zip(pv, mv)]
    assert np.mean(iou) > 0.85 and min(iou) > 0.7
    # seen by one camera: the views towards the camera still match
    pts, placed = scene
    plane, clusters = segment(pts, SceneConfig())
    frame = plane_frame(plane)
    for idx, (v, f) in zip(sorted(clusters, key=lambda i: pts[i][:, 0].mean()),
                           sorted(placed, key=lambda m: m[0][:, 0].mean())):
        obj = pts[idx] @ frame.T
        mesh_local = v @ frame.T
        eye = np.array([1.6, -1.3, 1.5]) @ frame.T - mesh_local.mean(0)
        pos = rig.positions()
        best = int(np.argmax(pos @ eye / np.linalg.norm(eye)))
        pview = render_points(normalize_points(obj)[0], rig, views=[best])[0]
        mview = renderer(normalize(mesh_local, f)[0], f, views=[best])[0]
        iou = ((pview > 0) & (mview > 0)).sum() / ((pview > 0) | (mview > 0)).sum()
        assert iou > 0.6, iou
        g = voxelize_points(normalize_points(obj)[0])
        assert g.shape == (56, 56, 56) and g[3:53, 3:53, 3:53].any() and not g[:3].any()


def test_an_oracle_recognizes_every_object_of_the_scene_with_its_yaw(scene):
    """Known answers: a classifier that knows the canonical meshes (tests/oracle.py) names each
    candidate's class and yaw, and its box sits on the object."""
    from pipeline.config import DataSpec
    from pipeline.learn.pose import angle_diff
    from pipeline.learn.scene import recognize
    from pipeline.data.synthetic import make_shape

    from .oracle import OraclePredictor, paper_select

    pts, placed = scene
    meshes = {c: make_shape(c, np.random.default_rng([0, i])) for i, (c, _, _) in enumerate(OBJECTS)}
    # the paper's peaks: 12 spread views of a one-sided point cloud include views of its unseen back
    oracle = OraclePredictor(meshes, DataSpec().params(), selection=paper_select("peaks", 0))
    out = recognize(pts, oracle, SceneConfig())
    assert len(out["candidates"]) == len(OBJECTS)
    for c in out["candidates"]:
        centre = np.asarray(c["box"]["center"])[:2]
        name, xy, yaw = min(OBJECTS, key=lambda o: np.linalg.norm(centre - o[1]))
        assert np.linalg.norm(centre - xy) < 0.05
        assert c["class"] == name and angle_diff(c["pose"]["yaw_deg"], yaw) < 5, (name, yaw, c["pose"])
        assert c["pose"]["vote_deg"] == yaw
        rot = np.asarray(c["box"]["rotation"])
        np.testing.assert_allclose(rot.T @ rot, np.eye(3), atol=1e-9)


def test_scene_recognition_json_and_png(scene, tmp_path, trained_models):   # trained_models needs torch
    import open3d as o3d
    from typer.testing import CliRunner

    from pipeline.cli import app

    pts, _ = scene
    path = tmp_path / "scene.ply"
    o3d.io.write_point_cloud(str(path), o3d.geometry.PointCloud(o3d.utility.Vector3dVector(pts)))
    r = CliRunner().invoke(app, ["scene", str(path), "--models", str(trained_models / "models"), "--png",
                                 str(tmp_path / "scene.png"), "-o", str(tmp_path / "scene.json")])
    assert r.exit_code == 0, r.output
    out = json.loads((tmp_path / "scene.json").read_text())
    assert len(out["candidates"]) == 3
    for c in out["candidates"]:
        assert c["class"] in ("chair", "monitor", "table") and 0 < c["confidence"] <= 1
        rot = np.asarray(c["box"]["rotation"])
        np.testing.assert_allclose(rot.T @ rot, np.eye(3), atol=1e-9)
        assert all(e > 0 for e in c["box"]["extent"])
    assert (tmp_path / "scene.png").stat().st_size > 5000
    bad = CliRunner().invoke(app, ["scene", str(tmp_path / "none.ply"), "--models", str(trained_models / "models")])
    assert bad.exit_code == 1 and "not found" in bad.output
