"""Both depth backends: conventions, analytic shapes, agreement on real meshes."""

import numpy as np
import pytest
import trimesh

from pipeline import Rig, load_mesh, make_renderer, normalize, view_index

from .conftest import box_mesh, sample_files

BACKENDS = ["open3d", "pyrender"]


@pytest.fixture(scope="module", params=["perspective", "orthographic"])
def renderers(request):
    rig = Rig(projection=request.param)
    return rig, {name: make_renderer(name, rig) for name in BACKENDS}


def test_sphere_is_a_disk_of_the_predicted_radius_at_every_view(renderers):
    rig, rs = renderers
    R = 0.45
    s = trimesh.creation.icosphere(subdivisions=5, radius=R)
    for name, r in rs.items():
        d = r(s.vertices, s.faces)
        assert d.shape == (60, 224, 224) and d.dtype == np.float32
        if rig.projection == "perspective":
            radius_px = rig.focal_px() * np.tan(np.arcsin(R / rig.distance))
        else:
            radius_px = R / rig.ortho_half_extent * rig.image_size / 2
        area = (d > 0).sum(axis=(1, 2))
        np.testing.assert_allclose(area, np.pi * radius_px ** 2, rtol=0.02, err_msg=name)
        yy, xx = np.nonzero(d[0] > 0)
        assert abs(yy.mean() - 111.5) < 0.5 and abs(xx.mean() - 111.5) < 0.5
        # nearest point of the sphere is at distance - R along the axis
        np.testing.assert_allclose(d[d > 0].min(), rig.distance - R, atol=2e-3, err_msg=name)


@pytest.mark.parametrize("name", BACKENDS)
def test_row_zero_is_up_and_column_zero_is_left(renderers, name):
    rig, rs = renderers
    # a small cube high in +z and towards +y
    v, f = box_mesh((0.2, 0.2, 0.2), centre=(0, 0.3, 0.3))
    d = rs[name](v, f)[view_index(2, 0)]  # ring 2 looks horizontally from +x at the origin
    rows, cols = np.nonzero(d > 0)
    assert rows.mean() < 112, "+z must appear in the upper half of the image"
    assert cols.mean() > 112, "seen from +x with +z up, +y lies to the right"


@pytest.mark.parametrize("name", BACKENDS)
def test_mirror_symmetric_shape_views_a_and_a_plus_6_mirror(renderers, name):
    rig, rs = renderers
    # symmetric under x -> -x, asymmetric otherwise
    parts = [box_mesh((0.8, 0.3, 0.3)), box_mesh((0.2, 0.2, 0.5), centre=(0, 0.2, 0.2))]
    v = np.vstack([parts[0][0], parts[1][0]])
    f = np.vstack([parts[0][1], parts[1][1] + len(parts[0][0])])
    d = rs[name](v, f)
    for ring in range(5):
        a = d[view_index(ring, 0)]  # from +x
        b = d[view_index(ring, 6)]  # from -x
        agree = ((a > 0) == (b[:, ::-1] > 0)).mean()
        assert agree > 0.998, (ring, agree)
        both = (a > 0) & (b[:, ::-1] > 0)
        assert np.median(np.abs(a - b[:, ::-1])[both]) < 1e-3


def test_depth_is_z_depth_not_ray_length(renderers):
    rig, rs = renderers
    # a large square facing the ring-2/azimuth-0 camera: constant z-depth
    v = np.array([[0.3, -0.5, -0.5], [0.3, 0.5, -0.5], [0.3, 0.5, 0.5], [0.3, -0.5, 0.5]])
    f = np.array([[0, 1, 2], [0, 2, 3]])
    for name, r in rs.items():
        d = r(v, f)[view_index(2, 0)]
        np.testing.assert_allclose(d[d > 0], rig.distance - 0.3, atol=1e-4, err_msg=name)


def test_backends_agree_on_real_meshes(modelnet10, renderers):
    rig, rs = renderers
    for p in sample_files(every=8):
        v, f = load_mesh(p)
        v, _ = normalize(v, f)
        a, b = rs["pyrender"](v, f), rs["open3d"](v, f)
        ha, hb = a > 0, b > 0
        assert (ha == hb).mean() >= 0.99, p.name
        assert (ha != hb).sum() / (ha | hb).sum() < 0.06, p.name
        diff = np.abs(a - b)[ha & hb]
        assert np.median(diff) < 5e-3, p.name
        assert (diff < 2e-2).mean() > 0.95, p.name


@pytest.mark.parametrize("name", BACKENDS)
def test_every_view_sees_a_marker_where_an_independent_projection_puts_it(name):
    """Ring order, azimuth direction and image orientation of all 60 views, against a pinhole
    projection written here from the convention's words (not through ``Rig.poses``)."""
    rig = Rig()
    p = np.array([0.3, 0.12, 0.22])
    v, f = box_mesh((0.05, 0.05, 0.05), centre=p)
    depth = make_renderer(name, rig)(v, f)
    fpx = 112 / np.tan(np.radians(30))
    for ring in range(5):
        for az in range(12):
            th, ph = np.radians(30 * (ring + 1)), np.radians(30 * az)   # from +Z; from +X counter-clockwise
            cam = 2.0 * np.array([np.sin(th) * np.cos(ph), np.sin(th) * np.sin(ph), np.cos(th)])
            fwd = -cam / np.linalg.norm(cam)
            right = np.cross(fwd, [0, 0, 1.0])
            right /= np.linalg.norm(right)
            up = np.cross(right, fwd)
            x, y, z = (p - cam) @ right, (p - cam) @ up, (p - cam) @ fwd
            col, row = 112 + fpx * x / z - 0.5, 112 - fpx * y / z - 0.5     # pixel centres at +0.5
            d = depth[12 * ring + az]
            rows, cols = np.nonzero(d > 0)
            assert len(rows) >= 9, (ring, az)
            assert abs(rows.mean() - row) < 1.0 and abs(cols.mean() - col) < 1.0, (name, ring, az, row, col)
            assert abs(d[d > 0].min() - z) < 0.045, (name, ring, az)
