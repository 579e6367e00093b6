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
                                  "metal-roughness textured sphere"])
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
    assert look.unread == ("extension KHR_texture_transform", "occlusionTexture (no ambient light)")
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
    build's), the NeRF frames are those bytes, and the dataset card names the lights."""
    from PIL import Image

    from pipeline.data.card import write_split_card
    from pipeline.data.layouts import ExportRequest, export_layout
    from pipeline.data.shards import SplitReader

    from .test_collections import build, listing

    listed = listing(tmp_path, ["Duck.glb"])
    rig = Rig(image_size=32)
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
    for frame in frames[::11]:
        image = np.asarray(Image.open(scene / frame["file_path"]))
        assert any(np.array_equal(image, x) for x in rgb["four-suns"].values())
    card = write_split_card(tmp_path / "four-suns", manifest["four-suns"]).read_text()
    assert "four-suns: toward (-0.5, -0.5, 0.7071) at irradiance 1.257" in card
    assert "four-suns" not in write_split_card(tmp_path / "none", manifest["none"]).read_text()
