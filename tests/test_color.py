"""The rgb channel: known answers in closed form, the loaders' colours, and pyrender beside it.

Every mesh here is made by the test (procedural, a few triangles). The closed-form answers
intersect each pixel's ray with the cube's planes analytically and sample the texture with
numpy, so they share nothing with the raster's barycentrics, UV interpolation or sampling.
"""

from __future__ import annotations

import io
import re

import numpy as np
import pytest
from scipy import ndimage

from pipeline.core.errors import MeshError
from pipeline.geometry.color import (DEFAULT_COLOR, Appearance, linear_to_srgb8, render_rgb, rgb_agreement,
                                     srgb_to_linear)
from pipeline.geometry.meshio import load_mesh
from pipeline.geometry.render import make_renderer
from pipeline.geometry.rig import Rig

from .conftest import MN10

RIG = Rig(image_size=64)
TEXTURE = np.random.default_rng(7).integers(0, 256, (4, 6, 3)).astype(np.uint8)   # no symmetry to hide a flip

# each face of the unit cube: (axis, side, u axis, v axis); uv = (p[u] + 0.5, p[v] + 0.5) on it
FACES = [(0, 1, 1, 2), (0, -1, 2, 1), (1, 1, 2, 0), (1, -1, 0, 2), (2, 1, 0, 1), (2, -1, 1, 0)]
# the cube is turned (17 degrees about (1, 2, 3)) so that no camera of the rig sees a face head on,
# with pixel centres exactly on the diagonal edges of its triangles
_AXIS = np.array([1.0, 2.0, 3.0]) / np.sqrt(14.0)
_K = np.array([[0, -_AXIS[2], _AXIS[1]], [_AXIS[2], 0, -_AXIS[0]], [-_AXIS[1], _AXIS[0], 0]])
TURN = np.eye(3) + np.sin(np.radians(17)) * _K + (1 - np.cos(np.radians(17))) * _K @ _K


def checker_cube():
    """``(vertices (24, 3), faces (12, 3), uvs (24, 2))``: the unit cube, four corners per face,
    each face's UVs by :data:`FACES`."""
    verts, faces, uvs = [], [], []
    for axis, side, u, v in FACES:
        base = len(verts)
        for a, b in ((0, 0), (1, 0), (1, 1), (0, 1)):
            p = np.zeros(3)
            p[axis], p[u], p[v] = 0.5 * side, a - 0.5, b - 0.5
            verts.append(p)
            uvs.append((a, b))
        faces += [(base, base + 1, base + 2), (base, base + 2, base + 3)]
    return np.array(verts) @ TURN.T, np.array(faces), np.array(uvs, np.float32)


def textured(uvs, faces, texture=TEXTURE, factor=(1.0, 1.0, 1.0), uv_index=None):
    return Appearance(colors=np.array([factor], np.float32), color_index=np.zeros_like(faces, np.int32),
                      uvs=uvs, uv_index=(faces if uv_index is None else uv_index).astype(np.int32), face_texture=np.zeros(len(faces), np.int32),
                      textures=(texture,), wraps=((0, 0),))


def bilinear_linear(texture: np.ndarray, u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Numpy's bilinear sample of an sRGB texture in linear light, repeat wrap: (N, 3) linear."""
    lin = srgb_to_linear(texture / 255.0)
    h, w = texture.shape[:2]
    x, y = u * w - 0.5, (1 - v) * h - 0.5
    x0, y0 = np.floor(x).astype(int), np.floor(y).astype(int)
    ax, ay = (x - x0)[:, None], (y - y0)[:, None]
    at = lambda yy, xx: lin[yy % h, xx % w]  # noqa: E731
    return (1 - ay) * ((1 - ax) * at(y0, x0) + ax * at(y0, x0 + 1)) + ay * ((1 - ax) * at(y0 + 1, x0) + ax * at(y0 + 1, x0 + 1))


def cube_by_rays(rig: Rig):
    """Per view and pixel, by ray-plane intersection in closed form: whether the pixel's ray
    meets the cube, the (u, v) of the face it meets first and that face's index in
    :data:`FACES` (-1: none). (views, H, W) bool, (views, H, W, 2), (views, H, W) int."""
    origins, dirs = rig.camera_rays()
    n = rig.image_size
    uv = np.zeros((rig.n_views, n * n, 2))
    face = np.full((rig.n_views, n * n), -1)
    for k, pose in enumerate(rig.poses()):
        o = (origins.reshape(-1, 3) @ pose[:3, :3].T + pose[:3, 3]) @ TURN   # in the cube's own frame
        d = dirs.reshape(-1, 3) @ pose[:3, :3].T @ TURN
        best = np.full(len(o), np.inf)
        for i, (axis, side, u, v) in enumerate(FACES):
            with np.errstate(divide="ignore", invalid="ignore"):
                t = (0.5 * side - o[:, axis]) / d[:, axis]
            p = o + t[:, None] * d
            inside = (t > 0) & (np.abs(p[:, u]) <= 0.5) & (np.abs(p[:, v]) <= 0.5) & (t < best)
            best[inside] = t[inside]
            uv[k, inside] = np.stack([p[inside, u] + 0.5, p[inside, v] + 0.5], axis=1)
            face[k, inside] = i
    return (face >= 0).reshape(-1, n, n), uv.reshape(-1, n, n, 2), face.reshape(-1, n, n)


def interior(face: np.ndarray) -> np.ndarray:
    """The pixels of a (views, H, W) map of the cube's faces (-1: none) whose 3 x 3
    neighbourhood is one face: at least a pixel from the silhouette and from the cube's edges."""
    same = np.stack([(ndimage.maximum_filter(m, 3) == m) & (ndimage.minimum_filter(m, 3) == m) for m in face])
    return same & (face >= 0)


def rgb_of(v, f, look, rig=RIG, shading="none", antialias=False):
    """The point-sampled rgb (``antialias`` False: the closed forms sample the pixel centre)."""
    depth, ids = make_renderer("raster", rig).render_ids(v, f)
    return render_rgb(depth, ids, v, f, look, rig, shading, antialias=antialias), depth


def test_a_uv_checker_cube_shows_the_closed_form_colours():
    v, f, uvs = checker_cube()
    rgb, depth = rgb_of(v, f, textured(uvs, f))
    hit, uv, face = cube_by_rays(RIG)
    assert np.array_equal(rgb[..., 3] > 0, depth > 0) and np.array_equal(hit, depth > 0)
    inner = interior(face)
    want = linear_to_srgb8(bilinear_linear(TEXTURE, uv[inner][:, 0], uv[inner][:, 1]))
    err = np.abs(rgb[inner][:, :3].astype(int) - want.astype(int))
    assert err.max() <= 1 and err.mean() < 0.05, (err.max(), err.mean())


@pytest.mark.parametrize("wrong", ["flipped v", "swapped u and v", "one triangle's uvs turned"])
def test_the_closed_form_catches_wrong_texture_coordinates(wrong):
    v, f, uvs = checker_cube()
    uv_index = f.copy()
    if wrong == "flipped v":
        uvs = uvs * [1, -1] + [0, 1]
    elif wrong == "swapped u and v":
        uvs = uvs[:, ::-1].copy()
    else:
        uv_index[4] = f[4][[1, 2, 0]]   # triangle 4's corners take each other's uvs
    rgb, _ = rgb_of(v, f, textured(uvs.astype(np.float32), f, uv_index=uv_index))
    hit, uv, face = cube_by_rays(RIG)
    inner = interior(face)
    want = linear_to_srgb8(bilinear_linear(TEXTURE, uv[inner][:, 0], uv[inner][:, 1]))
    assert np.abs(rgb[inner][:, :3].astype(int) - want.astype(int)).max() > 30


def test_textures_are_decoded_from_srgb_and_factors_apply_in_linear_light():
    v, f, uvs = checker_cube()
    grey = np.full((2, 2, 3), 128, np.uint8)
    rgb, depth = rgb_of(v, f, textured(uvs, f, grey, factor=(0.5, 0.5, 0.5)))
    # 0.5 × decode(128/255) = 0.5 × 0.21586 = 0.10793 linear -> sRGB 0.3623 -> 92 (multiplying the
    # stored 128 by 0.5 would give 64)
    assert set(np.unique(rgb[depth > 0][:, :3])) == {92}
    # a blend of black and white texels half way is linear 0.5 -> sRGB 188, not 128
    half = Appearance(colors=np.ones((1, 3), np.float32), color_index=np.zeros_like(f, np.int32),
                      uvs=np.full((24, 2), [0.5, 0.5], np.float32), uv_index=f.astype(np.int32),
                      face_texture=np.zeros(len(f), np.int32),
                      textures=(np.array([[[0, 0, 0], [255, 255, 255]]], np.uint8),), wraps=((1, 1),))
    rgb, depth = rgb_of(v, f, half)
    assert set(np.unique(rgb[depth > 0][:, :3])) == {188}


def test_wrap_modes_repeat_clamp_and_mirror():
    v, f, uvs = checker_cube()
    strip = np.array([[[0, 0, 0], [255, 255, 255]]], np.uint8)    # 1 x 2 texels
    got = {}
    for mode in (0, 1, 2):
        look = textured(uvs * 0 + np.float32([1.75, 0.5]), f, strip)   # u = 1.75: 3.0 texels in
        look.wraps = ((mode, 1),)
        rgb, depth = rgb_of(v, f, look)
        got[mode] = set(np.unique(rgb[depth > 0][:, 0]))
    # x = 1.75 * 2 - 0.5 = 3.0 texels: repeat -> texel 1 (white); clamp -> the last (white); mirror -> texel 0 (black)
    assert got == {0: {255}, 1: {255}, 2: {0}}


def test_vertex_colours_from_a_ply_interpolate_in_linear_light(tmp_path):
    import trimesh

    v, f, _ = checker_cube()
    colours = np.random.default_rng(3).integers(0, 256, (len(v), 3)).astype(np.uint8)
    path = tmp_path / "cube.ply"
    trimesh.Trimesh(v, f, vertex_colors=np.hstack([colours, np.full((len(v), 1), 255, np.uint8)]),
                    process=False).export(path)
    lv, lf, look = load_mesh(path, appearance=True)
    assert look.colored and np.allclose(lv, v)
    rgb, depth = rgb_of(lv, lf, look)
    # closed form: on face k the quad's two triangles; barycentrics of the ray's hit by its uv
    hit, uv, face = cube_by_rays(RIG)
    inner = interior(face)
    lin = srgb_to_linear(colours / 255.0)
    faces_hit = face[inner]
    a, b = uv[inner][:, 0], uv[inner][:, 1]
    base = 4 * faces_hit
    # corners 0 (0,0), 1 (1,0), 2 (1,1), 3 (0,1); triangle (0,1,2) where a >= b, else (0,2,3)
    low = a >= b
    w = np.where(low[:, None], np.stack([1 - a, a - b, b], 1), np.stack([1 - b, a, b - a], 1))
    c2 = np.where(low, base + 1, base + 2)
    c3 = np.where(low, base + 2, base + 3)
    want = linear_to_srgb8(w[:, :1] * lin[base] + w[:, 1:2] * lin[c2] + w[:, 2:] * lin[c3])
    err = np.abs(rgb[inner][:, :3].astype(int) - want.astype(int))
    assert err.max() <= 1, err.max()


def write_obj_cube(folder, texture=TEXTURE, texture_name="checker.png", stem="cube"):
    """The checker cube as ``stem``.obj + MTL + PNG in ``folder`` (v = 0 at the image's bottom, as OBJ has it)."""
    from PIL import Image

    v, f, uvs = checker_cube()
    lines = ["mtllib cube.mtl", "usemtl checker"]
    lines += [f"v {x:.6f} {y:.6f} {z:.6f}" for x, y, z in v]
    lines += [f"vt {a:.6f} {b:.6f}" for a, b in uvs]
    lines += [f"f {a + 1}/{a + 1} {b + 1}/{b + 1} {c + 1}/{c + 1}" for a, b, c in f]
    (folder / f"{stem}.obj").write_text("\n".join(lines) + "\n")
    (folder / "cube.mtl").write_text(f"newmtl checker\nKd 1 1 1\nmap_Kd {texture_name}\n")
    if texture is not None:
        Image.fromarray(texture).save(folder / "checker.png")
    return folder / f"{stem}.obj"


def test_an_obj_with_its_mtl_and_texture_gives_the_closed_form(tmp_path):
    lv, lf, look = load_mesh(write_obj_cube(tmp_path), appearance=True)
    assert len(look.textures) == 1 and np.array_equal(look.textures[0][..., :3], TEXTURE)
    rgb, depth = rgb_of(lv, lf, look)
    hit, uv, face = cube_by_rays(RIG)
    inner = interior(face)
    want = linear_to_srgb8(bilinear_linear(TEXTURE, uv[inner][:, 0], uv[inner][:, 1]))
    assert np.abs(rgb[inner][:, :3].astype(int) - want.astype(int)).max() <= 1


def test_a_missing_or_broken_texture_names_the_mesh_and_the_file(tmp_path):
    path = write_obj_cube(tmp_path, texture=None, texture_name="gone.png")
    with pytest.raises(MeshError, match=r"cube\.obj.*texture gone\.png: not found"):
        load_mesh(path, appearance=True, strict=True)
    look = load_mesh(path, appearance=True)[2]         # not strict: the default material, the file named
    assert not look.colored and look.fallbacks == ("texture gone.png: not found beside the mesh",)
    assert load_mesh(path)[1].shape == (12, 3)        # the geometry alone needs no texture
    (tmp_path / "gone.png").write_bytes(b"\x89PNG\r\n\x1a\n not really")
    with pytest.raises(MeshError, match=r"texture gone\.png: cannot decode"):
        load_mesh(path, appearance=True, strict=True)


def glb_two_boxes(tmp_path, offset=(3.0, 0.0, 0.0)):
    """A GLB scene of two boxes with their own PBR base colours, the second placed by a node
    translation ``offset``; returns the path and the colours (linear)."""
    import trimesh
    from trimesh.visual.material import PBRMaterial
    from trimesh.visual.texture import TextureVisuals

    colours = [(0.8, 0.1, 0.1), (0.1, 0.2, 0.9)]
    scene = trimesh.Scene()
    for k, c in enumerate(colours):
        box = trimesh.creation.box(extents=(1, 1, 1))
        box.visual = TextureVisuals(material=PBRMaterial(baseColorFactor=[*c, 1.0]))
        scene.add_geometry(box, node_name=f"box{k}", geom_name=f"box{k}",
                           transform=trimesh.transformations.translation_matrix(offset if k else (0, 0, 0)))
    path = tmp_path / "two.glb"
    path.write_bytes(scene.export(file_type="glb"))
    return path, colours


def test_a_multi_material_glb_scene_keeps_each_part_its_colour_and_place(tmp_path):
    path, colours = glb_two_boxes(tmp_path)
    v, f, look = load_mesh(path, appearance=True)
    assert v.shape == (16, 3) and f.shape == (24, 3)
    # each part's colour (the glTF factors are stored as 8 bits) and place: the second box moved by its node
    face_colour = look.colors[look.color_index[:, 0]]
    for c, centre in zip(colours, ((0, 0, 0), (3, 0, 0))):
        part = np.all(np.abs(face_colour - c) <= 1 / 255, axis=1)
        assert part.sum() == 12 and np.allclose(v[np.unique(f[part])].mean(0), centre)
    from pipeline.geometry.normalize import normalize

    vn, _ = normalize(v, f)
    rgb, depth = rgb_of(vn, f, look)
    seen = {tuple(c) for c in rgb[depth > 0][:, :3]}
    assert seen == {tuple(linear_to_srgb8(np.round(np.array(c) * 255) / 255)) for c in colours}
    # the two boxes lie apart along x: in the view from +Y's side (ring 2, azimuth 3) one left of the other
    view = 2 * 12 + 3
    cols = [np.nonzero((rgb[view, ..., :3] == linear_to_srgb8(np.round(np.array(c) * 255) / 255)).all(-1))[1]
            for c in colours]
    assert cols[0].max() < cols[1].min() or cols[1].max() < cols[0].min()


def test_a_mesh_without_colour_is_the_default_grey_under_the_headlight():
    from pipeline.geometry.channels import render_channels
    from pipeline.geometry.normalize import normalize

    chair = MN10 / "chair" / "test" / "chair_0890.off"
    if not chair.is_file():
        pytest.skip(f"needs the ModelNet sample ({MN10})")
    v, f, look = load_mesh(chair, appearance=True)
    assert not look.colored
    vn, _ = normalize(v, f)
    depth, ids = make_renderer("raster", RIG).render_ids(vn, f)
    ch = render_channels(depth, ids, vn, f, RIG, ("depth", "shaded", "rgb"), appearance=look, rgb_shading="none",
                         antialias=False)
    on = depth > 0
    # shaded = round(255 s); rgb = srgb(DEFAULT_COLOR * s): the same s up to the shade's rounding
    s = ch["shaded"][on] / 255.0
    want = linear_to_srgb8(DEFAULT_COLOR[0] * s)
    assert np.abs(ch["rgb"][on][:, 0].astype(int) - want.astype(int)).max() <= 2
    assert (ch["rgb"][on][:, :3].std(axis=1) == 0).all()          # grey
    assert np.array_equal(ch["rgb"][..., 3] > 0, on)


def test_headlight_shading_darkens_a_coloured_mesh_by_the_shaded_term():
    v, f, uvs = checker_cube()
    flat = Appearance(colors=np.array([[0.5, 0.5, 0.5]], np.float32), color_index=np.zeros_like(f, np.int32))
    unlit, depth = rgb_of(v, f, flat, shading="none")
    lit, _ = rgb_of(v, f, flat, shading="headlight")
    on = depth > 0
    assert set(np.unique(unlit[on][:, 0])) == {linear_to_srgb8(0.5)}
    assert (lit[on][:, 0] <= unlit[on][:, 0]).all() and lit[on][:, 0].min() < unlit[on][:, 0].min() - 20


def test_off_vertex_and_face_colours_are_read(tmp_path):
    path = tmp_path / "c.off"
    path.write_text("COFF\n4 2 0\n0 0 0 255 0 0 255\n1 0 0 0 255 0 255\n1 1 0 0 0 255 255\n0 1 1 10 20 30 255\n"
                    "3 0 1 2\n3 0 2 3\n")
    _, _, look = load_mesh(path, appearance=True)
    assert np.allclose(look.colors, srgb_to_linear(np.array([[255, 0, 0], [0, 255, 0], [0, 0, 255], [10, 20, 30]]) / 255))
    path.write_text("OFF\n4 1 0\n0 0 0\n1 0 0\n1 1 0\n0 1 1\n4 0 1 2 3 0.0 0.5 1.0\n")
    _, f, look = load_mesh(path, appearance=True)
    assert len(f) == 2 and np.array_equal(look.color_index, [[0, 0, 0], [1, 1, 1]])
    assert np.allclose(look.colors, srgb_to_linear(np.array([[0, 128, 255]] * 2) / 255))


@pytest.fixture(scope="module")
def smooth_sphere():
    """A UV sphere with a smooth (magnified) texture and a sharp-edged one: pyrender's check."""
    import trimesh

    m = trimesh.creation.uv_sphere(radius=0.45, count=[48, 48])
    v = np.asarray(m.vertices)
    uv = np.stack([np.arctan2(v[:, 1], v[:, 0]) / (2 * np.pi) + 0.5, np.arccos(np.clip(v[:, 2] / 0.45, -1, 1)) / np.pi],
                  1).astype(np.float32)
    yy, xx = np.mgrid[0:32, 0:64] + 0.5
    # smooth and periodic (the repeat wrap blends the last texel with the first)
    tex = np.stack([128 + 120 * np.sin(2 * np.pi * xx / 64), 128 + 120 * np.cos(2 * np.pi * yy / 32),
                    128 + 100 * np.sin(4 * np.pi * (xx / 64 + yy / 32))], -1).round().astype(np.uint8)
    return v, np.asarray(m.faces), uv, tex


def test_the_raster_agrees_with_pyrender_on_textured_meshes(smooth_sphere, pyrender_renderer, rig):
    """pyrender (OpenGL, its flat shader: no lighting) renders the same textured meshes with
    the same cameras: mean absolute error <= 2/255 and >= 99 % of pixels within 8/255, on the
    pixels one pixel inside both silhouettes; the masks agree wherever pyrender's 4x
    multisampling covers a pixel fully or not at all. The textures are smooth: pyrender
    filters the stored sRGB values, this project linear light (as glTF says), and the two
    differ where a sample blends texels of far-apart colours (the closed-form tests above
    check those blends)."""
    v, f, uv, tex = smooth_sphere
    cube_v, cube_f, cube_uv = checker_cube()
    for verts, faces, look in ((v, f, textured(uv, f, tex)), (cube_v, cube_f, textured(cube_uv, cube_f, tex))):
        depth, ids = make_renderer("raster", rig).render_ids(verts, faces)
        ours = render_rgb(depth, ids, verts, faces, look, rig, antialias=False)
        ref = pyrender_renderer.flat_colour(verts, faces, look)
        a = rgb_agreement(ours, ref)
        assert a["mae"] <= 2 and a["within8"] >= 0.99 and a["mask"] >= 0.999, a


def test_the_agreement_fails_on_a_texture_flipped_or_sampled_as_linear(smooth_sphere, pyrender_renderer, rig):
    v, f, uv, tex = smooth_sphere
    depth, ids = make_renderer("raster", rig).render_ids(v, f)
    ref = pyrender_renderer.flat_colour(v, f, textured(uv, f, tex))
    flipped = render_rgb(depth, ids, v, f, textured(uv * [1, -1] + [0, 1], f, tex), rig, antialias=False)
    assert rgb_agreement(flipped, ref)["within8"] < 0.9
    # a texture taken as linear (no sRGB decoding) then encoded: every texel brighter
    as_linear = render_rgb(depth, ids, v, f, textured(uv, f, linear_to_srgb8(tex / 255.0)), rig, antialias=False)
    assert rgb_agreement(as_linear, ref)["mae"] > 8


def test_png_rgba_round_trip():
    from PIL import Image

    from pipeline.geometry.depth import png_decode, png_stack

    img = np.random.default_rng(0).integers(0, 256, (3, 9, 7, 4)).astype(np.uint8)
    for fast in (False, True):
        pngs = png_stack(img, fast=fast)
        assert all(np.array_equal(png_decode(p), im) for p, im in zip(pngs, img))
        assert all(np.array_equal(np.asarray(Image.open(io.BytesIO(p))), im) for p, im in zip(pngs, img))


@pytest.fixture(scope="module")
def colour_build(tmp_path_factory):
    """A split of coloured meshes made here (the checker cube as OBJ + MTL + PNG, the two-box
    GLB scene, a vertex-coloured PLY), one OBJ whose texture is missing, and a ModelNet chair,
    on the MVCNN rig at 64 px with rgb, mask and metric depth."""
    import shutil

    import trimesh

    from pipeline.config import DataSpec
    from pipeline.data.build import render_split
    from pipeline.data.dataset import scan

    root = tmp_path_factory.mktemp("colour")
    for name in ("cube", "boxes", "broken", "chair"):
        (root / name / "test").mkdir(parents=True)
    write_obj_cube(root / "cube" / "test")
    glb_two_boxes(root / "boxes" / "test")
    v, f, _ = checker_cube()
    trimesh.Trimesh(v, f, vertex_colors=np.random.default_rng(1).integers(0, 256, (len(v), 4)).astype(np.uint8),
                    process=False).export(root / "boxes" / "test" / "painted.ply")
    write_obj_cube(root / "broken" / "test", texture=None, texture_name="gone.png", stem="broken_cube")
    chair = MN10 / "chair" / "test" / "chair_0890.off"
    if chair.is_file():
        shutil.copy(chair, root / "chair" / "test")
    classes, entries = scan(root, "test")
    spec = DataSpec(rig=Rig(rig="circle-12", image_size=64), shard_size=2, channels=("depth", "rgb", "mask",
                                                                                      "metric_depth", "shaded"))
    out = tmp_path_factory.mktemp("colour-shards") / "test"
    manifest = render_split(root, entries, classes, out, "test", spec, jobs=1, progress=False)
    return root, out, manifest, spec


def test_a_build_with_rgb_holds_each_objects_colours_and_flags_a_missing_texture(colour_build):
    from pipeline.data.process import process_mesh
    from pipeline.data.shards import SplitReader
    from pipeline.data.verify import verify_split

    root, out, manifest, spec = colour_build
    assert manifest["rejects"] == []          # the missing texture: its surfaces the default material, flagged
    flagged = {x["object_id"]: x["missing"] for x in manifest["missing_materials"]}
    assert list(flagged) == ["broken_cube"] and re.search(r"texture gone\.png: not found", flagged["broken_cube"][0])
    assert verify_split(out) == []
    reader = SplitReader(out)
    assert "rgb" in reader.channels and reader.manifest["params"]["rgb_shading"] == "none"
    rows = {}
    for view in reader.views():
        rows.setdefault(view["object_id"], []).append(view)
    ids = {o["object_id"]: o["source"] for o in reader.objects(columns=["object_id", "source"])}
    for oid, source in ids.items():
        v, f, look = load_mesh(root / source, appearance=True)
        want = process_mesh(v, f, make_renderer("raster", spec.rig), spec, appearance=look).channels["rgb"]
        got = np.stack([r["rgb"] for r in sorted(rows[oid], key=lambda r: r["view"])])
        assert np.array_equal(got, want), oid
        mask = np.stack([r["mask"] for r in sorted(rows[oid], key=lambda r: r["view"])]) > 0
        assert (got[..., 3][mask] > 0).mean() > 0.99      # coverage alpha: the object, antialiased at its edge
        assert not got[..., 3][~np.stack([ndimage.binary_dilation(m, np.ones((3, 3))) for m in mask])].any()


def test_verify_catches_an_rgb_alpha_that_is_not_the_object(colour_build):
    from pipeline.data.shards import SplitReader
    from pipeline.data.verify import _check_camera, rig_columns

    from pipeline.geometry.depth import png_bytes

    _, out, _, _ = colour_build
    reader = SplitReader(out)
    row = next(reader.views())
    row["pose"] = np.asarray(row["pose"]).reshape(16)
    cams = rig_columns(reader.rig)
    assert _check_camera(reader, row, row["depth"], cams) == []
    opaque = row["rgb"].copy()
    opaque[..., 3] = 255
    row["rgb"] = png_bytes(opaque)
    assert any("rgb alpha covers pixels beyond" in p for p in _check_camera(reader, row, row["depth"], cams))


def test_nerf_takes_rgb_when_the_build_has_it_and_mvcnn_on_request(colour_build, tmp_path):
    from PIL import Image

    from pipeline.data.layouts import ExportRequest, export_layout
    from pipeline.data.shards import SplitReader

    _, out, _, _ = colour_build
    reader = SplitReader(out)
    export_layout(out, tmp_path / "nerf", ExportRequest("nerf"), jobs=1, progress=False)
    export_layout(out, tmp_path / "mvcnn", ExportRequest("mvcnn", channel="rgb"), jobs=1, progress=False)
    for view in reader.views():
        if view["object_id"] != "cube":
            continue
        k = int(view["view"])
        frame = np.asarray(Image.open(tmp_path / "nerf" / "test" / "cube" / "images" / f"{k:04d}.png"))
        assert frame.shape == (64, 64, 4) and np.array_equal(frame, view["rgb"])     # colour, alpha = coverage
        assert (frame[..., 3] > 0)[view["mask"] > 0].mean() > 0.99 and ((frame[..., 3] > 0) & (frame[..., 3] < 255)).any()
        mv = np.asarray(Image.open(tmp_path / "mvcnn" / "cube" / "test" / f"cube_rgb_v{k + 1:03d}.png"))
        assert np.array_equal(mv, view["rgb"])
    grey = type("R", (), {"channels": ("depth", "shaded", "mask")})()
    assert ExportRequest("nerf").for_build(grey).channel == "shaded"       # a grey build exports as before
    assert ExportRequest("nerf").for_build(reader).channel == "rgb"
    assert ExportRequest("mvcnn").for_build(reader).channel == "shaded"


def test_show_and_the_pytorch_stacks_read_rgb(colour_build, tmp_path):
    from typer.testing import CliRunner

    from pipeline.cli import app
    from pipeline.learn.torchdata import ObjectViews

    _, out, _, _ = colour_build
    png = tmp_path / "cube.png"
    r = CliRunner().invoke(app, ["show", "cube", "--data", str(out.parent), "--channel", "rgb", "-o", str(png)])
    assert r.exit_code == 0, r.output
    from PIL import Image

    sheet = np.asarray(Image.open(png).convert("RGB")).astype(int)
    assert (sheet.max(-1) - sheet.min(-1) > 60).mean() > 0.01      # colours, not greys
    stacks = [np.asarray(views) for views, _ in ObjectViews(out, channel="rgb")]
    assert all(s.shape == (12, 64, 64, 4) for s in stacks)

def test_datasets_webdataset_and_the_card_carry_rgb(colour_build, tmp_path, monkeypatch):
    import tarfile

    from PIL import Image

    from pipeline.data.card import write_root_card
    from pipeline.data.export import export_wds
    from pipeline.data.shards import SplitReader

    _, out, _, _ = colour_build
    reader = SplitReader(out)
    mine = {(v["object_id"], int(v["view"])): v["rgb"] for v in reader.views()}
    card = write_root_card(out.parent).read_text()
    assert "`rgb`: PNG, 8-bit sRGB with alpha" in card and "unlit (the albedo)" in card
    monkeypatch.setenv("HF_DATASETS_OFFLINE", "1")
    monkeypatch.setenv("HF_HUB_OFFLINE", "1")
    datasets = pytest.importorskip("datasets")
    views = datasets.load_dataset(str(out.parent), "views", split="test", cache_dir=str(tmp_path / "hf"))
    assert isinstance(views.features["rgb"], datasets.Image)
    for i in (0, len(views) - 1):
        row = views[i]
        img = np.asarray(row["rgb"])
        assert img.shape == (64, 64, 4) and np.array_equal(img, mine[(row["object_id"], row["view"])])
    m = export_wds(out, tmp_path / "wds", compress=False, progress=False)
    with tarfile.open(tmp_path / "wds" / m["shards"][0]["name"]) as tar:
        members = {t.name: t for t in tar.getmembers()}
        name = next(n for n in members if n.endswith(".00.rgb.png"))
        key = name[: -len(".00.rgb.png")]
        img = np.asarray(Image.open(tar.extractfile(members[name])))
    oid = next(o for o, v in mine if o.replace("/", "__") == key or o == key)
    assert np.array_equal(img, mine[(oid, 0)])


def test_a_texture_changed_in_place_renders_that_object_again_and_no_other(tmp_path):
    """The MTL and the texture enter the object's content key: a rebuild with the object cache
    renders exactly the object whose texture changed, and its rgb shows the new texture."""
    from PIL import Image

    from pipeline.config import DataSpec
    from pipeline.data.build import render_split
    from pipeline.data.dataset import content_key, scan
    from pipeline.data.shards import SplitReader

    root = tmp_path / "root"
    for k in range(3):
        folder = root / f"cube{k}" / "test"
        folder.mkdir(parents=True)
        write_obj_cube(folder, texture=np.roll(TEXTURE, k, axis=1), stem=f"cube{k}")
    spec = DataSpec(rig=Rig(rig="circle-12", image_size=32), shard_size=1, channels=("depth", "rgb"), points=0)
    cache, out, logs = tmp_path / "cache", tmp_path / "out" / "test", []

    def build():
        logs.clear()
        classes, entries = scan(root, "test")
        render_split(root, entries, classes, out, "test", spec, jobs=1, progress=False, object_cache=cache,
                     log=logs.append)
        return {e.object_id: e for e in entries}, {o["object_id"]: o for o in SplitReader(out).views()
                                                   if o["view"] == 0}

    before, views0 = build()
    assert all(sorted(p.rsplit("/", 1)[-1] for p, _ in e.files) == ["checker.png", "cube.mtl"] for e in before.values())
    Image.fromarray(255 - TEXTURE).save(root / "cube1" / "test" / "checker.png")     # changed in place
    after, views1 = build()
    assert [k for k in before if content_key(before[k]) != content_key(after[k])] == ["cube1"]
    assert all(before[k].sha256 == after[k].sha256 for k in before)                  # the meshes did not change
    assert any(line.startswith("render test: 1 objects rendered") for line in logs), logs   # the others kept
    assert not np.array_equal(views0["cube1"]["rgb"], views1["cube1"]["rgb"])
    assert np.array_equal(views0["cube0"]["rgb"], views1["cube0"]["rgb"])
