"""Collections as they come: the formats trimesh reads, material files that are missing or
broken (the default material, recorded; ``strict`` rejects), glTF's required extensions,
Draco-compressed glTF, the whole source-to-unit transform, and trimesh's own models folder."""

from __future__ import annotations

import csv

import numpy as np
import pytest

from pipeline.config import DataSpec
from pipeline.core.errors import MeshError
from pipeline.data.build import render_split
from pipeline.data.dataset import scan
from pipeline.data.listing import read_listing
from pipeline.data.shards import SplitReader, view_points
from pipeline.geometry.color import DEFAULT_COLOR
from pipeline.geometry.materials import gltf_header, glb_with_header
from pipeline.geometry.meshio import load_mesh
from pipeline.geometry.rig import Rig

from .conftest import ROOT

CORPUS = ROOT.parent / "shared" / "corpus" / "trimesh-models"
SMALL = Rig(image_size=64)


@pytest.fixture(scope="session")
def corpus():
    if not CORPUS.is_dir():
        pytest.skip(f"the corpus is not at {CORPUS} (it lives in the shared folder beside the repo)")
    return CORPUS


def listing(tmp_path, names, up=None):
    """A listing in ``tmp_path`` of the corpus files ``names`` (class ``thing``, split test, the
    file name the object id; ``up``: {name: axis}); the corpus, read only, is the dataset root."""
    path = tmp_path / "listing.csv"
    with open(path, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["path", "class", "split", "object_id", "up"])
        for name in names:
            w.writerow([name, "thing", "test", name, (up or {}).get(name, "")])
    return path


def build(listed, out, spec, log=lambda _: None):
    classes, entries = scan(CORPUS, "test", listed=read_listing(CORPUS, listed))
    return render_split(CORPUS, entries, classes, out, "test", spec, jobs=1, progress=False, log=log), entries


# ---------------------------------------------------------------- formats
@pytest.mark.parametrize("name", ["counterX.3MF", "pyramids.3mf", "blocks.3dxml", "machinist.XAML", "duck.dae",
                                  "forearm.zae"])
def test_the_formats_that_need_lxml_or_pycollada_are_read(corpus, name):
    v, f = load_mesh(corpus / name)
    assert len(f) > 10 and np.ptp(v, axis=0).max() > 0


def test_a_format_without_a_reader_is_rejected_naming_it(corpus):
    with pytest.raises(MeshError, match=r"box_sides\.STEP.*unsupported format: STEP"):
        load_mesh(corpus / "box_sides.STEP")
    with pytest.raises(MeshError, match=r"chair_model\.binvox.*unsupported format: binvox"):
        load_mesh(corpus / "chair_model.binvox")


def test_openctm_is_read_by_its_own_library_and_a_broken_one_named(tmp_path, corpus):
    import openctm

    v, f = load_mesh(corpus / "headless.ctm")
    theirs = openctm.import_mesh(str(corpus / "headless.ctm"))
    assert np.array_equal(v, theirs.vertices) and np.array_equal(f, theirs.faces) and len(f) > 10_000
    openctm.export_mesh(theirs, str(tmp_path / "mg1.ctm"))     # the library's default method, MG1 (the file: MG2)
    assert np.allclose(load_mesh(tmp_path / "mg1.ctm")[0], v, atol=1e-6)
    data = (corpus / "headless.ctm").read_bytes()
    for k in (10, 1000, len(data) // 2, len(data) - 1):   # the library does not check its reads: refused before
        (tmp_path / "cut.ctm").write_bytes(data[:k])
        with pytest.raises(MeshError, match=r"cut\.ctm: not a whole OpenCTM file: it ends at byte"):
            load_mesh(tmp_path / "cut.ctm")
    (tmp_path / "not.ctm").write_bytes(b"hello")
    with pytest.raises(MeshError, match=r"not\.ctm: not an OpenCTM file"):
        load_mesh(tmp_path / "not.ctm")


def test_compressed_files_are_read_or_rejected_naming_the_archive(tmp_path, corpus):
    import bz2
    import gzip

    v, f = load_mesh(corpus / "rock.obj.bz2")
    assert len(f) == bz2.decompress((corpus / "rock.obj.bz2").read_bytes()).count(b"\nf ")
    off = (corpus / "comments.off").read_bytes()
    (tmp_path / "c.off.gz").write_bytes(gzip.compress(off))
    assert np.array_equal(load_mesh(tmp_path / "c.off.gz")[0], load_mesh(corpus / "comments.off")[0])
    (tmp_path / "broken.off.gz").write_bytes(b"not gzip at all")
    with pytest.raises(MeshError, match=r"broken\.off\.gz: cannot decompress the \.gz archive"):
        load_mesh(tmp_path / "broken.off.gz")
    (tmp_path / "empty.off.gz").write_bytes(gzip.compress(b"OFF\n0 0 0\n"))
    with pytest.raises(MeshError, match=r"empty\.off\.gz: empty\.off in the archive: empty mesh"):
        load_mesh(tmp_path / "empty.off.gz")
    for name in ("fuze.zip", "kinematic.tar.gz"):    # archives of several files: every mesh in them, one object
        assert len(load_mesh(corpus / name)[1]) > 100


# ---------------------------------------------------------------- material files
def test_an_obj_whose_mtl_is_missing_gets_the_default_material(corpus):
    v, f, look = load_mesh(corpus / "chair_model.obj", appearance=True)
    assert not look.colored and np.allclose(look.colors, [DEFAULT_COLOR])
    assert look.fallbacks == ("material library model.mtl: not found beside the mesh",)
    assert np.array_equal(v, load_mesh(corpus / "chair_model.obj")[0])          # the geometry as without colour
    with pytest.raises(MeshError, match=r"chair_model\.obj.*material library model\.mtl: not found"):
        load_mesh(corpus / "chair_model.obj", appearance=True, strict=True)


def two_material_obj(folder, texture: bytes | None, texture_name="wood.png"):
    """A quad of two triangles: one red (``Kd``), one textured with ``texture_name`` (written
    with ``texture``'s bytes unless None)."""
    (folder / "two.mtl").write_text(f"newmtl red\nKd 1 0 0\nnewmtl wood\nKd 1 1 1\nmap_Kd {texture_name}\n")
    (folder / "two.obj").write_text("mtllib two.mtl\nv 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\n"
                                    "vt 0 0\nvt 1 0\nvt 1 1\nvt 0 1\n"
                                    "usemtl red\nf 1/1 2/2 3/3\nusemtl wood\nf 1/1 3/3 4/4\n")
    if texture is not None:
        (folder / texture_name).write_bytes(texture)
    return folder / "two.obj"


def face_colours(look):
    return look.colors[look.color_index[:, 0]]


@pytest.mark.parametrize("texture, name, why", [
    (None, "wood.png", "not found beside the mesh"),
    (b"\x89PNG\r\n\x1a\n not really", "wood.png", "cannot decode it"),
    (None, "../wood.png", "outside the mesh's folder"),
])
def test_a_texture_that_cannot_be_used_gives_its_material_the_default(tmp_path, texture, name, why):
    inner = tmp_path / "mesh"
    inner.mkdir()
    if name.startswith(".."):   # the file is there, outside the mesh's folder: it is not read
        from PIL import Image

        Image.new("RGB", (4, 4), (0, 0, 255)).save(tmp_path / "wood.png")
    path = two_material_obj(inner, texture, name)
    v, f, look = load_mesh(path, appearance=True)
    cols = face_colours(look)
    red = np.where(cols[:, 0] > 0.9)[0]
    assert len(red) == 1 and np.allclose(cols[red[0]], (1, 0, 0))        # the red material is kept
    assert np.allclose(np.delete(cols, red[0], axis=0), DEFAULT_COLOR)   # the other one is the default
    assert not look.textures and len(look.fallbacks) == 1
    assert look.fallbacks[0].startswith(f"texture {name}: {why}")
    with pytest.raises(MeshError, match=f"two.obj.*texture {name}: {why}"):
        load_mesh(path, appearance=True, strict=True)


def edited_glb(src, dst, edit):
    """Copy the GLB ``src`` to ``dst`` with its JSON changed by ``edit(header)`` (in place)."""
    data = src.read_bytes()
    header = gltf_header(data, src)
    edit(header)
    dst.write_bytes(glb_with_header(data, header))
    return dst


def test_a_gltf_image_that_cannot_be_used_gives_the_default_material(tmp_path, corpus):
    v0, f0 = load_mesh(corpus / "Duck.glb")

    def external(h):
        h["images"][0] = {"uri": "gone.png"}

    def ktx2(h):
        h["images"][0]["mimeType"] = "image/ktx2"
        h["bufferViews"][h["images"][0]["bufferView"]]["byteLength"] = 64   # not an image PIL decodes

    for edit, why in ((external, "texture gone.png: not found beside the mesh"),
                      (ktx2, "texture embedded image 0: cannot decode it")):
        path = edited_glb(corpus / "Duck.glb", tmp_path / "duck.glb", edit)
        v, f, look = load_mesh(path, appearance=True)
        assert np.array_equal(v, v0) and np.array_equal(f, f0)
        assert not look.colored and not look.textures and look.fallbacks[0].startswith(why)
        with pytest.raises(MeshError, match="duck.glb.*" + why.split(":")[0]):
            load_mesh(path, appearance=True, strict=True)


def test_a_required_gltf_extension_that_is_not_honoured_rejects_naming_it(tmp_path, corpus):
    path = edited_glb(corpus / "Duck.glb", tmp_path / "duck.glb",
                      lambda h: h.update(extensionsUsed=["EXT_meshopt_compression"],
                                         extensionsRequired=["EXT_meshopt_compression"]))
    with pytest.raises(MeshError, match="duck.glb.*requires the glTF extension EXT_meshopt_compression"):
        load_mesh(path)


def test_a_fallback_is_in_the_objects_table_the_manifest_the_card_and_the_log(tmp_path, corpus):
    root = listing(tmp_path, ["chair_model.obj", "fuze.obj"])
    spec = DataSpec(rig=SMALL, channels=("depth", "rgb"), points=0)
    lines = []
    m, _ = build(root, tmp_path / "out", spec, log=lines.append)
    rows = {r["object_id"]: r for r in SplitReader(tmp_path / "out").objects(["object_id", "missing_materials",
                                                                                "unread_material"])}
    assert rows["chair_model.obj"]["missing_materials"] == ["material library model.mtl: not found beside the mesh"]
    assert rows["fuze.obj"]["missing_materials"] == []
    # what of fuze.obj.mtl nothing reads (its Ka, Ks, Tr, illum and Ns lines): named, not dropped
    assert rows["fuze.obj"]["unread_material"] == ["MTL Ka", "MTL Ks", "MTL Ns", "MTL Tr", "MTL illum"]
    assert rows["chair_model.obj"]["unread_material"] == []
    assert m["missing_materials"] == [{"object_id": "chair_model.obj", "source": "chair_model.obj",
                                       "missing": rows["chair_model.obj"]["missing_materials"]}]
    warned = [x for x in lines if x.startswith("warning:")]
    assert len(warned) == 1 and "chair_model.obj" in warned[0] and "model.mtl" in warned[0]
    assert "1 of the objects have surfaces given the default material" in (tmp_path / "out" / "README.md").read_text()
    strict, _ = build(root, tmp_path / "strict", DataSpec(rig=SMALL, channels=("depth", "rgb"), points=0, strict=True))
    assert strict["counts"]["objects"] == 1 and "missing_materials" not in strict
    assert [r["object_id"] for r in strict["rejects"]] == ["chair_model.obj"]
    assert "model.mtl" in strict["rejects"][0]["reason"]


# ---------------------------------------------------------------- Draco
def test_a_draco_compressed_gltf_renders_like_its_original(tmp_path, corpus):
    import trimesh

    from pipeline.data.process import process_mesh
    from pipeline.geometry.render import make_renderer

    scene = trimesh.load(corpus / "Duck.glb", force="scene")
    draco = tmp_path / "duck-draco.glb"
    draco.write_bytes(scene.export(file_type="glb", extension_draco=True))
    header = gltf_header(draco.read_bytes(), draco)
    assert "KHR_draco_mesh_compression" in header.get("extensionsRequired", [])
    assert all("KHR_draco_mesh_compression" in p.get("extensions", {})
               for m in header["meshes"] for p in m["primitives"])
    rig = Rig()
    renderer = make_renderer("raster", rig)
    depths = []
    for path in (corpus / "Duck.glb", draco):
        v, f = load_mesh(path)
        depths.append(process_mesh(v, f, renderer, DataSpec(rig=rig, points=0)).depth.astype(int))
    near = np.abs(depths[0] - depths[1]) <= 1
    assert near.mean() >= 0.999, near.mean()
    assert (depths[1] > 0).sum() > 0.1 * depths[1].size      # a duck, not a placeholder of zeros


# ---------------------------------------------------------------- the source frame
def distances_to_mesh(points, vertices, faces):
    """Each point's distance to the triangle mesh (Open3D's exact point-triangle distance)."""
    import open3d as o3d

    scene = o3d.t.geometry.RaycastingScene()
    scene.add_triangles(o3d.core.Tensor(np.asarray(vertices, np.float32)),
                        o3d.core.Tensor(np.asarray(faces, np.uint32)))
    return scene.compute_distance(o3d.core.Tensor(np.asarray(points, np.float32))).numpy()


def card_back_projection(view, obj):
    """The card's formulas, written out here: the 8-bit depth decoded, each foreground pixel
    to the camera frame, by ``pose`` to the unit cube, by ``inverse(source_to_unit)`` to the
    file's frame."""
    v = np.asarray(view["depth"]).astype(np.float64)
    rows, cols = np.nonzero(v)
    near, far = float(view["depth_near"]), float(view["depth_far"])
    z = far - (v[rows, cols] - 1) * (far - near) / 254
    cam = np.stack([(cols + 0.5 - view["cx"]) * z / view["fx"], -(rows + 0.5 - view["cy"]) * z / view["fy"], -z, np.ones_like(z)])
    unit = np.asarray(view["pose"], np.float64).reshape(4, 4) @ cam
    src = np.linalg.inv(np.asarray(obj["source_to_unit"], np.float64).reshape(4, 4)) @ unit
    return src[:3].T


def test_back_projected_pixels_lie_on_the_files_own_mesh(tmp_path, corpus):
    import trimesh

    names = ["Duck.glb", "fuze.obj"]
    root = listing(tmp_path, names, up={"fuze.obj": "y"})
    build(root, tmp_path / "out", DataSpec(rig=Rig(image_size=96), points=0))
    reader = SplitReader(tmp_path / "out")
    objects = {o["object_id"]: o for o in reader.objects()}
    for name in names:
        own = trimesh.load(corpus / name, force="mesh", process=False)   # the file's own frame, untouched
        extent = np.ptp(own.vertices, axis=0).max()
        obj = objects[name]
        assert not np.allclose(obj["source_to_unit"][:3, :3], np.eye(3) * obj["norm_scale"])   # a turn in it
        for view in (v for v in reader.views() if v["object_id"] == obj["object_id"] and v["view"] in (0, 25, 40)):
            for pts in (view_points(view, obj)["source"], card_back_projection(view, obj)):
                d = distances_to_mesh(pts, own.vertices, own.faces)
                assert len(d) > 100 and d.max() <= extent / 100, (name, view["view"], d.max() / extent)


# ---------------------------------------------------------------- the corpus
SIDE_FILES = (".mtl", ".jpg", ".jpeg", ".png", ".bin")
# what each mesh file of the corpus gives with rgb: "rendered", "rendered, default material"
# (a material file missing, named in missing_materials) or the start of the reject reason
EXPECTED = {
    '1002_tray_bottom.STL': 'rendered',
    '20mm-xyz-cube.stl': 'rendered',
    '7_8ths_cube.stl': 'rendered',
    'ADIS16480.STL': 'rendered',
    'AlphaBlendModeTest.glb': 'rendered',
    'BoxInterleaved.glb': 'rendered',
    'BoxTextured.glb': 'rendered',
    'BoxTextured.ply': 'rendered',
    'CesiumMilkTruck.glb': 'rendered',
    'Duck.glb': 'rendered',
    'FM1_satellite.3DXML': 'rendered',
    'Mesh_PrimitiveMode_04.gltf': 'rendered',
    'P_XPM_0331_01.3mf': 'rendered',
    'TestScene.gltf': 'rendered',
    'angle_block.STL': 'rendered',
    'ascii.stl.zip': 'rendered',
    'ballA.off': 'rendered',
    'ballB.off': 'rendered',
    'blocks.3dxml': 'rendered',
    'blue_cube.dae': 'rendered',
    'boolean.glb': 'rendered',
    'box.STL': 'rendered',
    'box.obj': 'rendered',
    'box_sides.STEP': 'unsupported format: STEP (.step, a CAD boundary representation): not a mesh',
    'bunny.ply': 'rendered',
    'busted.STL': 'rendered',
    'cap.zip': 'rendered',
    'capsule.obj': 'rendered',
    'chair.zip': 'rendered',
    'chair_model.binvox': 'unsupported format: binvox (a voxel grid): not a mesh',
    'chair_model.obj': 'rendered, default material',
    'comments.off': 'rendered',
    'counter.unitsmm.STL': 'rendered',
    'counterX.3MF': 'rendered',
    'counterXP.3MF': 'rendered',
    'cube.OBJ': 'rendered',
    'cube.glb': 'rendered',
    'cube1.3dxml': 'rendered',
    'cube_and_sphere_same_name.3mf': 'rendered',
    'cube_blender_uv.ply': 'rendered',
    'cube_blender_uv_meshlab.ply': 'rendered',
    'cube_compressed.obj': 'rendered',
    'cube_invalid_shininess.dae': 'rendered',
    'cubevc.glb': 'rendered',
    'cubevt.obj': 'rendered',
    'cycloidal.3DXML': 'rendered',
    'cycloidal.ply': 'rendered',
    'cylinder.stl': 'rendered',
    'duck.dae': 'rendered',
    'duck.zae': 'rendered',
    'empty.obj': 'no triangles in file',
    'empty.ply': 'no triangles in file',
    'empty.stl': 'no triangles in file',
    'empty_nodes.glb': 'no triangles in file',
    'face_in_group_name.obj': 'no triangles in file: points only (1 point)',
    'face_in_group_name_mid_file.obj': 'rendered',
    'fandisk.obj': 'rendered',
    'featuretype.3MF': 'rendered',
    'featuretype.STEP': 'unsupported format: STEP (.step, a CAD boundary representation): not a mesh',
    'featuretype.STL': 'rendered',
    'featuretype.ply': 'rendered',
    'fixed_top.ply': 'rendered',
    'forearm.zae': 'rendered',
    'fuze.obj': 'rendered',
    'fuze.ply': 'rendered',
    'fuze.zip': 'rendered',
    'fuze_ascii.ply': 'rendered',
    'groups.obj': 'rendered',
    'headless.ctm': 'rendered',
    'ico4.obj': 'rendered',
    'ico4uv.obj': 'rendered',
    'idler_riser.STL': 'rendered',
    'insulated.msh': 'unsupported format: Gmsh .msh (a volume mesh): not read',
    'jacked.obj': 'rendered, default material',
    'joined_tetrahedra.obj': 'rendered',
    'kinematic.tar.gz': 'rendered',
    'large_block.STL': 'rendered',
    'large_block_obb.STL': 'rendered',
    'machinist.3DXML': 'rendered',
    'machinist.XAML': 'rendered',
    'metadata.ply': 'rendered',
    'mirror.ply': 'rendered',
    'mode5.gltf': 'rendered',
    'monkey.glb': 'rendered',
    'multi.ply': 'rendered',
    'multibody.stl': 'rendered',
    'nancolor.obj': 'rendered',
    'negative_indices.obj': 'rendered',
    'nested.glb': 'rendered',
    'no_indices_3storybuilding.glb': 'rendered',
    'noimg.obj': 'rendered',
    'not_convex.obj': 'rendered',
    'notenoughindices.obj': 'rendered, default material',
    'obj_with_no_face_in_chunk.obj': 'rendered',
    'octagonal_pocket.ply': 'rendered',
    'octagonal_pocket.stl': 'rendered',
    'off.zip': 'rendered',
    'origin_inside.STL': 'rendered',
    'pbr_cubes_emissive_spec_gloss.zip': 'rendered',
    'pins.glb': 'rendered',
    'plane.ply': 'rendered',
    'plane.xaml': 'rendered',
    'plane_tri.ply': 'rendered',
    'plate_holes.STL': 'rendered',
    'point_uv.ply.zip': 'no triangles in file: points only (1000 points)',
    'points_agisoft.xyz': 'no triangles in file: points only (100 points)',
    'points_ascii.ply': 'no triangles in file: points only (5 points)',
    'points_ascii_with_lists.ply': 'no triangles in file: points only (5 points)',
    'points_bin.ply': 'no triangles in file: points only (5 points)',
    'points_cloudcompare.xyz': 'no triangles in file: points only (101 points)',
    'points_emptyascii.ply': 'no triangles in file: points only (12 points)',
    'points_emptyface.ply': 'no triangles in file: points only (1024 points)',
    'polygonfaces.obj': 'rendered, default material',
    'pyramid.zip': 'rendered',
    'pyramids.3mf': 'rendered',
    'quadknot.obj': 'rendered, default material',
    'rabbit.obj': 'rendered',
    'reference.obj': 'rendered',
    'reference.ply': 'rendered',
    'rgb_cube_with_primitives.gltf': 'rendered',
    'rock.obj.bz2': 'rendered',
    'rod.3DXML': 'rendered',
    'round.stl': 'rendered',
    'scenes.zip': 'rendered',
    'shared.STL': 'rendered',
    'shoulder.zae': 'rendered',
    'simple_pole.glb': 'rendered',
    'singlevn.obj': 'rendered, default material',
    'soup.stl': 'rendered',
    'sphere.ply': 'rendered',
    'suzanne.ply': 'rendered',
    'target.obj': 'rendered',
    'teapot.stl': 'rendered',
    'testplate.glb': 'rendered',
    'tet.ply': 'rendered',
    'textured_tetrahedron.obj': 'rendered',
    'torus.STL': 'rendered',
    'tube.obj': 'rendered, default material',
    'two_objects.obj': 'rendered',
    'two_objects_mixed_case_names.stl': 'rendered',
    'unit_cube.STL': 'rendered',
    'unit_sphere.STL': 'rendered',
    'wallhole.obj': 'rendered, default material',
    'whitespace.off': 'rendered',
}


def test_the_corpus_is_rendered_or_rejected_for_the_files_own_reasons(tmp_path, corpus):
    names = sorted(p.name for p in corpus.iterdir() if p.is_file() and not p.name.lower().endswith(SIDE_FILES))
    assert set(names) == set(EXPECTED), sorted(set(names) ^ set(EXPECTED))
    root = listing(tmp_path, names)
    m, entries = build(root, tmp_path / "out", DataSpec(rig=Rig(image_size=32), channels=("depth", "rgb"), points=0))
    ids = {e.object_id: e.path for e in entries}
    fallback = {x["source"] for x in m.get("missing_materials", [])}
    got = {ids[r["object_id"]]: r["reason"] for r in m["rejects"]}
    for name in names:
        want = EXPECTED[name]
        if want.startswith("rendered"):
            assert name not in got, (name, got.get(name))
            assert (name in fallback) == (want == "rendered, default material"), name
        else:
            assert name in got and got[name].startswith(want), (name, got.get(name), want)
    for reason in got.values():   # never a missing package, an exception's repr or a placeholder's geometry
        assert not any(bad in reason for bad in ("No module named", "pip install", "unexpected", "Error:",
                                                 "zero extent")), reason
