"""The rgb channel under a light rig (pipeline/geometry/lights.py, brdf.py): the glTF
metallic-roughness BRDF, area-averaged, against the suite's own supersampled ray cast with its
own evaluation of the BRDF (tests/raycast_reference.py); the rig's checks; what it leaves alone."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from pipeline.config import DataSpec, RenderConfig
from pipeline.geometry.channels import render_channels
from pipeline.geometry.color import Appearance, render_rgb
from pipeline.geometry.lights import FOUR_SUNS, Light, check_shading, lights_array
from pipeline.geometry.meshio import load_mesh
from pipeline.geometry.normalize import normalize
from pipeline.geometry.render import make_renderer
from pipeline.geometry.rig import Rig

from .conftest import ROOT, sample_files
from .test_collections import edited_glb
from .raycast_reference import agreement, gltf_brdf, lit_assets as _lit_assets, reference_rgba


def lit_assets() -> dict:
    return _lit_assets(sample_files(every=13)[1])

RIG = Rig(image_size=128)
VIEWS = [0, 14, 26, 40]
DUCK = ROOT.parent / "shared" / "corpus" / "trimesh-models" / "Duck.glb"


@pytest.mark.parametrize("name", ["smooth metallic sphere", "sharp metallic sphere", "textured dielectric sphere", "emissive rough sphere",
                                  "faceted ModelNet mesh", "normal-mapped card",
                                  "normal-mapped card, the file's tangents", "metal-roughness textured sphere"])
def test_four_suns_is_the_area_average_of_the_reference(name):
    v, f, look = lit_assets()[name]
    ref, cover = reference_rgba(v, f, look, RIG, VIEWS, rays=16, lights=FOUR_SUNS)
    depth, ids = make_renderer("raster", RIG).render_ids(v, f, views=VIEWS)
    ours = render_rgb(depth, ids, v, f, look, RIG, "four-suns", views=VIEWS)
    g = agreement(ours, ref, cover)
    assert g["mae"] <= 2.0 and g["within8"] >= 0.95 and g["alpha_err"] <= 0.06, g
    unlit = agreement(render_rgb(depth, ids, v, f, look, RIG, "none", views=VIEWS), ref, cover)
    assert unlit["mae"] > 10, unlit                 # the check can fail: the albedo does not pass it
    assert np.array_equal(ours[..., 3], render_rgb(depth, ids, v, f, look, RIG, "none", views=VIEWS)[..., 3])


def test_a_highlight_narrower_than_a_pixel_is_averaged_not_point_sampled():
    """Roughness 0.05 (alpha 0.0025 rad) on a sphere whose normal turns by 0.02 rad a pixel: one
    sample at each centre missed the reference's highlight pixels by up to 151/255; averaged
    over the pixel, the worst interior pixel is within 48."""
    from scipy import ndimage

    v, f, look = lit_assets()["sharp metallic sphere"]
    ref, cover = reference_rgba(v, f, look, RIG, VIEWS, rays=16, lights=FOUR_SUNS)
    depth, ids = make_renderer("raster", RIG).render_ids(v, f, views=VIEWS)
    ours = render_rgb(depth, ids, v, f, look, RIG, "four-suns", views=VIEWS)
    inner = np.stack([ndimage.binary_erosion(m, structure=np.ones((3, 3)), border_value=0) for m in cover >= 1])
    worst = np.abs(ours[..., :3].astype(int) - ref[..., :3]).max(-1)[inner]
    assert worst.max() <= 48 and (worst > 24).sum() <= 4, np.sort(worst)[-8:]
    g = agreement(ours, ref, cover)
    assert g["mae"] <= 0.5 and g["within8"] >= 0.99, g


@pytest.mark.skipif(not DUCK.exists(), reason="needs the shared corpus")
def test_a_real_gltf_under_four_suns_is_the_reference():
    """The Khronos Duck: its file's NORMAL, baseColorTexture, metallic 0 and roughness 1 (the spec's default)."""
    v, f, look = load_mesh(DUCK, appearance=True)
    assert len(look.normal_index) == len(f) and np.allclose(look.roughness, 1.0) and np.allclose(look.metallic, 0.0)
    v = normalize(v, f)[0]
    ref, cover = reference_rgba(v, f, look, RIG, VIEWS, rays=16, lights=FOUR_SUNS)
    depth, ids = make_renderer("raster", RIG).render_ids(v, f, views=VIEWS)
    g = agreement(render_rgb(depth, ids, v, f, look, RIG, "four-suns", views=VIEWS), ref, cover)
    assert g["mae"] <= 2.0 and g["within8"] >= 0.95 and g["alpha_err"] <= 0.06, g


def test_the_brdf_of_a_white_surface_facing_the_key_and_rim():
    """A Lambertian-like white dielectric facing the key (and rim) direction, seen along it: the
    suns give linear 0.8 of diffuse light (pi x 0.4 x 2 / pi), less what the Fresnel term takes
    to the specular lobe; the kernel's value is the reference's own evaluation."""
    key = np.asarray(FOUR_SUNS[0].direction)
    assert math.isclose(sum(l.irradiance for l in FOUR_SUNS if l.direction == FOUR_SUNS[0].direction) / math.pi, 0.8)
    card_v = np.array([[-0.5, -0.5, 0], [0.5, -0.5, 0], [0.5, 0.5, 0], [-0.5, 0.5, 0]]) * 0.8
    z = np.array([0, 0, 1.0])
    axis = np.cross(z, key)
    angle = math.acos(key @ z)
    k = axis / np.linalg.norm(axis)
    kx = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    turn = np.eye(3) + math.sin(angle) * kx + (1 - math.cos(angle)) * kx @ kx
    v, f = card_v @ turn.T, np.array([[0, 1, 2], [0, 2, 3]])
    look = Appearance(colors=np.ones((1, 3), np.float32), metallic=np.zeros(2, np.float32),
                      roughness=np.ones(2, np.float32))
    rig = Rig(image_size=64)
    view = int(np.argmax(rig.poses()[:, :3, 2] @ key))       # the camera most nearly along the key
    depth, ids = make_renderer("raster", rig).render_ids(v, f, views=[view])
    rgb = render_rgb(depth, ids, v, f, look, rig, "four-suns", views=[view])
    centre = rgb[0, 32, 32, :3]
    eye = rig.poses()[view][:3, 3]
    vdir = (eye / np.linalg.norm(eye))[None]
    n = (turn @ z)[None]
    want = sum(gltf_brdf(np.ones((1, 3)), np.zeros(1), np.ones(1), n, np.asarray(l.direction)[None], vdir)
               * l.irradiance for l in FOUR_SUNS)[0]
    assert 0.7 < want[0] < 0.85
    enc = np.where(want <= 0.0031308, 12.92 * want, 1.055 * want ** (1 / 2.4) - 0.055) * 255
    assert np.abs(centre - np.floor(enc + 0.5)).max() <= 1, (centre, enc)


def test_the_geometric_channels_and_shaded_keep_their_pixels_under_every_light():
    v, f, look = lit_assets()["textured dielectric sphere"]
    depth, ids = make_renderer("raster", RIG).render_ids(v, f, views=VIEWS)
    chans = ("depth", "metric_depth", "normals", "mask", "shaded", "rgb")
    own = [Light((0.0, 1.0, 0.0), 2.0, (1.0, 0.5, 0.25))]
    out = {s: render_channels(depth, ids, v, f, RIG, chans, views=VIEWS, appearance=look,
                              rgb_shading=check_shading(s)) for s in ("none", "headlight", "four-suns")}
    out["own"] = render_channels(depth, ids, v, f, RIG, chans, views=VIEWS, appearance=look,
                                 rgb_shading=check_shading(own))
    for s in out:
        for c in ("metric_depth", "normals", "mask", "shaded"):
            assert np.array_equal(out[s][c], out["none"][c]), (s, c)
        assert np.array_equal(out[s]["rgb"][..., 3], out["none"]["rgb"][..., 3]), s
    assert (out["own"]["rgb"] != out["four-suns"]["rgb"]).any()
    # a light of one's own, coloured: the reference agrees too
    ref, cover = reference_rgba(v, f, look, RIG, VIEWS, rays=16, lights=check_shading(own))
    g = agreement(out["own"]["rgb"], ref, cover)
    assert g["mae"] <= 2.0 and g["within8"] >= 0.95, g


@pytest.mark.parametrize("rig, says", [
    ("sunset", "unknown light 'sunset'"),
    ([{"direction": [0, 0, 0], "irradiance": 1.0}], "render.rgb_shading[0].direction: a zero vector"),
    ([{"direction": [0, 0, 1], "irradiance": 1.0}, {"direction": [1, 0, 0], "irradiance": -2}],
     "render.rgb_shading[1].irradiance must be a number >= 0"),
    ([{"direction": [0, 0, 1], "irradiance": 1.0, "colour": [2, 0, 0]}], "render.rgb_shading[0].colour"),
    ([{"direction": [0, 1], "irradiance": 1.0}], "render.rgb_shading[0].direction must be three numbers"),
    ([{"direction": [0, 0, 1], "irradiance": 1.0, "intensity": 3}], "unknown key 'intensity'"),
    ([], "non-empty list of lights"),
])
def test_a_bad_rig_fails_before_rendering_naming_the_entry(rig, says):
    with pytest.raises(ValueError, match=None) as e:
        RenderConfig(channels=("depth", "rgb"), rgb_shading=rig)
    assert says in str(e.value), str(e.value)
    with pytest.raises(ValueError):
        DataSpec(channels=("depth", "rgb"), rgb_shading=rig)


def test_a_rig_of_ones_own_round_trips_through_the_record():
    own = [{"direction": [0, 0, 2], "irradiance": 3.0}]
    spec = DataSpec(channels=("depth", "rgb"), rgb_shading=own)
    assert spec.rgb_shading == (Light((0.0, 0.0, 1.0), 3.0, (1.0, 1.0, 1.0)),)
    record = spec.params()
    assert record["rgb_shading"] == [{"direction": [0.0, 0.0, 1.0], "irradiance": 3.0, "colour": [1.0, 1.0, 1.0]}]
    assert DataSpec.from_params(record).rgb_shading == spec.rgb_shading
    assert DataSpec(channels=("depth", "rgb"), rgb_shading="four-suns").params() != record
    assert lights_array(spec.rgb_shading).tolist() == [[0.0, 0.0, 1.0, 3.0, 3.0, 3.0]]
    with pytest.raises(ValueError, match="antialias"):
        DataSpec(channels=("depth", "rgb"), rgb_shading="four-suns", antialias=False)


@pytest.mark.skipif(not DUCK.exists(), reason="needs the shared corpus")
def test_a_gltf_s_maps_factors_and_extensions_are_read_or_named(tmp_path):
    """AlphaBlendModeTest.glb has metallic-roughness, normal and occlusion textures; its JSON
    given a normal scale, an emissive factor with KHR_materials_emissive_strength, and
    KHR_texture_transform in extensionsUsed."""
    src = DUCK.parent / "AlphaBlendModeTest.glb"

    def edit(h):
        for m in h["materials"]:
            if "normalTexture" in m:
                m["normalTexture"]["scale"] = 0.5
            m["emissiveFactor"] = [0.5, 0.25, 0.0]
            m.setdefault("extensions", {})["KHR_materials_emissive_strength"] = {"emissiveStrength": 2.0}
        h["extensionsUsed"] = ["KHR_materials_emissive_strength", "KHR_texture_transform"]

    v, f, look = load_mesh(edited_glb(src, tmp_path / "maps.glb", edit), appearance=True)
    mr, nm, em = look.maps.T
    assert (mr >= 0).any() and (nm >= 0).any()
    assert set(mr[mr >= 0]) | set(nm[nm >= 0]) <= set(look.linear)          # linear data, not sRGB
    assert not set(look.face_texture[look.face_texture >= 0]) & set(look.linear)   # base colour stays sRGB
    assert np.allclose(look.normal_scale[nm >= 0], 0.5)
    assert np.allclose(look.emissive, [1.0, 0.5, 0.0])
    assert look.unread == ("occlusionTexture (no ambient light)",)      # KHR_texture_transform is read
    plain = load_mesh(src, appearance=True)[2]
    assert len(plain.emissive) == 0 and len(plain.normal_scale) == 0
    # what the maps do under the rig: the same faces lit with the maps differ from without them
    v = normalize(v, f)[0]
    depth, ids = make_renderer("raster", RIG).render_ids(v, f, views=VIEWS, cutout=look.cutout())
    with_maps = render_rgb(depth, ids, v, f, look, RIG, "four-suns", views=VIEWS)
    look.maps = np.zeros((0, 3), np.int32)
    assert (render_rgb(depth, ids, v, f, look, RIG, "four-suns", views=VIEWS) != with_maps).any()
    assert np.array_equal(render_rgb(depth, ids, v, f, look, RIG, "none", views=VIEWS),
                          render_rgb(depth, ids, v, f, plain, RIG, "none", views=VIEWS))


@pytest.mark.skipif(not DUCK.exists(), reason="needs the shared corpus")
def test_khr_texture_transform_moves_the_texture_coordinates_as_the_extension_s_example_says(tmp_path):
    """The extension's own example (offset (0, 1), rotation pi/2, scale 0.5: "only the lower
    left quadrant of the source image") on BoxTextured.glb's base colour lands every
    coordinate in that quadrant; a general one is scale, then rotation, then offset in the
    file's UV space (v down); a normal map whose transform differs is named, not applied."""
    src = DUCK.parent / "BoxTextured.glb"
    plain = load_mesh(src, appearance=True)[2]

    def transformed(name, ext, normal=None):
        def edit(h):
            for m in h["materials"]:
                m["pbrMetallicRoughness"]["baseColorTexture"]["extensions"] = {"KHR_texture_transform": ext}
                if normal is not None:
                    m["normalTexture"] = {"index": 0, "extensions": {"KHR_texture_transform": normal}}
            h["extensionsUsed"] = ["KHR_texture_transform"]
        return load_mesh(edited_glb(src, tmp_path / name, edit), appearance=True)[2]

    def file_uv(uv):                      # trimesh's (u, 1 - v) back to the file's (u, v), v down
        return np.column_stack([uv[:, 0], 1.0 - uv[:, 1]]).astype(np.float64)

    before = file_uv(plain.uvs)[np.unique(plain.uv_index)]
    unit = (before >= -1e-6).all(axis=1) & (before <= 1 + 1e-6).all(axis=1)   # the corners within the image
    assert np.ptp(before[unit], axis=0).min() > 0.9
    example = transformed("example.glb", {"offset": [0, 1], "rotation": math.pi / 2, "scale": [0.5, 0.5]})
    after = file_uv(example.uvs)[np.unique(example.uv_index)][unit]
    assert after[:, 0].min() >= -1e-6 and after[:, 0].max() <= 0.5 + 1e-6       # the left half
    assert after[:, 1].min() >= 0.5 - 1e-6 and after[:, 1].max() <= 1 + 1e-6     # the lower half (v down)
    assert np.ptp(after, axis=0).min() > 0.45 and example.unread == ()
    (ox, oy), r, (sx, sy) = (0.1, -0.2), 0.3, (2.0, 0.5)
    look = transformed("general.glb", {"offset": [ox, oy], "rotation": r, "scale": [sx, sy]})
    x, y = before[:, 0] * sx, before[:, 1] * sy
    want = np.column_stack([math.cos(r) * x + math.sin(r) * y + ox, -math.sin(r) * x + math.cos(r) * y + oy])
    assert np.allclose(file_uv(look.uvs)[np.unique(look.uv_index)], want, atol=1e-5)
    named = transformed("differs.glb", {"scale": [2, 2]}, normal={"scale": [3, 3]})
    assert named.unread == ("KHR_texture_transform differs between textures (normalTexture not as given)",)
    assert np.allclose(file_uv(named.uvs)[np.unique(named.uv_index)], before * 2, atol=1e-5)


def test_a_file_s_tangents_make_the_normal_map_s_frame():
    """The normal-mapped card with vertex tangents a quarter turn from its UVs' frame: its
    normals tilt along v, not u, so the image differs from the UVs' frame's by far more than
    either differs from its reference (test_four_suns_is_the_area_average_of_the_reference)."""
    assets = lit_assets()
    (v, f, uv_frame), (_, _, filed) = assets["normal-mapped card"], assets["normal-mapped card, the file's tangents"]
    depth, ids = make_renderer("raster", RIG).render_ids(v, f, views=VIEWS)
    a = render_rgb(depth, ids, v, f, uv_frame, RIG, "four-suns", views=VIEWS)
    b = render_rgb(depth, ids, v, f, filed, RIG, "four-suns", views=VIEWS)
    ref, cover = reference_rgba(v, f, filed, RIG, VIEWS, rays=4, lights=FOUR_SUNS)
    assert agreement(a, ref, cover)["mae"] > 4 * max(agreement(b, ref, cover)["mae"], 1.0)


@pytest.mark.skipif(not DUCK.exists(), reason="needs the shared corpus")
@pytest.mark.parametrize("name", ["BoxTextured.glb", "AlphaBlendModeTest.glb", "CesiumMilkTruck.glb", "Duck.glb"])
def test_a_gltf_s_normals_are_turned_with_its_nodes(name):
    """The file's vertex normals, placed by node transforms that rotate (BoxTextured's root turns
    by 90 degrees about x), point where the triangles' winding says (an independent
    computation from the placed vertices), on every face but a rare fold."""
    from pipeline.geometry.shading import face_normals

    v, f, look = load_mesh(DUCK.parent / name, appearance=True)
    mean = look.normals[look.normal_index].astype(np.float64).sum(axis=1)
    mean /= np.linalg.norm(mean, axis=1, keepdims=True)
    assert np.mean(np.sum(face_normals(v, f) * mean, axis=1) > 0.5) > 0.99


def test_a_file_s_tangent_sign_turns_the_bitangent():
    """The card with the file's tangents and a normal map that tilts along the bitangent (its
    y): w = +1 and w = -1 tilt the normals opposite ways, each as the reference says, so the two
    images differ by far more than either differs from its reference."""
    from .raycast_reference import normal_mapped_card

    v, f, look = normal_mapped_card(file_tangents=True)
    textures = list(look.textures)
    k = int(look.maps[0, 1])
    textures[k] = np.ascontiguousarray(textures[k][..., [1, 0, 2, 3]])     # the tilt moved from x to y
    look.textures = tuple(textures)
    depth, ids = make_renderer("raster", RIG).render_ids(v, f, views=VIEWS)
    images, errors = [], []
    for w in (1.0, -1.0):
        look.tangents = look.tangents.copy()
        look.tangents[:, 3] = w
        images.append(render_rgb(depth, ids, v, f, look, RIG, "four-suns", views=VIEWS))
        ref, cover = reference_rgba(v, f, look, RIG, VIEWS, rays=4, lights=FOUR_SUNS)
        errors.append(agreement(images[-1], ref, cover)["mae"])
    cover = images[0][..., 3] == 255
    apart = np.abs(images[0][..., :3].astype(int) - images[1][..., :3].astype(int))[cover].mean()
    assert max(errors) <= 2.0 and apart > 4 * max(max(errors), 1.0), (errors, apart)


def glb_with_tangents(src, dst, tangents_of):
    """Copy the GLB ``src`` to ``dst`` with a ``TANGENT`` accessor (float32 VEC4) on its first
    primitive: ``tangents_of(normals)`` of that primitive's ``NORMAL`` rows."""
    import struct

    from pipeline.geometry.materials import gltf_header, glb_with_header

    data = src.read_bytes()
    h = gltf_header(data, src)
    json_len = struct.unpack("<I", data[12:16])[0]
    bin_start = 20 + json_len
    bin_len = struct.unpack("<I", data[bin_start:bin_start + 4])[0]
    blob = bytearray(data[bin_start + 8:bin_start + 8 + bin_len])
    prim = h["meshes"][0]["primitives"][0]
    acc = h["accessors"][prim["attributes"]["NORMAL"]]
    view = h["bufferViews"][acc["bufferView"]]
    stride = view.get("byteStride", 12)
    start = view.get("byteOffset", 0) + acc.get("byteOffset", 0)
    normals = np.array([struct.unpack_from("<3f", blob, start + i * stride) for i in range(acc["count"])])
    tan = np.ascontiguousarray(tangents_of(normals), np.float32)
    blob += b"\0" * (-len(blob) % 4)
    h["bufferViews"].append({"buffer": 0, "byteOffset": len(blob), "byteLength": tan.nbytes})
    blob += tan.tobytes()
    h["buffers"][0]["byteLength"] = len(blob)
    h["accessors"].append({"bufferView": len(h["bufferViews"]) - 1, "componentType": 5126, "count": len(tan),
                           "type": "VEC4"})
    prim["attributes"]["TANGENT"] = len(h["accessors"]) - 1
    glb = glb_with_header(data[:bin_start] + struct.pack("<I4s", len(blob), b"BIN\0") + bytes(blob), h)
    dst.write_bytes(glb[:8] + struct.pack("<I", len(glb)) + glb[12:])
    return dst


@pytest.mark.skipif(not DUCK.exists(), reason="needs the shared corpus")
def test_a_gltf_s_tangent_is_read_turned_like_its_normals(tmp_path):
    """BoxTextured.glb given TANGENT = its NORMAL rows with w = -1: the loaded tangents are the
    loaded normals (the node's turn and the up-axis turn applied alike) with w = -1, and the
    record no longer names TANGENT as unread."""
    path = glb_with_tangents(DUCK.parent / "BoxTextured.glb", tmp_path / "tangents.glb",
                             lambda n: np.column_stack([n, -np.ones(len(n))]))
    look = load_mesh(path, appearance=True)[2]
    assert look.tangents.shape[1] == 4 and (look.tangent_index >= 0).all()
    assert np.allclose(look.tangents[look.tangent_index][..., :3], look.normals[look.normal_index], atol=1e-6)
    assert (look.tangents[:, 3] == -1).all() and not any("TANGENT" in x for x in look.unread)
    assert len(load_mesh(DUCK.parent / "BoxTextured.glb", appearance=True)[2].tangents) == 0


def test_the_object_cache_the_record_and_the_card_key_on_the_light():
    from pipeline.data.card import shading_text
    from pipeline.data.fingerprint import object_config

    own = [{"direction": [1, 0, 0], "irradiance": 2.0}]
    specs = {s: DataSpec(channels=("depth", "rgb"), rgb_shading=s) for s in ("none", "headlight", "four-suns")}
    specs["own"] = DataSpec(channels=("depth", "rgb"), rgb_shading=own)
    assert len({object_config(s) for s in specs.values()}) == 4
    assert object_config(DataSpec(channels=("depth", "rgb"), rgb_shading=tuple(check_shading(own)))) == \
        object_config(specs["own"])
    text = shading_text(specs["four-suns"].params()["rgb_shading"])
    assert "four-suns" in text and "toward (-0.5, -0.5, 0.7071) at irradiance 1.257" in text
    assert "toward (1, 0, 0) at irradiance 2" in shading_text(specs["own"].params()["rgb_shading"])
    assert shading_text("none").startswith("unlit (the albedo)")


@pytest.mark.skipif(not DUCK.exists(), reason="needs the shared corpus")
def test_the_nerf_export_carries_the_lit_rgb_and_the_card_its_lights(tmp_path):
    """A split of the Duck built under four-suns: its shards hold the lit rgb (not the albedo
    build's), the NeRF frames, the MVCNN layout's rgb views and the WebDataset samples are those
    bytes, and the dataset card names the lights."""
    from PIL import Image

    from pipeline.data.card import write_split_card
    from pipeline.data.layouts import ExportRequest, export_layout
    from pipeline.data.shards import SplitReader

    from .test_collections import build, listing

    listed = listing(tmp_path, ["Duck.glb"])
    rig = Rig(rig="circle-12", image_size=32)      # the MVCNN layout reads this rig
    rgb, manifest = {}, {}
    for s in ("none", "four-suns"):
        manifest[s] = build(listed, tmp_path / s, DataSpec(rig=rig, channels=("depth", "rgb"), points=0,
                                                           rgb_shading=s))[0]
        rgb[s] = {int(v["view"]): v["rgb"] for v in SplitReader(tmp_path / s).views()}
    assert all(np.array_equal(rgb["none"][k][..., 3], rgb["four-suns"][k][..., 3]) for k in rgb["none"])
    assert any((rgb["none"][k][..., :3] != rgb["four-suns"][k][..., :3]).any() for k in rgb["none"])
    export_layout(tmp_path / "four-suns", tmp_path / "nerf", ExportRequest("nerf", nerf_depth=False, nerf_mask=False), jobs=1, progress=False)
    scene = next((tmp_path / "nerf").rglob("transforms.json")).parent
    frames = json.loads((scene / "transforms.json").read_text())["frames"]
    for frame in frames[::3]:
        image = np.asarray(Image.open(scene / frame["file_path"]))
        assert any(np.array_equal(image, x) for x in rgb["four-suns"].values())
    # the MVCNN layout and the WebDataset shards carry the same lit bytes (the Hugging Face
    # reader reads the Parquet shards above: tests/test_color.py)
    import tarfile

    from pipeline.data.export import export_wds

    export_layout(tmp_path / "four-suns", tmp_path / "mvcnn", ExportRequest("mvcnn", channel="rgb"), jobs=1,
                  progress=False)
    views = sorted((tmp_path / "mvcnn").rglob("*_rgb_v*.png"))
    assert len(views) == len(rgb["four-suns"])
    for path in views[::7]:
        k = int(path.stem.rsplit("_v", 1)[1]) - 1
        assert np.array_equal(np.asarray(Image.open(path)), rgb["four-suns"][k])
    m = export_wds(tmp_path / "four-suns", tmp_path / "wds", compress=False, progress=False)
    with tarfile.open(tmp_path / "wds" / m["shards"][0]["name"]) as tar:
        for t in tar.getmembers():
            if t.name.endswith(".rgb.png"):
                k = int(t.name[:-len(".rgb.png")].rsplit(".", 1)[1])
                assert np.array_equal(np.asarray(Image.open(tar.extractfile(t))), rgb["four-suns"][k])
    card = write_split_card(tmp_path / "four-suns", manifest["four-suns"]).read_text()
    assert "four-suns: toward (-0.5, -0.5, 0.7071) at irradiance 1.257" in card
    assert "four-suns" not in write_split_card(tmp_path / "none", manifest["none"]).read_text()


@pytest.mark.skipif(not DUCK.exists(), reason="needs the shared corpus")
@pytest.mark.parametrize("fmt", ["viewgcn", "rotationnet"])
def test_the_dodecahedron_layouts_carry_the_lit_rgb(tmp_path, fmt):
    """The Duck on the dodecahedron-20 rig under four-suns, exported as View-GCN's and
    RotationNet's folders with ``channel="rgb"``: 20 images, each a view of the shard's lit
    rgb, every view once."""
    from PIL import Image

    from pipeline.data.layouts import ExportRequest, export_layout
    from pipeline.data.shards import SplitReader

    from .test_collections import build, listing

    listed = listing(tmp_path, ["Duck.glb"])
    spec = DataSpec(rig=Rig(rig="dodecahedron-20", image_size=32), channels=("depth", "rgb"), points=0,
                    rgb_shading="four-suns")
    build(listed, tmp_path / "lit", spec)
    lit = [v["rgb"] for v in SplitReader(tmp_path / "lit").views()]
    export_layout(tmp_path / "lit", tmp_path / fmt, ExportRequest(fmt, channel="rgb"), jobs=1, progress=False)
    images = [np.asarray(Image.open(p)) for p in sorted((tmp_path / fmt).rglob("*.png"))]
    assert len(images) == len(lit) == 20
    found = sorted(next(k for k, x in enumerate(lit) if np.array_equal(img, x)) for img in images)
    assert found == list(range(20))
