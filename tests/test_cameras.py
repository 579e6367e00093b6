"""Cameras, metric depth, channels and rigs in the shards, checked against computations that
do not use the renderer: Open3D's closest-point query and its own ray cast of the source
mesh, from the cameras as stored."""

import json

import numpy as np
import pytest

from pipeline.config import DataSpec
from pipeline.data.build import render_split
from pipeline.data.dataset import scan
from pipeline.data.shards import SplitReader, view_depth, view_points
from pipeline.data.verify import verify_split
from pipeline.geometry.channels import AMBIENT, CHANNELS, decode_normals
from pipeline.geometry.meshio import load_mesh
from pipeline.geometry.rig import Rig

ALL = CHANNELS
SIZE = 96


def _some(modelnet10, split="test", every=9):
    classes, entries = scan(modelnet10, split)
    return classes, entries[::every]


@pytest.fixture(scope="module")
def builds(modelnet10, tmp_path_factory):
    """The same real meshes built three ways: the default, every channel (perspective), and
    every channel (orthographic)."""
    out = tmp_path_factory.mktemp("cameras")
    classes, entries = _some(modelnet10)
    specs = {"default": DataSpec(rig=Rig(image_size=SIZE)),
             # point-sampled shaded (antialias false): the formulas below are the pixel centre's
             "all": DataSpec(rig=Rig(image_size=SIZE), channels=ALL, antialias=False),
             "ortho": DataSpec(rig=Rig(image_size=SIZE, projection="orthographic"), channels=ALL,
                               antialias=False)}
    for name, spec in specs.items():
        render_split(modelnet10, entries, classes, out / name / "test", "test", spec, jobs=1, progress=False)
    return out, entries


def _scene(vertices, faces):
    import open3d as o3d

    s = o3d.t.geometry.RaycastingScene()
    s.add_triangles(o3d.core.Tensor(np.asarray(vertices, np.float32)), o3d.core.Tensor(np.asarray(faces, np.uint32)))
    return s


def _cast(scene, view, fx, fy, cx, cy, pose):
    """Independent z-depth of every pixel: one ray per pixel centre, from the stored camera."""
    import open3d as o3d

    n = view["depth"].shape[0]
    rows, cols = np.mgrid[0:n, 0:n]
    if view["projection"] == "perspective":
        d = np.stack([(cols + 0.5 - cx) / fx, -(rows + 0.5 - cy) / fy, -np.ones((n, n))], -1).reshape(-1, 3)
        o = np.zeros_like(d)
    else:
        o = np.stack([(cols + 0.5 - cx) / fx, -(rows + 0.5 - cy) / fy, np.zeros((n, n))], -1).reshape(-1, 3)
        d = np.broadcast_to([0.0, 0.0, -1.0], o.shape)
    rays = np.concatenate([o @ pose[:3, :3].T + pose[:3, 3], d @ pose[:3, :3].T], 1)   # cam-z of d is -1: t = z
    t = scene.cast_rays(o3d.core.Tensor(rays.astype(np.float32)))["t_hit"].numpy().reshape(n, n)
    t[~np.isfinite(t)] = 0
    return t


def _objects(split_dir):
    r = SplitReader(split_dir)
    objs = {o["object_id"]: o for o in r.objects()}
    views = {}
    for v in r.views():
        views.setdefault(v["object_id"], []).append(v)
    return r, objs, views


def _camera_figures(modelnet10, split_dir, perturb=None, use_metric=True):
    """Per object: the fraction of foreground points within half a voxel of the source mesh,
    the fraction of pixels whose hit/miss agrees with an independent ray cast (of the pixels
    either hits), and the fraction of both-hit pixels whose depths agree within 1e-3."""
    import open3d as o3d

    r, objs, views = _objects(split_dir)
    grid = r.manifest["params"]["grid"]
    out = {}
    for oid, vs in views.items():
        o = objs[oid]
        v, f = load_mesh(modelnet10 / o["source"])
        src = _scene(v, f)
        unit = _scene(v * o["norm_scale"] + o["norm_offset"], f)
        tol = 0.5 / grid / o["norm_scale"]
        near = hits = agree = seen = close = both = 0
        for view in vs:
            view = dict(view)
            if not use_metric:
                view.pop("metric_depth", None)
            if perturb:
                view = perturb(view)
            p = view_points(view, o)["source"]
            if len(p):
                q = src.compute_closest_points(o3d.core.Tensor(p.astype(np.float32)))["points"].numpy()
                near += int((np.linalg.norm(q - p, axis=1) < tol).sum())
                hits += len(p)
            z = view_depth(view)
            t = _cast(unit, view, view["fx"], view["fy"], view["cx"], view["cy"], np.asarray(view["pose"]))
            any_hit, both_hit = (t > 0) | (z > 0), (t > 0) & (z > 0)
            agree += int(((t > 0) == (z > 0))[any_hit].sum())
            seen += int(any_hit.sum())
            close += int((np.abs(t - z)[both_hit] < 1e-3).sum())
            both += int(both_hit.sum())
        out[oid] = (near / max(hits, 1), agree / max(seen, 1), close / max(both, 1))
    return out


@pytest.mark.parametrize("name", ["all", "ortho"])
def test_backprojected_points_lie_on_the_source_mesh(modelnet10, builds, name):
    out, _ = builds
    for use_metric in (True, False):      # metric depth, and the 8-bit depth decoded with its range
        figures = _camera_figures(modelnet10, out / name / "test", use_metric=use_metric)
        for oid, (surface, agree, close) in figures.items():
            assert surface >= 0.95, (oid, use_metric, surface)
            assert agree >= 0.995, (oid, agree)     # an independent ray cast sees the same pixels
            if use_metric:
                assert close >= 0.99, (oid, close)  # ... at the same depth


def _transposed(view):
    pose = np.asarray(view["pose"]).copy()
    pose[:3, :3] = pose[:3, :3].T
    return {**view, "pose": pose}


def _flipped(view):
    return {**view, "pose": np.asarray(view["pose"]) @ np.diag([1.0, -1.0, 1.0, 1.0])}


def _half_pixel(view):
    return {**view, "cx": view["cx"] + 0.5}


@pytest.mark.parametrize("perturb", [_transposed, _flipped, _half_pixel])
def test_the_check_fails_on_a_wrong_camera(modelnet10, builds, perturb):
    out, _ = builds
    figures = _camera_figures(modelnet10, out / "all" / "test", perturb=perturb)
    failed = [oid for oid, (surface, agree, close) in figures.items()
              if surface < 0.95 or agree < 0.995 or close < 0.99]
    assert len(failed) == len(figures), figures


def test_normals_are_the_hit_faces_and_face_the_camera(modelnet10, builds):
    import open3d as o3d

    out, _ = builds
    r, objs, views = _objects(out / "all" / "test")
    for oid, vs in views.items():
        o = objs[oid]
        v, f = load_mesh(modelnet10 / o["source"])
        fn = np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]])
        fn /= np.maximum(np.linalg.norm(fn, axis=1, keepdims=True), 1e-300)
        scene = _scene(v, f)
        good = total = facing = 0
        for view in vs:
            pts = view_points(view, o)
            rows, cols = pts["pixels"]
            n = decode_normals(view["normals"])[rows, cols]
            assert np.array_equal(view["normals"].any(axis=-1), view["mask"] > 0)
            q = scene.compute_closest_points(o3d.core.Tensor(pts["source"].astype(np.float32)))
            face = q["primitive_ids"].numpy().astype(np.int64)
            good += int((np.abs(np.sum(n * fn[face], axis=1)) > 0.99).sum())   # a face's normal either way
            total += len(n)
            cam = np.asarray(view["pose"])[:3, 3]
            facing += int((np.sum(n * (cam - pts["unit"]), axis=1) > 0).sum())
        assert good / total >= 0.95, (oid, good / total)
        assert facing / total >= 0.99, (oid, facing / total)


def test_shaded_views_follow_their_normals_and_the_headlight(builds):
    out, _ = builds
    for name in ("all", "ortho"):
        r, objs, views = _objects(out / name / "test")
        for oid, vs in views.items():
            diffs = []
            for view in vs:
                rows, cols = view_points(view, objs[oid])["pixels"]
                n = decode_normals(view["normals"])[rows, cols]
                pose = np.asarray(view["pose"])
                if view["projection"] == "perspective":     # the ray from the camera through each pixel
                    d = np.stack([(cols + 0.5 - view["cx"]) / view["fx"], -(rows + 0.5 - view["cy"]) / view["fy"],
                                  -np.ones(len(rows))], 1) @ pose[:3, :3].T
                else:
                    d = np.broadcast_to(-pose[:3, 2], (len(rows), 3))
                d = d / np.linalg.norm(d, axis=1, keepdims=True)
                want = 255 * (AMBIENT + (1 - AMBIENT) * np.clip(-np.sum(n * d, axis=1), 0, 1))
                diffs.append(np.abs(view["shaded"][rows, cols].astype(float) - want))
                assert not view["shaded"][view["mask"] == 0].any()
            diffs = np.concatenate(diffs)
            assert np.quantile(diffs, 0.99) <= 3, (oid, np.quantile(diffs, 0.99))


def test_default_build_depth_and_entropy_are_those_of_a_channels_build(builds):
    """The channels leave the paper's columns alone, and the default build writes no channel."""
    out, entries = builds
    import pyarrow.parquet as pq

    d = SplitReader(out / "default" / "test")
    a = SplitReader(out / "all" / "test")
    assert d.channels == ("depth",) and a.channels == ALL
    for kind, cols in (("views", ["object_id", "view", "depth", "entropy", "depth_near", "depth_far", "pose"]),
                       ("objects", ["object_id", "voxels", "entropy", "norm_scale", "norm_offset"])):
        td = pq.read_table(d.files(kind)[0], columns=cols)
        ta = pq.read_table(a.files(kind)[0], columns=cols)
        assert td.equals(ta), kind
    names = pq.read_schema(d.files("views")[0]).names
    assert not set(names) & {"metric_depth", "normals", "shaded", "mask"}


def test_depth_columns_decode_as_the_encoding_defines(modelnet10, builds):
    """The 8-bit depth is encode_depth of the renderer's z-depth (its one definition), the range
    is that of the hits, and it decodes back within half a step."""
    from pipeline.data.process import prepare_mesh
    from pipeline.geometry.depth import decode_depth, encode_depth
    from pipeline.geometry.entropy import view_entropies
    from pipeline.geometry.render import make_renderer

    out, entries = builds
    r, objs, views = _objects(out / "default" / "test")
    oid = entries[1].object_id
    v, f = load_mesh(modelnet10 / objs[oid]["source"])
    nv, _, transform = prepare_mesh(v, f, DataSpec(rig=Rig(image_size=SIZE)))
    z = make_renderer("raster", Rig(image_size=SIZE))(nv, f)
    assert np.allclose(objs[oid]["norm_scale"], transform[0, 0]) and np.allclose(objs[oid]["norm_offset"],
                                                                                  transform[:3, 3])
    for k, view in enumerate(views[oid]):
        assert np.array_equal(view["depth"], encode_depth(z[k]))
        hit = z[k] > 0
        assert view["depth_near"] == z[k][hit].min() and view["depth_far"] == z[k][hit].max()
        back = decode_depth(view["depth"], view["depth_near"], view["depth_far"])
        step = (view["depth_far"] - view["depth_near"]) / 254
        assert np.all(np.abs(back - z[k])[hit] <= step / 2 + 1e-6) and not back[~hit].any()
    assert np.allclose(objs[oid]["entropy"], view_entropies(encode_depth(z)), atol=1e-6)


def test_metric_depth_is_z_to_a_documented_step(builds):
    out, _ = builds
    rig = Rig(image_size=SIZE)
    for view in list(SplitReader(out / "all" / "test").views())[:60]:
        assert view["metric_depth"].dtype == np.uint16 and view["metric_depth_unit"] == rig.depth16_unit
        z = view["metric_depth"][view["mask"] > 0] * view["metric_depth_unit"]
        if len(z):   # the nearest and farthest hit, as the 8-bit depth's range says (float32)
            assert abs(z.min() - view["depth_near"]) <= rig.depth16_unit and \
                abs(z.max() - view["depth_far"]) <= rig.depth16_unit


# ---------------------------------------------------------------- rigs
def test_circle_and_dodecahedron_rigs():
    c = Rig(rig="circle-12")
    p = c.positions()
    assert c.n_views == 12 and np.allclose(np.degrees(np.arccos(p[:, 2] / 2)), 60)
    assert np.allclose(np.degrees(np.arctan2(p[:, 1], p[:, 0])) % 360, 30 * np.arange(12))
    assert list(c.ring_azimuth()[1]) == list(range(12)) and not c.is_grid
    d = Rig(rig="dodecahedron-20")
    u = d.positions() / 2
    assert d.n_views == 20 and np.allclose(np.linalg.norm(u, axis=1), 1)
    cos = u @ u.T
    np.fill_diagonal(cos, -2)
    nearest = np.sort(cos, axis=1)[:, -3:]          # each vertex has three neighbours at one angle
    assert np.allclose(nearest, nearest[0, 0]) and np.isclose(np.degrees(np.arccos(nearest[0, 0])), 41.81, atol=0.01)
    assert np.all(np.sort(cos, axis=1)[:, -4] < nearest[0, 0] - 0.1)
    polar = np.arccos(u[:, 2])
    assert np.all(np.diff(polar) >= -1e-9)           # ordered by polar angle
    for rig in (c, d):   # every camera looks at the origin with +Z projected as its up
        poses = rig.poses()
        assert np.allclose(-poses[:, :3, 2], -rig.positions() / np.linalg.norm(rig.positions(), axis=1)[:, None])
        assert np.all(poses[:, 2, 1] > 0) and np.allclose(np.einsum("nij,nik->njk", poses[:, :3, :3],
                                                                    poses[:, :3, :3]), np.eye(3))


def test_camera_files(tmp_path):
    csv = tmp_path / "cams.csv"
    csv.write_text("x,y,z\n2,0,0\n0,3,0.5\n")
    r = Rig(rig=str(csv))
    assert r.n_views == 2 and np.allclose(r.positions(), [[2, 0, 0], [0, 3, 0.5]])
    assert np.isclose(r.far, 3 + np.sqrt(3) / 2 + 0.05 + (np.hypot(3, 0.5) - 3)) and r.ring_azimuth()[0].tolist() == [-1, -1]
    js = tmp_path / "cams.json"
    js.write_text(json.dumps({"cameras": [{"position": [0, 0, 2.5], "up": [0, 1, 0]}]}))
    top = Rig(rig=str(js))
    assert np.allclose(top.poses()[0, :3, 1], [0, 1, 0])      # the given up, on the pole
    again = Rig.from_params({"rig": str(tmp_path / "gone.csv"), "cameras": [list(c) for c in r.cameras]})
    assert again.cameras == r.cameras                           # the record needs no file
    bad = {"x,y,z\n0.3,0.2,0.1\n": "inside the unit cube's bounding sphere",
           "x,y,z,up_x,up_y,up_z\n2,0,0,0,0,0\n": "zero up vector",
           "x,y,z,up_x,up_y,up_z\n2,0,0,1,0,0\n": "along its viewing direction",
           "x,y\n2,0\n": "no column z",
           "x,y,z\n0,0,2\n": "along its viewing direction"}
    for text, why in bad.items():
        csv.write_text(text)
        with pytest.raises(ValueError, match=why):
            Rig(rig=str(csv))
    with pytest.raises(ValueError, match="views.rig must be one of grid"):
        Rig(rig="icosahedron")


def test_bad_settings_are_refused_before_anything_is_written(modelnet10, tmp_path):
    from typer.testing import CliRunner

    from pipeline.cli import app

    inside = tmp_path / "inside.csv"
    inside.write_text("x,y,z\n0.2,0,0\n")
    cases = [(["--channel", "depth_png"], "unknown channel 'depth_png'"),
             (["--channel", "normals", "--renderer", "open3d"], "open3d backend cannot make normals"),
             (["--rig", str(inside)], "inside the unit cube"),
             (["--rig", "cube-6"], "views.rig must be one of")]
    for args, why in cases:
        out = tmp_path / "out"
        r = CliRunner().invoke(app, ["render", "--split", "test", "--root", str(modelnet10), "--out", str(out),
                                     "--limit", "1", "--jobs", "1", "-q", "--params", str(tmp_path / "none.yaml"),
                                     *args])
        assert r.exit_code != 0 and why in r.output, (args, r.output)
        assert not out.exists()


def test_grid_only_stages_refuse_another_rig(modelnet10, tmp_path):
    from pipeline.core.errors import DatasetError
    from pipeline.config import EntropyConfig
    from pipeline.learn.train import train_entropy

    classes, entries = _some(modelnet10, every=40)
    spec = DataSpec(rig=Rig(image_size=32, rig="circle-12"))
    for split in ("train", "test"):
        c, e = scan(modelnet10, split)
        render_split(modelnet10, e[:2], c, tmp_path / split, split, spec, jobs=1, progress=False)
    with pytest.raises(DatasetError, match=r"needs the grid of views \(views.rig: grid\).*circle-12"):
        train_entropy(tmp_path / "train", tmp_path / "test", tmp_path / "model", EntropyConfig(epochs=1))
    assert not (tmp_path / "model").exists()


# ---------------------------------------------------------------- consumers
@pytest.fixture(scope="module")
def other_rigs(modelnet10, tmp_path_factory):
    out = tmp_path_factory.mktemp("rigs")
    classes, entries = _some(modelnet10, every=12)
    circle = DataSpec(rig=Rig(image_size=64, rig="circle-12"), channels=("depth", "shaded"))
    dodeca = DataSpec(rig=Rig(image_size=64, rig="dodecahedron-20"), channels=("depth", "normals", "mask"))
    for name, spec in (("circle", circle), ("dodeca", dodeca)):
        render_split(modelnet10, entries, classes, out / name / "test", "test", spec, jobs=1, progress=False)
    return out, entries


def test_other_rigs_verify_and_load_in_datasets(other_rigs):
    datasets = pytest.importorskip("datasets")
    out, entries = other_rigs
    for name, n, channel in (("circle", 12, "shaded"), ("dodeca", 20, "normals")):
        split = out / name / "test"
        assert verify_split(split) == []
        ds = datasets.load_dataset(str(split), "views", split="test")
        assert len(ds) == n * len(entries) and ds[0]["object_id"] == entries[0].object_id
        img = np.asarray(ds[n - 1][channel])
        assert img.shape == ((64, 64, 3) if channel == "normals" else (64, 64))
        mine = next(v for k, v in enumerate(SplitReader(split).views()) if k == n - 1)
        assert np.array_equal(img, mine[channel])
        assert np.allclose(np.reshape(ds[n - 1]["pose"], (4, 4)), mine["pose"]) and ds[3]["fx"] == mine["fx"]
        objects = datasets.load_dataset(str(split), "objects", split="test")
        assert len(objects[0]["entropy"]) == n and len(objects[0]["norm_offset"]) == 3


def test_mvcnn_style_loader_yields_stacks_of_twelve(other_rigs):
    from pipeline.learn.torchdata import ObjectViews, loader

    out, entries = other_rigs
    split = out / "circle" / "test"
    r = SplitReader(split)
    stacks = list(loader(ObjectViews(split, channel="shaded", cameras=True), batch=2, workers=0))
    images = np.concatenate([s[0].numpy() for s in stacks])
    labels = np.concatenate([s[1].numpy() for s in stacks])
    poses = np.concatenate([s[2].numpy() for s in stacks])
    assert images.shape == (len(entries), 12, 64, 64) and images.dtype == np.uint8
    assert labels.tolist() == [e.label for e in entries]
    views = list(r.views())
    assert np.array_equal(images[1, 5], views[12 + 5]["shaded"]) and np.allclose(poses[0], Rig(
        image_size=64, rig="circle-12").poses(), atol=1e-6)
    with pytest.raises(Exception, match="no 'normals' channel"):
        ObjectViews(split, channel="normals")


def test_npz_shards_hold_the_same_channels(modelnet10, tmp_path):
    classes, entries = _some(modelnet10, every=60)
    for fmt in ("parquet", "npz"):
        render_split(modelnet10, entries[:1], classes, tmp_path / fmt, "test",
                     DataSpec(rig=Rig(image_size=32), channels=ALL, format=fmt), jobs=1, progress=False)
        assert verify_split(tmp_path / fmt) == []
    a, b = (list(SplitReader(tmp_path / fmt).views()) for fmt in ("parquet", "npz"))
    for x, y in zip(a, b):
        for c in ("depth", "metric_depth", "normals", "shaded", "mask", "pose", "depth_near", "fx"):
            assert np.array_equal(np.asarray(x[c]), np.asarray(y[c])), c


def test_webdataset_and_duckdb_read_the_cameras_and_channels(other_rigs, tmp_path):
    wds = pytest.importorskip("webdataset")
    duckdb = pytest.importorskip("duckdb")
    from pipeline.data.export import export_wds

    out, entries = other_rigs
    split = out / "dodeca" / "test"
    m = export_wds(split, tmp_path / "wds", progress=False)
    samples = list(wds.WebDataset(str(tmp_path / "wds" / m["urls"]), shardshuffle=False).decode("rgb8"))
    r = SplitReader(split)
    views = list(r.views())
    assert len(samples) == len(entries)
    s = samples[1]
    mine = [v for v in views if v["object_id"] == s["json"]["object_id"]]
    assert s["json"]["rig"]["rig"] == "dodecahedron-20" and len(s["json"]["poses"]) == 20
    assert np.allclose(np.reshape(s["json"]["poses"][7], (4, 4)), mine[7]["pose"])
    assert s["json"]["intrinsics"] == [float(mine[0][k]) for k in ("fx", "fy", "cx", "cy")]
    assert np.array_equal(s["07.normals.png"], mine[7]["normals"])
    q = duckdb.sql(f"SELECT view, fx, pose[16] AS last, depth_near < depth_far AS ok FROM '{split}/views-*.parquet' "
                   f"WHERE object_id = '{entries[0].object_id}' ORDER BY view").fetchall()
    assert [row[0] for row in q] == list(range(20)) and all(row[2] == 1.0 and row[3] for row in q)


def test_show_draws_another_rig_and_any_channel(other_rigs, tmp_path):
    from PIL import Image
    from typer.testing import CliRunner

    from pipeline.cli import app

    out, entries = other_rigs
    oid = entries[0].object_id
    r = CliRunner().invoke(app, ["show", oid, "--data", str(out / "dodeca"), "--channel", "normals",
                                 "-o", str(tmp_path / "n.png")])
    assert r.exit_code == 0, r.output
    with Image.open(tmp_path / "n.png") as im:
        assert im.size[0] > im.size[1]            # 20 views in rows of 12
    r = CliRunner().invoke(app, ["show", oid, "--data", str(out / "dodeca"), "--channel", "shaded"])
    assert r.exit_code != 0 and "no 'shaded' channel" in r.output
