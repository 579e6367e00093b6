"""The area-averaged rgb against the suite's own supersampled ray cast (tests/raycast_reference.py),
and what reading files as the reference importers do gives: glTF upright, MTL without Kd, MASK holes."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import ndimage

from pipeline.data.process import process_mesh
from pipeline.config import DataSpec
from pipeline.geometry.channels import render_channels
from pipeline.geometry.color import render_rgb
from pipeline.geometry.meshio import load_mesh
from pipeline.geometry.render import make_renderer
from pipeline.geometry.rig import Rig

from pipeline.geometry.normalize import normalize

from .conftest import sample_files
from .raycast_reference import agreement, assets, card, disc_cutout, reference_rgba, textured, uv_sphere

RIG = Rig(image_size=128)
VIEWS = [0, 10, 25, 40]


@pytest.fixture(scope="module")
def procedural():
    return assets()


@pytest.mark.parametrize("name", ["one-texel checker sphere", "fine stripes cylinder", "cut-out card"])
def test_the_default_rgb_is_the_area_average_of_the_reference(procedural, name):
    v, f, look = procedural[name]
    ref, cover = reference_rgba(v, f, look, RIG, VIEWS, rays=16)
    depth, ids = make_renderer("raster", RIG).render_ids(v, f, views=VIEWS, cutout=look.cutout())
    ours = agreement(render_rgb(depth, ids, v, f, look, RIG, views=VIEWS), ref, cover)
    point = agreement(render_rgb(depth, ids, v, f, look, RIG, views=VIEWS, antialias=False), ref, cover)
    assert ours["mae"] <= 2.0 and ours["within8"] >= 0.95 and ours["alpha_err"] <= 0.06, ours
    assert point["alpha_err"] > 0.15, point          # the check can fail: point samples do not pass it
    if name != "cut-out card":
        assert point["mae"] > 5.0, point


def test_a_one_texel_checker_averages_to_srgb_188(procedural):
    v, f, look = procedural["one-texel checker sphere"]
    depth, ids = make_renderer("raster", RIG).render_ids(v, f, views=VIEWS)
    rgb = render_rgb(depth, ids, v, f, look, RIG, views=VIEWS)
    inner = rgb[..., 3] == 255
    assert abs(np.median(rgb[..., 0][inner].astype(float)) - 188) <= 1


def test_the_squares_card_at_the_default_size_is_its_box_average(procedural):
    """Seen obliquely and at a grazing angle, 224 px: squares of 8 texels, about a pixel each,
    where a filter wider than the pixel's box blurs what the box keeps (OpenGL's anisotropic
    trilinear choice: 4.90/255, 71.6 %; docs/conventions.md "Colour" has the figures)."""
    v, f, look = procedural["squares card"]
    rig, views = Rig(), [25, 40]
    ref, cover = reference_rgba(v, f, look, rig, views, rays=16)
    depth, ids = make_renderer("raster", rig).render_ids(v, f, views=views)
    g = agreement(render_rgb(depth, ids, v, f, look, rig, views=views), ref, cover)
    point = agreement(render_rgb(depth, ids, v, f, look, rig, views=views, antialias=False), ref, cover)
    assert g["mae"] <= 2.0 and g["within8"] >= 0.95 and g["alpha_err"] <= 0.06, g
    assert point["mae"] > 10, point


def test_the_silhouette_of_triangles_finer_than_the_pixels_is_their_coverage():
    # 36,480 triangles at 128 px: at the silhouette each pixel holds triangles that no pixel
    # centre sees
    v, f, uv = uv_sphere(192, 96)
    look = textured(f, uv, np.full((4, 4, 3), 200, np.uint8))
    ref, cover = reference_rgba(v, f, look, RIG, VIEWS, rays=16)
    depth, ids = make_renderer("raster", RIG).render_ids(v, f, views=VIEWS)
    ours = agreement(render_rgb(depth, ids, v, f, look, RIG, views=VIEWS), ref, cover)
    assert ours["alpha_err"] <= 0.06, ours


def _sliver_card(strips: int = 150):
    """A unit card in the XZ plane of ``strips`` black and white strips along X, narrower than
    a pixel at 128 px; every other strip is split at a point along its length, so no two strips
    share an edge (T-junctions, as CAD exports have): the triangles a pixel holds are not those
    its centre sees nor their neighbours across edges."""
    v, f, uv = [], [], []
    z = np.linspace(-0.5, 0.5, strips + 1)
    for i in range(strips):
        xs = [-0.5, 0.5] if i % 2 == 0 else [-0.5, -0.3 + 0.6 * ((0.37 * i) % 1.0), 0.5]
        base = len(v)
        for zz in (z[i], z[i + 1]):
            v += [[x, 0.0, zz] for x in xs]
        uv += [[0.25 + 0.5 * (i % 2), 0.5]] * (2 * len(xs))
        k = len(xs)
        for j in range(k - 1):
            f += [[base + j, base + j + 1, base + k + j + 1], [base + j, base + k + j + 1, base + k + j]]
    return np.array(v), np.array(f), np.array(uv, np.float32)


def test_triangles_no_centre_sees_and_no_edge_joins_are_in_the_area_average():
    v, f, uv = _sliver_card()
    look = textured(f, uv, np.array([[[0, 0, 0], [255, 255, 255]]], np.uint8))
    ref, cover = reference_rgba(v, f, look, RIG, VIEWS, rays=16)
    depth, ids = make_renderer("raster", RIG).render_ids(v, f, views=VIEWS)
    ours = agreement(render_rgb(depth, ids, v, f, look, RIG, views=VIEWS), ref, cover)
    point = agreement(render_rgb(depth, ids, v, f, look, RIG, views=VIEWS, antialias=False), ref, cover)
    assert ours["interior"] > 2000, ours
    assert ours["mae"] <= 2.0 and ours["within8"] >= 0.95 and ours["alpha_err"] <= 0.06, ours
    assert point["mae"] > 10, point


def _steep_pair(tilt_deg: float, behind: float):
    """Two triangles on one plane tilted ``tilt_deg`` from facing view 0's camera (about its
    vertical axis, 2 units in front of it), the second moved ``behind`` along the view
    direction; a pixel on the first and its right-hand neighbour on the second, with their
    true depths. Returns the arguments of ``antialias._continuous``."""
    from pipeline.geometry import antialias

    pose = RIG.poses()[0]
    rot, origin = pose[:3, :3], pose[:3, 3]
    fx, fy, cx, cy = RIG.intrinsics()
    a = np.radians(tilt_deg)
    normal = np.array([np.sin(a), 0.0, np.cos(a)])           # camera frame: the camera looks along -z
    point = np.array([0.0, 0.0, -2.0])

    def depth_at(row, col, shift):                          # the plane (moved back by shift) along the pixel's ray
        ray = np.array([(col + 0.5 - cx) / fx, (cy - 0.5 - row) / fy, -1.0])
        return float(normal @ (point - [0, 0, shift]) / (normal @ ray))

    def on_plane(x, y, shift):                              # the plane's point at camera (x, y)
        z = -2.0 - shift - (normal[0] * x + normal[1] * y) / normal[2]
        return np.array([x, y, z])

    r, c = int(cy), int(cx)
    cam = np.array([on_plane(-0.3, -0.3, 0), on_plane(0.0, -0.3, 0), on_plane(0.0, 0.3, 0),
                    on_plane(0.0, -0.3, behind), on_plane(0.3, -0.3, behind), on_plane(0.0, 0.3, behind)])
    v = cam @ rot.T + origin                                   # camera frame -> world
    f = np.array([[0, 1, 2], [3, 4, 5]], np.int64)
    dt, dq = depth_at(r, c, 0.0), depth_at(r, c + 1, behind)
    camera = antialias.Camera(pose[None, :3, :3], pose[None, :3, 3], fx, fy, cx, cy, True)
    pts = antialias.Points(*(np.empty(len(v)) for _ in range(3)), np.empty(len(v), bool))
    antialias._screen_points(v, camera, 0, pts)
    args = (0, 1, dt, dq, r, c, r, c + 1, f, pts, True, np.empty(16))
    return antialias, args


def test_a_steep_surface_is_not_an_occlusion_but_a_surface_behind_is():
    antialias, args = _steep_pair(85.0, 0.0)
    dt, dq = args[2], args[3]
    assert abs(dt - dq) > antialias.DEPTH_STEP                  # the depth step alone would call it an occlusion
    assert antialias._continuous(*args)                        # along the plane: one surface
    antialias, args = _steep_pair(85.0, 0.1)                   # the same, the second triangle 0.1 behind
    assert not antialias._continuous(*args)
    antialias, args = _steep_pair(0.0, 0.1)                    # facing the camera, 0.1 apart
    assert not antialias._continuous(*args)


def _screen_coefficients(corners):
    """antialias._coefficients' rows of a screen triangle (offsets from a pixel centre)."""
    (x0, y0), (x1, y1), (x2, y2) = corners
    inv = 1.0 / ((x1 - x0) * (y2 - y0) - (y1 - y0) * (x2 - x0))
    cf = np.zeros(16)
    cf[0:3] = -(y2 - y1) * inv, (x2 - x1) * inv, ((y2 - y1) * x1 - (x2 - x1) * y1) * inv
    cf[3:6] = -(y0 - y2) * inv, (x0 - x2) * inv, ((y0 - y2) * x2 - (x0 - x2) * y2) * inv
    cf[6:9] = -(y1 - y0) * inv, (x1 - x0) * inv, ((y1 - y0) * x0 - (x1 - x0) * y0) * inv
    return cf


def test_the_part_of_the_pixel_square_a_triangle_covers_is_exact():
    from pipeline.geometry.coverage import _square_clip

    scratch = [np.empty(8) for _ in range(4)]
    # the half above the diagonal, either winding: area 1/2, centroid (-1/6, 1/6)
    for corners in (((-1, -1), (1, 1), (-1, 1)), ((-1, -1), (-1, 1), (1, 1))):
        assert np.allclose(_square_clip(_screen_coefficients(corners), *scratch), (0.5, -1 / 6, 1 / 6))
    assert _square_clip(_screen_coefficients(((-1, -1), (3, -1), (-1, 3))), *scratch)[0] == 1.0
    assert _square_clip(_screen_coefficients(((2, 2), (3, 2), (2, 3))), *scratch)[0] == 0.0
    rng = np.random.default_rng(7)
    g = (np.arange(1000) + 0.5) / 1000 - 0.5
    x, y = np.meshgrid(g, g)
    for _ in range(5):                                      # against a million point samples
        cf = _screen_coefficients(rng.uniform(-1.2, 1.2, (3, 2)))
        l0, l1 = cf[0] * x + cf[1] * y + cf[2], cf[3] * x + cf[4] * y + cf[5]
        inside = (l0 >= 0) & (l1 >= 0) & (1 - l0 - l1 >= 0)
        area, cx, cy = _square_clip(cf, *scratch)
        assert abs(area - inside.mean()) < 2e-3
        if inside.mean() > 0.05:
            assert abs(cx - x[inside].mean()) < 5e-3 and abs(cy - y[inside].mean()) < 5e-3


def test_the_creases_of_a_lit_faceted_mesh_are_area_averages(tmp_path):
    # a mesh without colour is grey under the headlight, one shade per flat facet: each pixel a
    # crease crosses is the facets' shades weighted by the areas they cover (the reference: its
    # own normals and headlight, 16 x 16 rays)
    import trimesh

    path = tmp_path / "ico.off"
    trimesh.creation.icosphere(2).export(path)
    v, f, look = load_mesh(path, appearance=True)
    v = normalize(v, f)[0]
    assert not look.colored
    ref, cover = reference_rgba(v, f, look, RIG, VIEWS, rays=16, lit=True)
    depth, ids = make_renderer("raster", RIG).render_ids(v, f, views=VIEWS)
    ours = render_rgb(depth, ids, v, f, look, RIG, views=VIEWS)
    point = render_rgb(depth, ids, v, f, look, RIG, views=VIEWS, antialias=False)
    crease = (cover >= 1) & (np.abs(point[..., :3].astype(int) - ref[..., :3]).max(-1) > 2)
    assert crease.sum() > 500                               # the point samples miss there
    err = np.abs(ours[..., :3].astype(int) - ref[..., :3])[crease]
    assert err.mean() <= 0.3 and err.max() <= 3, (err.mean(), err.max())
    assert np.abs(point[..., :3].astype(int) - ref[..., :3])[crease].mean() > 3
    assert agreement(ours, ref, cover)["alpha_err"] <= 0.06


def test_a_mask_cutout_is_a_hole_in_every_channel():
    v, f, uv = card()
    radius = 0.3
    look = textured(f, uv, disc_cutout(radius=radius), mode=1)
    rig = Rig(image_size=96)
    spec = DataSpec(rig=rig, channels=("depth", "metric_depth", "normals", "mask", "rgb"), points=0)
    obj = process_mesh(v, f, make_renderer("raster", rig), spec, appearance=look)
    plain = process_mesh(v, f, make_renderer("raster", rig), spec, appearance=None)
    # the analytic hole: each pixel centre's ray meets the card's plane y = 0 at (x, z); inside the disc -> no hit
    poses, (fx, fy, cx, cy) = rig.poses(), rig.intrinsics()
    holes = 0
    for k in range(rig.n_views):
        rot, o = poses[k, :3, :3], poses[k, :3, 3]
        c, r = np.meshgrid(np.arange(96) + 0.5, np.arange(96) + 0.5)
        d = np.stack([(c - cx) / fx, -(r - cy) / fy, -np.ones_like(c)], -1) @ rot.T
        with np.errstate(divide="ignore", invalid="ignore"):
            t = -o[1] / d[..., 1]
        p = o + t[..., None] * d
        uvp = np.stack([p[..., 0] + 0.5, p[..., 2] + 0.5], -1)
        on = (t > 0) & (np.abs(p[..., 0]) < 0.5) & (np.abs(p[..., 2]) < 0.5)
        inside = on & (np.hypot(uvp[..., 0] - 0.5, uvp[..., 1] - 0.5) < radius - 0.02)
        solid = on & (np.hypot(uvp[..., 0] - 0.5, uvp[..., 1] - 0.5) > radius + 0.02) & \
            (np.abs(p[..., 0]) < 0.48) & (np.abs(p[..., 2]) < 0.48)
        ch = {c2: obj.channels[c2][k] for c2 in ("metric_depth", "mask", "rgb")}
        assert not obj.depth[k][inside].any() and not ch["metric_depth"][inside].any()
        deep = ndimage.binary_erosion(inside, iterations=2)    # rgb's alpha is coverage: a pixel's square inside
        assert not ch["mask"][inside].any() and not ch["rgb"][..., 3][deep].any()
        assert (ch["mask"][solid] == 255).all()
        assert plain.channels["mask"][k][inside].all()       # without the material: a solid quad
        holes += int(inside.sum())
    assert holes > 1000


def test_a_blend_layer_is_composited_over_the_opaque_surface_behind_it():
    """glTF BLEND (docs/conventions.md "Colour"): in rgb, alpha * colour + (1 - alpha) * behind in
    linear light, straight alpha; the geometric channels treat the layer as opaque."""
    from pipeline.data.process import prepare_mesh
    from pipeline.geometry.color import Appearance

    front, ff, _ = card()                                   # y = 0, x and z in [-0.5, 0.5]: BLEND, red, alpha 0.5
    back = front * [0.4, 1.0, 0.4] + [0.0, -0.4, 0.0]         # y = -0.4, smaller: opaque blue
    v, f = np.vstack([front, back]), np.vstack([ff, ff + 4])
    corners = np.repeat(np.array([[0], [0], [1], [1]], np.int32), 3, axis=1)
    look = dict(colors=np.array([[1, 0, 0], [0, 0, 1]], np.float32), color_index=corners,
                alphas=np.array([0.5, 1.0], np.float32))
    blend = Appearance(**look, face_mode=np.array([2, 2, 0, 0], np.int8), cutoff=np.full(4, 0.5, np.float32))
    opaque = Appearance(**look)
    rig = Rig(image_size=96)
    spec = DataSpec(rig=rig, channels=("depth", "metric_depth", "normals", "mask", "rgb"), points=0)
    renderer = make_renderer("raster", rig)
    obj = process_mesh(v, f, renderer, spec, appearance=blend)
    solid = process_mesh(v, f, renderer, spec, appearance=opaque)
    for c in ("metric_depth", "normals", "mask"):                # the layer is opaque to them
        assert np.array_equal(obj.channels[c], solid.channels[c]), c
    assert np.array_equal(obj.depth, solid.depth)
    # which surface each pixel centre sees, in the frame process_mesh renders in (the test's own rasters)
    vn, _, _ = prepare_mesh(v, f, spec)
    _, ids = renderer.render_ids(vn, f)
    _, behind = renderer.render_ids(vn, f[2:])
    def inner(m):   # two pixels inside a region of each view: no edge crosses these pixels
        return np.stack([ndimage.binary_erosion(x, iterations=2) for x in m])

    on_front = inner((ids >= 0) & (ids <= 1))
    over_back, over_nothing = on_front & inner(behind >= 0), on_front & inner(behind < 0)
    back_seen = inner(ids >= 2)
    rgba = obj.channels["rgb"].astype(int)
    assert over_back.sum() > 500 and over_nothing.sum() > 500 and back_seen.sum() > 500
    # half red over blue: linear (0.5, 0, 0.5) -> sRGB 188; covered, so alpha 255
    assert np.abs(rgba[over_back] - [188, 0, 188, 255]).max() <= 1
    # over the background: the colour of the covered part (straight alpha), alpha 0.5 -> 128
    assert np.abs(rgba[over_nothing] - [255, 0, 0, 128]).max() <= 1
    # the opaque card in front of the layer (seen from -y): blue, the layer behind it unseen
    assert np.abs(rgba[back_seen] - [0, 0, 255, 255]).max() <= 1
    assert (solid.channels["rgb"][over_nothing][:, 3] == 255).all()     # without BLEND: opaque red


def test_geometric_channels_keep_their_pixels_with_antialiasing(modelnet10):
    """depth, metric depth, normals and mask: one sample at the pixel centre whatever antialias says."""
    rig = Rig(image_size=160)
    for path in sample_files(every=17)[:3]:
        v, f = load_mesh(path)
        v, _ = normalize(v, f)
        depth, ids = make_renderer("raster", rig).render_ids(v, f)
        chans = ("depth", "metric_depth", "normals", "mask", "shaded", "rgb")
        on = render_channels(depth, ids, v, f, rig, chans, antialias=True)
        off = render_channels(depth, ids, v, f, rig, chans, antialias=False)
        for c in ("metric_depth", "normals", "mask"):
            assert np.array_equal(on[c], off[c]), c
        alone = {c: render_channels(depth, ids, v, f, rig, ("depth", c))[c] for c in ("rgb", "shaded")}
        assert all(np.array_equal(alone[c], on[c]) for c in alone)     # one pass for both = each alone
        assert (on["rgb"][..., 3] != off["rgb"][..., 3]).any()       # the silhouettes are antialiased
        # where a pixel and its 8 neighbours see one triangle (no edge crosses it): the same centre sample
        one = np.stack([(ndimage.maximum_filter(m, 3) == m) & (ndimage.minimum_filter(m, 3) == m) & (m >= 0)
                        for m in ids])
        assert one.sum() > 200
        assert np.abs(on["shaded"][one].astype(int) - off["shaded"][one]).max() <= 1


def test_gltf_stands_upright_and_a_map_kd_without_kd_is_the_texture(tmp_path):
    import trimesh

    box = trimesh.creation.box((1.0, 3.0, 1.0))      # tall along +Y: glTF's up, standing on y = 0
    box.apply_translation((0.0, 1.5, 0.0))
    path = tmp_path / "tall.glb"
    box.export(path)
    v, f = load_mesh(path)
    extent = v.max(0) - v.min(0)
    assert extent[2] == pytest.approx(3.0) and extent[1] == pytest.approx(1.0)   # now tall along +Z
    assert v[:, 2].min() == pytest.approx(0.0, abs=1e-9)          # standing on z = 0, not hanging below
    tex = np.random.default_rng(1).integers(0, 256, (8, 8, 3)).astype(np.uint8)
    from PIL import Image
    Image.fromarray(tex).save(tmp_path / "t.png")
    (tmp_path / "m.mtl").write_text("newmtl m\nmap_Kd t.png\n")
    (tmp_path / "q.obj").write_text("mtllib m.mtl\nv 0 0 0\nv 1 0 0\nv 1 1 0\nvt 0 0\nvt 1 0\nvt 1 1\nusemtl m\n"
                                    "f 1/1 2/2 3/3\n")
    _, _, look = load_mesh(tmp_path / "q.obj", appearance=True)
    assert np.allclose(look.colors[0], 1.0)          # not trimesh's default diffuse 0.4


def test_the_up_axis_of_a_dataset_and_of_a_listing_row(tmp_path):
    """dataset.up (and a listing row's up) turns a +Y-up mesh to +Z up; the content key follows."""
    import trimesh

    from pipeline.data.dataset import content_key, read_manifest_mesh, scan
    from pipeline.data.listing import read_listing

    root = tmp_path / "root"
    (root / "a").mkdir(parents=True)
    # tall along y, standing on y = 0, and reaching forward (+z) more than back: turned
    # +Y up -> +Z up as Blender does, (x, y, z) -> (x, -z, y), it stands on z = 0 and reaches to -y
    tall = trimesh.creation.box((1.0, 3.0, 1.0))
    tall.apply_translation((0.0, 1.5, 0.0))
    tall = trimesh.util.concatenate([tall, trimesh.creation.box((0.2, 0.2, 1.0)).apply_translation((0.0, 0.1, 1.0))])
    for name in ("tall_y.obj", "tall_z.obj"):
        tall.export(root / "a" / name)
    (root / "list.csv").write_text("path,class,split,up\na/tall_y.obj,a,train,y\na/tall_z.obj,a,train,\n")
    classes, entries = scan(root, "train", listed=read_listing(root, root / "list.csv"))
    by = {e.path: e for e in entries}
    assert by["a/tall_y.obj"].up == "y" and by["a/tall_z.obj"].up is None
    _, v, _ = read_manifest_mesh(root, "a/tall_y.obj", by["a/tall_y.obj"].sha256, up=by["a/tall_y.obj"].up)
    lo, hi = v.min(0), v.max(0)
    assert lo[2] == pytest.approx(0.0) and hi[2] == pytest.approx(3.0)       # stands on z = 0
    assert lo[1] == pytest.approx(-1.5) and hi[1] == pytest.approx(0.5)      # the forward part at -y
    _, v, _ = read_manifest_mesh(root, "a/tall_z.obj", by["a/tall_z.obj"].sha256)
    assert (v.max(0) - v.min(0))[1] == pytest.approx(3.0)
    assert content_key(by["a/tall_y.obj"]) != by["a/tall_y.obj"].sha256
    (root / "list.csv").write_text("path,class,split\na/tall_y.obj,a,train\na/tall_z.obj,a,train\n")
    _, entries = scan(root, "train", listed=read_listing(root, root / "list.csv"), up="y")   # the dataset's
    assert all(e.up == "y" for e in entries)
    (root / "list.csv").write_text("path,class,split,up\na/tall_y.obj,a,train,x\n")
    with pytest.raises(Exception, match="unknown up axis 'x'"):
        read_listing(root, root / "list.csv")
