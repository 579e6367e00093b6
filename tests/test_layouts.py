"""Exports in other training code's layouts (pipeline.data.layouts), each checked the way its
consumer reads it, by computations that do not reuse the exporter: the loaders' glob and
sort, the cameras of the views, back-projection of a NeRF frame onto the source mesh,
points on the mesh surface with outward normals."""

import glob
import hashlib
import io
import json
import math
from collections import Counter
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from pipeline import Rig
from pipeline.cli import app
from pipeline.config import DataSpec
from pipeline.data.build import render_split
from pipeline.data.dataset import scan
from pipeline.data.layouts import ExportRequest, export_layout
from pipeline.data.shards import SplitReader
from pipeline.geometry.meshio import load_mesh

CHANNELS = ("depth", "shaded", "metric_depth", "mask")
POINTS = 1500


@pytest.fixture(scope="module")
def builds(modelnet10, tmp_path_factory):
    """Real sample meshes (2 per class of 4 classes) on the three rigs, 3 objects per shard."""
    out = tmp_path_factory.mktemp("layouts")
    classes, entries = scan(modelnet10, "test")
    seen = Counter()
    keep = [e for e in entries if not e.error and e.class_name in ("bed", "chair", "monitor", "table")
            and (seen.update([e.class_name]) or seen[e.class_name] <= 2)]
    for rig in ("circle-12", "dodecahedron-20", "grid"):
        spec = DataSpec(rig=Rig(rig=rig, image_size=64), shard_size=3, channels=CHANNELS, points=0)   # no column
        render_split(modelnet10, keep, classes, out / rig / "test", "test", spec, jobs=1, progress=False)
    for fmt in ("parquet", "npz"):     # the points column (render.points)
        spec = DataSpec(rig=Rig(rig="circle-12", image_size=32), shard_size=3, format=fmt, points=POINTS)
        render_split(modelnet10, keep, classes, out / f"points-{fmt}" / "test", "test", spec, jobs=2, progress=False)
    return out


def views_by_object(split_dir) -> dict:
    """{object_id: its views rows in view order, each with its object's class_name}."""
    r = SplitReader(split_dir)
    cls = {o["object_id"]: o["class_name"] for o in r.objects(columns=["object_id", "class_name"])}
    out = {}
    for v in r.views():
        out.setdefault(v["object_id"], []).append({**v, "class_name": cls[v["object_id"]]})
    return out


def export(builds, rig, fmt, tmp_path, **kw):
    req = ExportRequest(fmt, **kw)
    return export_layout(builds / rig / "test", tmp_path / fmt, req, jobs=2, progress=False), tmp_path / fmt


def pixels(path) -> np.ndarray:
    from PIL import Image

    return np.asarray(Image.open(path))


def direction(v) -> np.ndarray:
    p = np.asarray(v["pose"], np.float64).reshape(4, 4)[:3, 3]
    return p / np.linalg.norm(p)


def test_mvcnn_glob_and_sort_gives_each_object_its_12_views_from_azimuth_0_counter_clockwise(builds, tmp_path):
    m, root = export(builds, "circle-12", "mvcnn", tmp_path)
    views = views_by_object(builds / "circle-12" / "test")
    classes = SplitReader(builds / "circle-12" / "test").classes
    n = 0
    for cls in classes:   # what mvcnn_pytorch's MultiviewImgDataset does with root_dir ROOT/*/test
        files = sorted(glob.glob(str(root) + "/" + cls + "/test/*.png"))
        assert len(files) % 12 == 0
        for i in range(0, len(files), 12):
            group = files[i:i + 12]
            assert group[0].split("/")[-3] == cls               # the class from the path, as it reads it
            oid = Path(group[0]).name.split("_shaded_v")[0]
            assert views[oid][0]["class_name"] == cls
            for k, f in enumerate(group):
                d = direction(views[oid][k])
                azimuth = math.degrees(math.atan2(d[1], d[0])) % 360
                assert abs(azimuth - 30 * k) < 1e-6 or abs(azimuth - 30 * k) > 359.99   # counter-clockwise
                assert abs(math.degrees(math.acos(d[2])) - 60) < 1e-6                   # 30 deg above the equator
                assert np.array_equal(pixels(f), views[oid][k]["shaded"])
            n += 1
    assert n == len(views) == m["objects"]
    assert len(glob.glob(str(root) + "/*/test/*shaded*.png")) == 12 * n   # SingleImgDataset's glob


# RotationNet's case-2 vertices, as its generate_case2_rotation_candidates.m lists them
PHI = (1 + 5 ** 0.5) / 2
CASE2 = [(1, 1, 1), (1, 1, -1), (1, -1, 1), (1, -1, -1), (-1, 1, 1), (-1, 1, -1), (-1, -1, 1), (-1, -1, -1),
         (0, 1 / PHI, PHI), (0, 1 / PHI, -PHI), (0, -1 / PHI, PHI), (0, -1 / PHI, -PHI),
         (PHI, 0, 1 / PHI), (PHI, 0, -1 / PHI), (-PHI, 0, 1 / PHI), (-PHI, 0, -1 / PHI),
         (1 / PHI, PHI, 0), (-1 / PHI, PHI, 0), (1 / PHI, -PHI, 0), (-1 / PHI, -PHI, 0)]


@pytest.mark.parametrize("fmt", ["rotationnet", "viewgcn"])
def test_dodecahedron_exports_sort_into_rotationnets_vertex_order(builds, tmp_path, fmt):
    m, root = export(builds, "dodecahedron-20", fmt, tmp_path, channel="depth")
    views = views_by_object(builds / "dodecahedron-20" / "test")
    want = np.asarray(CASE2) / np.linalg.norm(CASE2, axis=1, keepdims=True)
    if fmt == "rotationnet":   # torchvision ImageFolder on ROOT/val (-> test), then sorted(imgs), as it does
        from torchvision.datasets import ImageFolder

        ds = ImageFolder(str(root / "val"))
        imgs = sorted(ds.imgs)
        groups = [[p for p, _ in imgs[i:i + 20]] for i in range(0, len(imgs), 20)]
        labels = [ds.classes[imgs[i][1]] for i in range(0, len(imgs), 20)]
    else:
        groups, labels = [], []
        for cls in SplitReader(builds / "dodecahedron-20" / "test").classes:
            files = sorted(glob.glob(str(root) + "/" + cls + "/test/*.png"))
            groups += [files[i:i + 20] for i in range(0, len(files), 20)]
            labels += [cls] * (len(files) // 20)
    assert len(groups) == len(views) == m["objects"]
    for group, label in zip(groups, labels):
        oid = Path(group[0]).name.rsplit("_", 2 if fmt == "viewgcn" else 1)[0]
        assert views[oid][0]["class_name"] == label
        for k, f in enumerate(group):
            v = next(v for v in views[oid] if np.allclose(direction(v), want[k]))   # the view at vertex k
            assert np.array_equal(pixels(f), v["depth"]), (f, k)


def closest(vertices, faces, points) -> tuple[np.ndarray, np.ndarray]:
    """(distance, closest triangle) of each point to the mesh, by Open3D's ray-casting scene."""
    import open3d as o3d

    s = o3d.t.geometry.RaycastingScene()
    s.add_triangles(o3d.core.Tensor(np.asarray(vertices, np.float32)), o3d.core.Tensor(np.asarray(faces, np.uint32)))
    q = o3d.core.Tensor(np.asarray(points, np.float32))
    return s.compute_distance(q).numpy(), s.compute_closest_points(q)["primitive_ids"].numpy()


def containing_face(points, tri, tol=2e-6) -> np.ndarray:
    """The index of a triangle of (F, 3, 3) ``tri`` that each point lies on (within ``tol``,
    in float64: the ``%.6f`` text rounds by up to 5e-7 per coordinate), or -1."""
    a, e1, e2 = tri[:, 0], tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]
    n = np.cross(e1, e2)
    keep = np.linalg.norm(n, axis=1) > 1e-12
    a, e1, e2, n = a[keep], e1[keep], e2[keep], n[keep]
    index = np.flatnonzero(keep)
    unit_n = n / np.linalg.norm(n, axis=1, keepdims=True)
    d11, d12, d22 = (e1 * e1).sum(1), (e1 * e2).sum(1), (e2 * e2).sum(1)
    den = d11 * d22 - d12 ** 2
    out = np.full(len(points), -1)
    for i in range(0, len(points), 100):
        q = points[i:i + 100, None, :] - a[None]                        # (P, F, 3)
        plane = np.abs((q * unit_n[None]).sum(2))
        q1, q2 = (q * e1[None]).sum(2), (q * e2[None]).sum(2)
        u, w = (d22 * q1 - d12 * q2) / den, (d11 * q2 - d12 * q1) / den
        slack = tol / np.sqrt(np.minimum(d11, d22))[None]
        ok = (plane < tol) & (u >= -slack) & (w >= -slack) & (u + w <= 1 + slack)
        hit = ok.any(1)
        out[i:i + 100][hit] = index[ok.argmax(1)[hit]]
    return out


def project(frame_m, depth, intr):
    """The pixels of a z-depth image as points, by the transforms.json conventions
    (OpenGL camera: looks along -Z, +Y up; pixel centres at +0.5)."""
    rows, cols = np.nonzero(depth > 0)
    z = depth[rows, cols] * intr["depth_unit_scale_factor"]
    cam = np.stack([(cols + 0.5 - intr["cx"]) * z / intr["fl_x"], -(rows + 0.5 - intr["cy"]) * z / intr["fl_y"],
                    -z], axis=1)
    m = np.asarray(frame_m)
    return cam @ m[:3, :3].T + m[:3, 3]


def test_a_nerf_frame_back_projects_its_depth_onto_the_source_mesh(builds, modelnet10, tmp_path):
    from PIL import Image

    m, root = export(builds, "grid", "nerf", tmp_path)
    scene = sorted((root / "test").iterdir())[0]
    t = json.loads((scene / "transforms.json").read_text())
    assert (t["w"], t["h"]) == (64, 64) and len(t["frames"]) == 60
    assert t["camera_angle_x"] == pytest.approx(2 * math.atan(32 / t["fl_x"]))
    obj = next(o for o in SplitReader(builds / "grid" / "test").objects() if o["object_id"] == scene.name)
    v, f = load_mesh(modelnet10 / obj["source"])
    for frame in t["frames"][::7]:
        depth = np.asarray(Image.open(scene / frame["depth_file_path"])).astype(np.float64)
        rgba = np.asarray(Image.open(scene / frame["file_path"]))
        mask = np.asarray(Image.open(scene / frame["mask_path"]))
        assert rgba.shape == (64, 64, 4) and np.array_equal(rgba[..., 3] > 0, depth > 0) and \
            np.array_equal(mask > 0, depth > 0)
        points = project(frame["transform_matrix"], depth, t)
        source = (points - np.asarray(t["more_data"]["norm_offset"])) / t["more_data"]["norm_scale"]
        dist = closest(v, f, source[::5])[0]
        extent = np.ptp(v, axis=0).max()
        assert np.median(dist) < 1e-3 * extent and np.percentile(dist, 95) < 1e-2 * extent, frame["file_path"]
        wrong = project(np.asarray(frame["transform_matrix"]).T, depth, t)   # a transposed matrix misses it
        src = (wrong - np.asarray(t["more_data"]["norm_offset"])) / t["more_data"]["norm_scale"]
        assert np.median(closest(v, f, src[::5])[0]) > 2e-2 * extent
    blender = json.loads((scene / "transforms_train.json").read_text())
    assert all((scene / (fr["file_path"] + ".png")).is_file() for fr in blender["frames"])   # the loaders add .png
    held = json.loads((scene / "transforms_test.json").read_text())["frames"]
    assert len(blender["frames"]) + len(held) == 60 and not {f["file_path"] for f in held} & \
        {f["file_path"] for f in blender["frames"]}


def test_points_lie_on_the_mesh_with_the_faces_normals_outward(builds, modelnet10, tmp_path):
    m, root = export(builds, "circle-12", "points", tmp_path, root=str(modelnet10), n_points=2000)
    classes = (root / "modelnet10_shape_names.txt").read_text().split()
    assert classes == SplitReader(builds / "circle-12" / "test").classes
    names = (root / "modelnet10_test.txt").read_text().split()
    objs = {o["object_id"]: o for o in SplitReader(builds / "circle-12" / "test").objects()}
    assert sorted(names) == sorted(objs)
    for name in names[::3]:
        cls = "_".join(name.split("_")[:-1])          # PointNet++'s loader takes the class so
        rows = np.loadtxt(root / cls / f"{name}.txt", delimiter=",")
        assert rows.shape == (2000, 6) and objs[name]["class_name"] == cls
        on_surface(rows, objs[name], modelnet10)
    again, _ = export(builds, "circle-12", "points", tmp_path / "again", root=str(modelnet10), n_points=2000)
    assert again["files"] == m["files"]                                       # seeded: the same bytes


def on_surface(rows, obj, modelnet10, tol=2e-6):
    """Assert (n, 6) rows lie on the object's normalized source mesh, each normal its face's (unit)."""
    v, f = load_mesh(modelnet10 / obj["source"])
    unit = v * obj["norm_scale"] + np.asarray(obj["norm_offset"])
    assert np.all(np.abs(rows[:, :3]) <= 0.5 + 1e-6)                       # the unit cube
    tri = containing_face(rows[:, :3], unit[f], tol)
    assert np.all(tri >= 0)                                              # every point on a triangle
    t = unit[f[tri]]
    face_n = np.cross(t[:, 1] - t[:, 0], t[:, 2] - t[:, 0])
    cos = np.abs(np.sum(rows[:, 3:] * face_n / np.linalg.norm(face_n, axis=1, keepdims=True), axis=1))
    assert np.median(cos) > 0.999 and np.linalg.norm(rows[:, 3:], axis=1) == pytest.approx(1, abs=1e-5)


@pytest.mark.parametrize("fmt", ["parquet", "npz"])
def test_the_points_column_holds_surface_samples_that_exports_and_datasets_read_unchanged(builds, modelnet10,
                                                                                           tmp_path, fmt):
    from pipeline.data.export import export_wds
    from pipeline.data.verify import verify_split

    split = builds / f"points-{fmt}" / "test"
    assert verify_split(split) == []
    objs = list(SplitReader(split).objects())
    assert len(objs) == 8 and all(o["points"].shape == (POINTS, 6) and o["points"].dtype == np.float32 for o in objs)
    for o in objs[::3]:
        on_surface(o["points"].astype(np.float64), o, modelnet10, tol=1e-6)
    # the points export copies the column (no meshes needed) ...
    m, root = export(builds, f"points-{fmt}", "points", tmp_path)
    assert m["objects"] == len(objs)
    for o in objs:
        rows = np.loadtxt(root / o["class_name"] / f"{o['object_id']}.txt", delimiter=",")
        assert np.abs(rows - o["points"]).max() <= 5e-7 + 1e-7
    # ... and sampling the meshes of a build without the column gives the same samples
    _, sampled = export(builds, "circle-12", "points", tmp_path / "sampled", root=str(modelnet10), n_points=POINTS)
    for o in objs[:3]:
        rows = np.loadtxt(sampled / o["class_name"] / f"{o['object_id']}.txt", delimiter=",")
        assert np.abs(rows - o["points"]).max() <= 2e-6
    # WebDataset: <key>.points.npy is the column
    import tarfile

    export_wds(split, tmp_path / "wds", progress=False)
    with tarfile.open(sorted((tmp_path / "wds").glob("*.tar.gz"))[0]) as tar:
        got = np.load(io.BytesIO(tar.extractfile(f"{objs[0]['object_id']}.points.npy").read()))
    assert np.array_equal(got, objs[0]["points"])
    if fmt == "parquet":
        datasets = pytest.importorskip("datasets")
        ds = datasets.load_dataset(str(split), "objects", split="test", cache_dir=str(tmp_path / "hf"))
        assert np.array_equal(np.asarray(ds[1]["points"], np.float32), objs[1]["points"])


def test_points_are_seeded_by_the_mesh_and_checked_by_verify(builds, tmp_path):
    import shutil

    import pyarrow as pa
    import pyarrow.parquet as pq

    from pipeline.data.verify import verify_split

    a = {o["object_id"]: o["points"] for o in SplitReader(builds / "points-parquet" / "test").objects()}
    b = {o["object_id"]: o["points"] for o in SplitReader(builds / "points-npz" / "test").objects()}
    assert a.keys() == b.keys() and all(np.array_equal(a[k], b[k]) for k in a)   # same mesh, same samples
    bad = tmp_path / "bad"
    shutil.copytree(builds / "points-parquet" / "test", bad)
    f = sorted(bad.glob("objects-*.parquet"))[0]
    pf = pq.ParquetFile(f)
    t = pf.read()
    pts = np.asarray(t.column("points").to_pylist(), np.float32)
    pts[0, :, 3:] *= 2                                                       # normals no longer unit
    col = pa.FixedSizeListArray.from_arrays(pa.FixedSizeListArray.from_arrays(pa.array(pts.reshape(-1)), 6), POINTS)
    t = t.set_column(t.schema.get_field_index("points"), t.schema.field("points"), col)
    pq.write_table(t.replace_schema_metadata({b"more_data": pf.metadata.metadata[b"more_data"]}), f)
    manifest = json.loads((bad / "manifest.json").read_text())               # a consistent, wrong shard
    manifest["shards"][0]["objects_sha256"] = hashlib.sha256(f.read_bytes()).hexdigest()
    (bad / "manifest.json").write_text(json.dumps(manifest))
    problems = verify_split(bad, deep=True)
    assert any("normals are not unit" in p for p in problems), problems


def test_render_points_is_a_count_and_older_records_have_none():
    from pipeline.config import RenderConfig

    for bad in (-1, 2.5, True, "2048"):
        with pytest.raises(ValueError, match="render.points"):
            RenderConfig(points=bad)
    spec = DataSpec(points=64)
    assert spec.params()["points"] == 64 and DataSpec.from_params(spec.params()).points == 64
    old = {k: v for k, v in spec.params().items() if k != "points"}          # a manifest from before the column
    assert DataSpec.from_params(old).points == 0


def test_outward_faces_winds_real_meshes_as_trimesh_does(modelnet10):
    """Per connected part, the same winding as trimesh's fix_normals (or the whole part flipped:
    an open part keeps its first face's winding, and the two pick another first face)."""
    import trimesh
    from scipy.sparse.csgraph import connected_components

    from pipeline.geometry.surface import outward_faces

    for path in sorted(modelnet10.glob("*/test/*.off"))[::4]:
        v, f = load_mesh(path)
        m = trimesh.Trimesh(v, f, process=False)
        m.update_faces(m.nondegenerate_faces())
        m.fix_normals(multibody=True)
        mine = outward_faces(v, f)
        assert len(mine) == len(m.faces)
        ours = trimesh.Trimesh(v, mine, process=False)
        assert ours.is_winding_consistent == m.is_winding_consistent, path
        _, part = connected_components(m.face_adjacency_graph_sparse if hasattr(m, "face_adjacency_graph_sparse")
                                       else _adjacency(len(m.faces), m.face_adjacency), directed=False)
        same = np.sum(np.asarray(m.face_normals) * np.asarray(ours.face_normals), axis=1) > 0
        for p in np.unique(part):
            assert len(set(same[part == p])) == 1, (path, p)


def _adjacency(n, pairs):
    from scipy.sparse import coo_matrix

    pairs = np.asarray(pairs).reshape(-1, 2)
    return coo_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])), shape=(n, n))


def test_a_triangle_soup_keeps_every_face_as_it_was(modelnet10):
    """chair_0003's faces share no vertex: no neighbours, nothing to re-wind, no failure."""
    from pipeline.geometry.surface import outward_faces

    v, f = load_mesh(modelnet10 / "chair" / "train" / "chair_0003.off")
    assert len(v) == 3 * len(f)
    out = outward_faces(v, f)
    import trimesh

    keep = trimesh.triangles.nondegenerate(v[f], height=trimesh.tol.merge)
    assert keep.sum() > 0.9 * len(f) and np.array_equal(out, f[keep])


def test_a_closed_mesh_wound_inside_out_is_turned_outward():
    import trimesh

    from pipeline.geometry.surface import object_rng, outward_faces, sample_surface

    ball = trimesh.creation.icosphere(subdivisions=2)
    inside_out = np.asarray(ball.faces)[:, ::-1]
    p, n = sample_surface(ball.vertices, outward_faces(ball.vertices, inside_out), 2000, object_rng("ball"))
    assert np.all(np.sum(n * p, axis=1) > 0)


def test_surface_normals_point_outward_whatever_the_faces_winding():
    import trimesh

    from pipeline.geometry.surface import object_rng, outward_faces, sample_surface

    box = trimesh.creation.box(extents=(1.0, 0.6, 0.4))
    faces = np.asarray(box.faces).copy()
    faces[::2] = faces[::2, ::-1]                                             # half the faces wound inward
    p, n = sample_surface(box.vertices, outward_faces(box.vertices, faces), 4000, object_rng("box"))
    assert np.all(np.sum(n * p, axis=1) > 0)                                   # convex, centred: outward
    p2, n2 = sample_surface(box.vertices, faces, 4000, object_rng("box"))
    assert np.mean(np.sum(n2 * p2, axis=1) > 0) < 0.75                         # unrepaired, many inward
    counts = np.histogram(np.abs(p)[:, 2], bins=[0, 0.1999, 0.2001])[0]
    area_top = 2 * 1.0 * 0.6 / (2 * (1.0 * 0.6 + 1.0 * 0.4 + 0.6 * 0.4))      # area-weighted: the share on z = +-0.2
    assert counts[1] / 4000 == pytest.approx(area_top, abs=0.03)


def test_bad_requests_fail_before_anything_is_written(builds, tmp_path):
    def run(split, fmt, *more):
        out = tmp_path / f"{fmt}-{split.parent.name}"
        r = CliRunner().invoke(app, ["export", str(split), "--out", str(out), "--format", fmt, "-q", *more])
        assert r.exit_code != 0 and not out.exists(), r.output
        return r.output

    assert "reads the circle-12 rig" in run(builds / "grid" / "test", "mvcnn") and "--rig circle-12" in \
        run(builds / "grid" / "test", "mvcnn")
    assert "--channel normals" in run(builds / "circle-12" / "test", "mvcnn", "--channel", "normals")
    said = run(builds / "grid" / "test", "points")                        # no column, no --root
    assert "has no points column" in said and "--root" in said and "render.points: 10000" in said
    said = run(builds / "points-parquet" / "test", "points", "--points", "500")   # not the column's count
    assert f"holds {POINTS} points per object" in said and "--root" in said
    r = CliRunner().invoke(app, ["export", str(builds / "grid" / "test"), "--out", str(tmp_path / "x"),
                                 "--format", "voxnet"])
    assert r.exit_code != 0 and "voxnet" in r.output and not (tmp_path / "x").exists()


def test_an_interrupted_export_resumes_and_ends_identical(builds, tmp_path):
    m, root = export(builds, "circle-12", "mvcnn", tmp_path)
    victim = sorted(m["files"])[5]
    (root / victim).write_bytes(b"cut off")                  # as a killed run could leave a shard unfinished
    (root / "export-test.json").unlink()
    said = []
    again = export_layout(builds / "circle-12" / "test", root, ExportRequest("mvcnn"), jobs=1, progress=False,
                          log=said.append)
    n = len(SplitReader(builds / "circle-12" / "test").manifest["shards"])
    assert said == [f"export test as mvcnn: {n - 1} shard(s) kept from an earlier run, 1 to write"]
    assert again == m and (root / victim).read_bytes() != b"cut off"
