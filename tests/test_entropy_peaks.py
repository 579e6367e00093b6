import numpy as np
import pytest
import scipy.stats
from skimage.measure import shannon_entropy

from pipeline import encode_depth, entropy_map, find_peaks, image_entropy, view_entropies
from pipeline.geometry.depth import png_bytes, png_decode


# ---------------------------------------------------------------- 8-bit encoding
def test_encoding_background_nearest_farthest():
    d = np.array([[[0.0, 1.0, 1.5], [2.0, 0.0, 1.25]]], dtype=np.float32)
    u = encode_depth(d)
    assert u.dtype == np.uint8
    assert u[0, 0, 0] == 0 and u[0, 1, 1] == 0  # background
    assert u[0, 0, 1] == 255 and u[0, 1, 0] == 1  # nearest, farthest
    assert u[0, 0, 2] == 1 + round(254 * 0.5)
    assert u[0, 1, 2] == 1 + round(254 * 0.75)


def test_each_view_uses_its_own_range_and_flat_views_are_255():
    d = np.zeros((3, 4, 4), np.float32)
    d[0, :2] = 1.0
    d[0, 2:] = 3.0
    d[1, :2] = 10.0
    d[1, 2:] = 11.0
    d[2, 1:3] = 7.0
    u = encode_depth(d)
    assert (u[0, :2] == 255).all() and (u[0, 2:] == 1).all()
    assert (u[1] == u[0]).all()
    assert set(np.unique(u[2])) == {0, 255}
    assert (encode_depth(np.zeros((2, 5, 5))) == 0).all()


def test_png_round_trip():
    u = np.random.default_rng(0).integers(0, 256, (224, 224), dtype=np.uint8)
    b = png_bytes(u)
    assert b[:8] == b"\x89PNG\r\n\x1a\n"
    assert (png_decode(b) == u).all()
    assert png_bytes(u) == b


# ---------------------------------------------------------------- entropy
def test_entropy_matches_skimage_and_scipy():
    rng = np.random.default_rng(1)
    for _ in range(10):
        img = rng.integers(0, rng.integers(1, 256), (64, 48)).astype(np.uint8)
        img[rng.random(img.shape) < 0.5] = 0
        h = image_entropy(img)
        assert np.isclose(h, shannon_entropy(img))
        counts = np.unique(img, return_counts=True)[1]
        assert np.isclose(h, scipy.stats.entropy(counts, base=2))


def test_entropy_bounds_and_cases():
    assert image_entropy(np.zeros((10, 10), np.uint8)) == 0.0
    half = np.zeros((10, 10), np.uint8)
    half[:5] = 200
    assert np.isclose(image_entropy(half), 1.0)
    allv = np.arange(256, dtype=np.uint8).reshape(16, 16)
    assert np.isclose(image_entropy(allv), 8.0)
    with pytest.raises(TypeError):
        view_entropies(np.zeros((1, 4, 4), np.float32))


def test_view_entropies_are_per_view():
    rng = np.random.default_rng(2)
    imgs = rng.integers(0, 256, (5, 30, 30)).astype(np.uint8)
    imgs[1] = 0
    e = view_entropies(imgs)
    assert e.shape == (5,)
    assert e[1] == 0
    for i in range(5):
        assert np.isclose(e[i], shannon_entropy(imgs[i]))
    assert entropy_map(np.arange(60)).shape == (5, 12)
    assert entropy_map(np.arange(60))[2, 3] == 12 * 2 + 3


# ---------------------------------------------------------------- peaks
def test_single_peak():
    m = np.zeros((5, 12))
    m[2, 5] = 3
    assert find_peaks(m) == [(2, 5)]


def test_peaks_wrap_around_in_azimuth():
    m = np.zeros((5, 12))
    m[1, 11] = 2.0
    m[1, 0] = 1.0  # neighbour across the seam: not a peak
    assert find_peaks(m) == [(1, 11)]
    m[1, 0] = 2.5
    assert find_peaks(m) == [(1, 0)]


def test_no_wrap_across_the_poles():
    m = np.zeros((5, 12))
    m[0, 0] = 2.0
    m[4, 0] = 1.0  # ring 0 and ring 4 are not neighbours
    assert find_peaks(m) == [(0, 0), (4, 0)]
    m = np.zeros((5, 12))
    m[0, 0], m[0, 6] = 2.0, 1.0  # opposite azimuths on ring 0 are not neighbours either
    assert find_peaks(m) == [(0, 0), (0, 6)]


def test_plateau_gives_one_peak_and_sorting():
    m = np.zeros((5, 12))
    m[3, 4:7] = 5.0  # plateau
    m[0, 11] = m[1, 0] = 4.0  # diagonal plateau across the seam
    m[2, 9] = 6.0
    assert find_peaks(m) == [(2, 9), (3, 4), (0, 11)]
    assert find_peaks(m, top_k=2) == [(2, 9), (3, 4)]
    assert find_peaks(np.ones((5, 12))) == [(0, 0)]


def test_shoulder_is_not_a_peak():
    m = np.zeros((5, 12))
    m[2, 2:5] = [1.0, 2.0, 2.0]
    m[2, 5] = 3.0
    assert find_peaks(m) == [(2, 5)]


def test_peaks_are_local_maxima_of_random_maps():
    rng = np.random.default_rng(3)
    for _ in range(50):
        m = rng.random((5, 12))
        peaks = find_peaks(m)
        assert peaks and peaks[0] == np.unravel_index(m.argmax(), m.shape)
        for r, a in peaks:
            for dr in (-1, 0, 1):
                for da in (-1, 0, 1):
                    if (dr or da) and 0 <= r + dr < 5:
                        assert m[r + dr, (a + da) % 12] < m[r, a]
        vals = [m[p] for p in peaks]
        assert vals == sorted(vals, reverse=True)


def test_every_local_maximum_of_a_random_map_is_found():
    """Against a brute-force definition: with distinct values, a peak is a cell above its 8
    neighbours (azimuth wrapping, rings not); the finder must return exactly those."""
    rng = np.random.default_rng(11)
    for _ in range(200):
        m = rng.random((5, 12))
        padded = np.pad(m, ((1, 1), (0, 0)), constant_values=-np.inf)
        is_max = np.ones((5, 12), bool)
        for dr in (-1, 0, 1):
            for da in (-1, 0, 1):
                if dr or da:
                    is_max &= m > np.roll(padded, (-dr, -da), axis=(0, 1))[1:-1]
        expected = sorted(zip(*np.nonzero(is_max)), key=lambda p: -m[p])
        assert find_peaks(m) == [(int(r), int(a)) for r, a in expected]
    # with plateaus (few distinct values) every peak is still a strict local maximum of its plateau
    for _ in range(100):
        m = rng.integers(0, 4, (5, 12)).astype(float)
        for r, a in find_peaks(m):
            assert m[r, a] == max(m[max(r - 1, 0):r + 2, [(a - 1) % 12, a, (a + 1) % 12]].ravel())
