"""Normalization, voxelization and the camera rig."""

import numpy as np
import pytest

from pipeline import Rig, load_mesh, normalize, view_index, voxelize
from pipeline.geometry.rig import ring_azimuth
from pipeline.geometry.voxelize import surface_voxels, triangle_box_overlap

from .conftest import box_mesh, sample_files


# ---------------------------------------------------------------- normalize
def test_normalize_centres_bbox_and_scales_largest_extent_to_one():
    v, f = box_mesh((4.0, 2.0, 1.0), centre=(10, -3, 7))
    n, t = normalize(v, f)
    np.testing.assert_allclose(n.min(0), [-0.5, -0.25, -0.125])
    np.testing.assert_allclose(n.max(0), [0.5, 0.25, 0.125])
    homog = np.c_[v, np.ones(len(v))] @ t.T
    np.testing.assert_allclose(homog[:, :3], n)


def test_normalize_ignores_unused_vertices():
    v, f = box_mesh((1.0, 1.0, 1.0))
    v_extra = np.vstack([v, [[100.0, 100.0, 100.0], [-50, 0, 0]]])
    n, _ = normalize(v_extra, f)
    np.testing.assert_allclose(n[: len(v)], normalize(v, f)[0])


def test_normalize_is_idempotent_on_real_meshes(modelnet10):
    for p in sample_files(every=7):
        v, f = load_mesh(p)
        n1, _ = normalize(v, f)
        n2, t2 = normalize(n1, f)
        np.testing.assert_allclose(n2, n1, atol=1e-12)
        np.testing.assert_allclose(t2, np.eye(4), atol=1e-12)
        used = n1[np.unique(f)]
        assert np.isclose((used.max(0) - used.min(0)).max(), 1.0)
        np.testing.assert_allclose((used.max(0) + used.min(0)) / 2, 0, atol=1e-12)


def test_enclosing_circle_is_the_smallest_that_holds_every_point():
    from itertools import combinations

    from pipeline.geometry.normalize import enclosing_circle

    rng = np.random.default_rng(5)
    for n in (1, 2, 3, 7, 40):
        pts = rng.normal(size=(n, 2))
        cx, cy, r = enclosing_circle(pts)
        assert np.linalg.norm(pts - [cx, cy], axis=1).max() <= r * (1 + 1e-9) + 1e-12
        # brute force: the smallest circle holding all points is on 2 or 3 of them
        best = np.inf
        for k in (2, 3):
            for q in combinations(pts, k):
                q = np.array(q)
                if k == 2:
                    c = q.mean(0)
                else:
                    a = 2 * np.array([q[1] - q[0], q[2] - q[0]])
                    if abs(np.linalg.det(a)) < 1e-12:
                        continue
                    c = np.linalg.solve(a, [q[1] @ q[1] - q[0] @ q[0], q[2] @ q[2] - q[0] @ q[0]])
                rr = np.linalg.norm(pts - c, axis=1).max()
                best = min(best, rr)
        assert r == pytest.approx(best if n > 1 else 0.0, rel=1e-9, abs=1e-12)
    np.testing.assert_allclose(enclosing_circle([[0, 0], [1, 0], [2, 0]]), (1, 0, 1))   # collinear


def test_yaw_normalization_commutes_with_turns_about_z(modelnet10):
    """normalize(turn(mesh)) == turn(normalize(mesh)) for any angle: the scale under rotation
    stays; the cube mode changes it unless the turn is a multiple of 90 degrees."""
    from pipeline.learn.pose import rotate_z

    for p in sample_files(every=9):
        v, f = load_mesh(p)
        base, _ = normalize(v, f, "yaw")
        used = base[np.unique(f)]
        assert np.isclose(max(np.ptp(used[:, 2]), 2 * np.linalg.norm(used[:, :2], axis=1).max()), 1.0)
        assert (np.abs(used) <= 0.5 + 1e-9).all()
        for deg in (37.0, 90.0, 200.0):
            np.testing.assert_allclose(normalize(rotate_z(v, deg), f, "yaw")[0], rotate_z(base, deg), atol=1e-9)
        cube, _ = normalize(v, f)
        np.testing.assert_allclose(normalize(rotate_z(v, 90.0), f)[0], rotate_z(cube, 90.0), atol=1e-9)
    with pytest.raises(ValueError, match="unknown normalization"):
        normalize(v, f, "sphere")


# ---------------------------------------------------------------- voxelize
def test_grid_shape_and_empty_padding():
    v, f = normalize(*box_mesh())[0], box_mesh()[1]
    g = voxelize(v, f)
    assert g.shape == (56, 56, 56) and g.dtype == bool
    inner = np.zeros_like(g)
    inner[3:53, 3:53, 3:53] = True
    assert not g[~inner].any()
    assert g[3:53, 3:53, 3:53].any()


def test_centred_box_voxelizes_symmetrically_along_its_axes():
    v, f = box_mesh((1.0, 0.62, 0.3))
    g = voxelize(v, f)
    for axis in range(3):
        assert (g == np.flip(g, axis=axis)).all(), f"not symmetric along axis {axis}"
    # x spans the cube: the faces at x=+-0.5 fill voxel layers 0 and 49 (3 and 52 padded)
    assert g[3].sum() > 0 and g[52].sum() > 0 and g[2].sum() == 0


def test_axis_convention_i_is_x_j_is_y_k_is_z():
    # a thin slab high up in z, spread in x: occupies large k, all i
    v, f = box_mesh((1.0, 0.1, 0.1), centre=(0, 0, 0.3))
    g = surface_voxels(v, f)
    i, j, k = np.nonzero(g)
    assert i.min() == 0 and i.max() == 49
    assert (k.min(), k.max(), j.min(), j.max()) == (37, 42, 22, 27)


def test_long_thin_triangle_does_not_vanish():
    # a needle from corner to corner, far thinner than a voxel
    v = np.array([[-0.5, -0.5, -0.5], [0.5, 0.5, 0.5], [0.5, 0.5, 0.5 - 1e-5]])
    g = surface_voxels(v, np.array([[0, 1, 2]]))
    assert all(g[i, i, i] for i in range(50))


def test_degenerate_triangle_voxelizes_as_its_segment():
    v = np.array([[-0.4, 0.0, 0.0], [0.4, 0.0, 0.0], [0.0, 0.0, 0.0]])
    g = surface_voxels(v, np.array([[0, 1, 2]]))
    i, j, k = np.nonzero(g)
    assert set(i) == set(range(4, 46))  # ends on voxel boundaries touch both sides
    assert set(j) <= {24, 25} and set(k) <= {24, 25}


def test_solid_fill_fills_the_inside():
    v, f = box_mesh((0.8, 0.8, 0.8))
    surf = voxelize(v, f)
    solid = voxelize(v, f, fill=True)
    assert surf[28, 28, 28] == 0 and solid[28, 28, 28] == 1
    assert (solid >= surf).all()


def test_overlap_test_against_dense_sampling():
    """No false negatives (voxels holding surface samples are marked) and no
    voxel marked far from the triangle."""
    rng = np.random.default_rng(0)
    for _ in range(20):
        v = rng.uniform(-0.5, 0.5, (3, 3))
        g = surface_voxels(v, np.array([[0, 1, 2]]))
        a, b = rng.random((2, 20000))
        flip = a + b > 1
        a[flip], b[flip] = 1 - a[flip], 1 - b[flip]
        pts = v[0] + a[:, None] * (v[1] - v[0]) + b[:, None] * (v[2] - v[0])
        idx = np.clip(np.floor((pts + 0.5) * 50).astype(int), 0, 49)
        assert g[tuple(idx.T)].all()
        centres = (np.argwhere(g) + 0.5) / 50 - 0.5
        # every marked voxel centre lies within half a voxel diagonal of the triangle plane
        n = np.cross(v[1] - v[0], v[2] - v[0])
        n /= np.linalg.norm(n)
        assert np.abs((centres - v[0]) @ n).max() <= np.sqrt(3) / 2 / 50 + 1e-9


def test_triangle_box_overlap_simple_cases():
    tri = np.array([[[-2, -2, 0.0], [2, -2, 0], [0, 2, 0]],  # cuts through the box
                    [[-2, -2, 0.6], [2, -2, 0.6], [0, 2, 0.6]],  # above it
                    [[0.5, 0.5, 0.5], [3, 3, 3], [3, 3, 4]]])  # touches a corner
    assert triangle_box_overlap(tri, 0.5).tolist() == [True, False, True]


def test_agrees_with_open3d_on_real_meshes(modelnet10):
    import open3d as o3d

    for p in sample_files(every=6):
        v, f = load_mesh(p)
        v, _ = normalize(v, f)
        ours = surface_voxels(v, f)
        m = o3d.geometry.TriangleMesh(o3d.utility.Vector3dVector(v), o3d.utility.Vector3iVector(f.astype(np.int32)))
        vg = o3d.geometry.VoxelGrid.create_from_triangle_mesh_within_bounds(
            m, 1 / 50, np.full(3, -0.5), np.full(3, 0.5))
        idx = np.array([x.grid_index for x in vg.get_voxels()])
        theirs = np.zeros((51, 51, 51), bool)
        theirs[tuple(idx.T)] = True
        theirs = theirs[:50, :50, :50]
        # Open3D marks a subset: it drops some faces lying exactly on the cube's
        # boundary planes (rounding), which the tolerance here keeps.
        assert not (theirs & ~ours).any(), p.name
        extra = np.argwhere(ours & ~theirs)
        assert len(extra) <= 0.3 * ours.sum(), p.name
        on_boundary = (extra == 0) | (extra == 49)
        assert on_boundary.any(axis=1).mean() >= 0.9 if len(extra) else True, p.name


def test_large_real_mesh(modelnet10):
    p = modelnet10 / "chair" / "train" / "chair_0648.off"
    v, f = load_mesh(p)
    assert len(f) > 40000
    g = voxelize(*(normalize(v, f)[0], f))
    assert 1000 < g.sum() < 50 ** 3 / 4


# ---------------------------------------------------------------- rig
def test_rig_positions_follow_the_convention():
    rig = Rig()
    pos = rig.positions()
    assert pos.shape == (60, 3)
    np.testing.assert_allclose(np.linalg.norm(pos, axis=1), rig.distance)
    for ring in range(5):
        for az in range(12):
            p = pos[view_index(ring, az)]
            polar = np.degrees(np.arccos(p[2] / rig.distance))
            azim = np.degrees(np.arctan2(p[1], p[0])) % 360
            assert np.isclose(polar, 30 * (ring + 1))
            assert np.isclose(azim, 30 * az) or np.isclose(azim, 360) and az == 0
    # ring 0 above (+z), azimuth 3 at +y (counter-clockwise from +x)
    assert pos[view_index(0, 0), 2] > 0 and pos[view_index(4, 0), 2] < 0
    assert pos[view_index(2, 3), 1] > 1.99
    assert ring_azimuth(37) == (3, 1)


def test_poses_look_at_origin_with_up_towards_plus_z():
    rig = Rig()
    for pose in rig.poses():
        r = pose[:3, :3]
        np.testing.assert_allclose(r.T @ r, np.eye(3), atol=1e-12)
        assert np.isclose(np.linalg.det(r), 1)
        fwd = -r[:, 2]
        np.testing.assert_allclose(fwd, -pose[:3, 3] / np.linalg.norm(pose[:3, 3]), atol=1e-12)
        assert r[2, 1] > 0  # camera up has a positive world-z component
        assert abs(r[2, 0]) < 1e-12  # camera right is horizontal


def test_unit_cube_never_clips():
    for rig in (Rig(), Rig(projection="orthographic")):
        corners = np.array(np.meshgrid(*[[-0.5, 0.5]] * 3)).reshape(3, -1).T
        for pose in rig.poses():
            cam = (corners - pose[:3, 3]) @ pose[:3, :3]
            if rig.projection == "perspective":
                u = cam[:, :2] / -cam[:, 2:3] * rig.focal_px()
            else:
                u = cam[:, :2] / rig.ortho_half_extent * rig.image_size / 2
            assert np.abs(u).max() < rig.image_size / 2
            assert (-cam[:, 2] > rig.near).all() and (-cam[:, 2] < rig.far).all()


@pytest.mark.parametrize("kwargs", [dict(distance=0.5), dict(yfov_deg=20), dict(projection="fisheye"),
                                    dict(projection="orthographic", ortho_half_extent=0.5)])
def test_rig_rejects_settings_that_clip(kwargs):
    with pytest.raises(ValueError):
        Rig(**kwargs)
