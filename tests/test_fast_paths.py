"""The fast paths give exactly what the straightforward reference paths give."""

import numpy as np
from PIL import Image

from pipeline import Rig, encode_depth, load_mesh, normalize, view_entropies
from pipeline.geometry.depth import encode_depth_counts, png_bytes
from pipeline.geometry.entropy import entropy_from_counts
from pipeline.geometry.render import Open3DRenderer
from pipeline.geometry.voxelize import surface_voxels

from .conftest import box_mesh, sample_files


def test_numba_voxelizer_equals_numpy_reference_on_real_meshes(modelnet10):
    for p in sample_files("*/*/*.off", every=3):
        v, f = load_mesh(p)
        v, _ = normalize(v, f)
        assert (surface_voxels(v, f, method="numba") == surface_voxels(v, f, method="numpy")).all(), p.name


def test_numba_voxelizer_equals_reference_on_random_and_degenerate_triangles():
    rng = np.random.default_rng(5)
    v = rng.uniform(-0.6, 0.6, (300, 3))
    v[:30] = np.round(v[:30] * 50) / 50  # vertices on voxel boundaries
    f = rng.integers(0, 300, (400, 3))
    f[:20, 2] = f[:20, 1]  # degenerate: segments
    assert (surface_voxels(v, f, method="numba") == surface_voxels(v, f, method="numpy")).all()


def test_cropped_ray_cast_equals_full_cast(modelnet10):
    for proj in ("perspective", "orthographic"):
        rig = Rig(projection=proj)
        full, crop = Open3DRenderer(rig, threads=1, crop=False), Open3DRenderer(rig, threads=1, crop=True)
        for p in sample_files(every=10):
            v, f = load_mesh(p)
            v, _ = normalize(v, f)
            assert (full(v, f) == crop(v, f)).all(), (proj, p.name)
    v, f = box_mesh((1.0, 1.0, 1.0))  # touching the cube's faces: bounds clip to the image
    assert (full(v, f) == crop(v, f)).all()


def test_fused_encode_and_entropy_equal_the_reference(open3d_renderer):
    rng = np.random.default_rng(6)
    d = rng.uniform(1.0, 3.0, (4, 50, 60)).astype(np.float32)
    d[rng.random(d.shape) < 0.4] = 0
    d[1] = 0
    d[2][d[2] > 0] = 2.0
    for depth in (d, open3d_renderer(*box_mesh((0.7, 0.5, 0.3), centre=(0.1, 0, 0)))):
        u, h = encode_depth_counts(depth)
        assert (u == encode_depth(depth)).all()
        assert (entropy_from_counts(h) == view_entropies(u)).all()


def test_png_writer_decodes_with_pillow():
    import io

    rng = np.random.default_rng(7)
    for img in (rng.integers(0, 256, (224, 224), dtype=np.uint8), np.zeros((5, 3), np.uint8)):
        with Image.open(io.BytesIO(png_bytes(img))) as im:
            assert im.mode == "L" and (np.asarray(im) == img).all()
