"""The z-buffer rasterizer against the Open3D ray cast and an independent float64 ray-plane
intersection, on real ModelNet meshes (every view, every pixel)."""

import numpy as np
import pytest

from pipeline import Rig, load_mesh, make_renderer
from pipeline.geometry.depth import encode_depth_counts
from pipeline.geometry.entropy import entropy_from_counts
from pipeline.geometry.normalize import normalize
from pipeline.geometry.raster import rasterize

from .conftest import MN10, MN40

N = 224


def ray_cast_with_ids(rig, v, f):
    """Open3D's ray cast of every pixel: (depth, triangle id or -1)."""
    import open3d as o3d

    rays = make_renderer("open3d", rig, crop=False)._rays
    scene = o3d.t.geometry.RaycastingScene()
    scene.add_triangles(o3d.core.Tensor(v.astype(np.float32)), o3d.core.Tensor(f.astype(np.uint32)))
    r = scene.cast_rays(o3d.core.Tensor(rays))
    t, pid = r["t_hit"].numpy(), r["primitive_ids"].numpy().astype(np.int64)
    hit = np.isfinite(t)
    return np.where(hit, t, 0.0), np.where(hit, pid, -1)


def exact_depth(rig, v, f, view, tri, rows, cols):
    """float64 z-depth where the rays of pixels (rows, cols) of ``view`` meet triangle ``tri``'s plane."""
    origins, dirs = rig.camera_rays()
    pose = rig.poses()[view]
    o = origins[rows, cols] @ pose[:3, :3].T + pose[:3, 3]
    d = dirs[rows, cols] @ pose[:3, :3].T
    p = v[f[tri]]                                          # (k, 3, 3)
    nrm = np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0])
    return np.einsum("ij,ij->i", nrm, p[:, 0] - o) / np.einsum("ij,ij->i", nrm, d)


def edge_distance(rig, v, f, view, tri, rows, cols):
    """Pixels from each pixel centre to the nearest edge of triangle ``tri``'s projection."""
    pose = rig.poses()[view]
    cam = (v[f[tri]] - pose[:3, 3]) @ pose[:3, :3]         # (k, 3, 3) camera frame
    x = N / 2 + rig.focal_px() * cam[..., 0] / -cam[..., 2] - 0.5
    y = N / 2 - rig.focal_px() * cam[..., 1] / -cam[..., 2] - 0.5
    best = np.full(len(rows), np.inf)
    for i in range(3):
        ax, ay, ex, ey = x[:, i], y[:, i], x[:, (i + 1) % 3] - x[:, i], y[:, (i + 1) % 3] - y[:, i]
        ll = np.maximum(ex * ex + ey * ey, 1e-300)
        s = np.clip(((cols - ax) * ex + (rows - ay) * ey) / ll, 0, 1)
        best = np.minimum(best, np.hypot(ax + s * ex - cols, ay + s * ey - rows))
    return best


@pytest.fixture(scope="module")
def meshes(modelnet10):
    files = sorted(MN10.glob("*/*/*.off"))[::3] + sorted(MN40.glob("*/*/*.off"))[::6]
    out = []
    for p in files:
        v, f = load_mesh(p)
        out.append((p.name, normalize(v, f)[0], f))
    return out


def test_raster_matches_the_ray_cast_pixel_for_pixel_but_for_ties(meshes):
    rig = Rig()
    poses = rig.poses()
    totals = dict(pixels=0, hit_miss=0, both=0, depth_beyond=0, same_tri_beyond=0)
    for name, v, f in meshes:
        a, ia = rasterize(v, f, poses, N, focal_px=rig.focal_px(), return_ids=True)
        b, ib = ray_cast_with_ids(rig, v, f)
        np.testing.assert_array_equal(a, make_renderer("raster", rig)(v, f))      # the backend is this
        hit_a, hit_b = a > 0, b > 0
        agree = (hit_a == hit_b).reshape(60, -1).mean(1)
        assert agree.min() >= 0.999, (name, agree.min())
        totals["pixels"] += a.size
        for view in range(60):
            # every pixel the raster shows: its depth is the exact float64 intersection with its triangle
            rows, cols = np.nonzero(hit_a[view])
            want = exact_depth(rig, v, f, view, ia[view, rows, cols], rows, cols)
            np.testing.assert_allclose(a[view, rows, cols], want, rtol=0, atol=1e-6, err_msg=name)
            # hit in one, missed in the other: the pixel centre is on an edge of the triangle hit
            rows, cols = np.nonzero(hit_a[view] != hit_b[view])
            if len(rows):
                tri = np.where(hit_a[view, rows, cols], ia[view, rows, cols], ib[view, rows, cols])
                assert edge_distance(rig, v, f, view, tri, rows, cols).max() < 1e-3, (name, view)
                totals["hit_miss"] += len(rows)
            # both hit but more than 1e-5 apart: the ray cast's own float32 error on the same
            # triangle, or a tie (pixel on an edge, or two triangles at the same depth there)
            both = hit_a[view] & hit_b[view]
            totals["both"] += int(both.sum())
            rows, cols = np.nonzero(both & (np.abs(a[view] - b[view]) > 1e-5))
            if len(rows):
                totals["depth_beyond"] += len(rows)
                ta, tb = ia[view, rows, cols], ib[view, rows, cols]
                same = ta == tb
                totals["same_tri_beyond"] += int(same.sum())
                other = ~same
                if other.any():
                    r, c = rows[other], cols[other]
                    da = exact_depth(rig, v, f, view, ta[other], r, c)
                    db = exact_depth(rig, v, f, view, tb[other], r, c)
                    on_edge = np.minimum(edge_distance(rig, v, f, view, ta[other], r, c),
                                         edge_distance(rig, v, f, view, tb[other], r, c)) < 1e-3
                    assert np.all(on_edge | (da <= db + 1e-4)), (name, view)   # never behind the ray cast's
    assert totals["hit_miss"] <= 1e-5 * totals["pixels"]
    assert totals["depth_beyond"] <= 1e-4 * totals["both"]
    print(totals)


def test_entropies_agree_where_the_encoding_is_well_conditioned(meshes):
    rig = Rig()
    raster, cast = make_renderer("raster", rig), make_renderer("open3d", rig)
    diffs, ranges = [], []
    for _, v, f in meshes:
        a, b = raster(v, f), cast(v, f)
        ea = entropy_from_counts(encode_depth_counts(a)[1])
        eb = entropy_from_counts(encode_depth_counts(b)[1])
        diffs += list(np.abs(ea - eb))
        ranges += [np.ptp(x[x > 0]) if (x > 0).any() else 0.0 for x in b]
    diffs, ranges = np.array(diffs), np.array(ranges)
    assert np.mean(diffs <= 1e-3) >= 0.999
    # a view whose hits span (almost) one depth maps float32 noise onto 1..255: ill-conditioned
    well = ranges > 1e-3
    assert diffs[well].max() < 0.01 and np.mean(diffs[well] <= 1e-3) >= 0.999


def test_orthographic_raster_matches_the_ray_cast(meshes):
    rig = Rig(projection="orthographic")
    raster, cast = make_renderer("raster", rig), make_renderer("open3d", rig)
    for name, v, f in meshes[::4]:
        a, b = raster(v, f), cast(v, f)
        assert ((a > 0) == (b > 0)).reshape(60, -1).mean(1).min() >= 0.999, name
        both = (a > 0) & (b > 0)
        assert np.mean(np.abs(a - b)[both] <= 1e-5) >= 0.9999, name
