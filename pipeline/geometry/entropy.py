"""Viewpoint entropy: Shannon entropy of an 8-bit depth image, and the entropy map."""

from __future__ import annotations

import numpy as np

from ..core.jit import lazy_njit
from .rig import N_AZIMUTHS, N_RINGS


def image_entropy(image: np.ndarray) -> float:
    """Shannon entropy in bits of the 256-bin histogram of a uint8 image.

    Every pixel counts, background (0) as one more value: the number
    ``skimage.measure.shannon_entropy(image)`` gives. Range 0..8 bits.
    """
    return float(view_entropies(np.asarray(image)[None])[0])


def view_entropies(images: np.ndarray) -> np.ndarray:
    """(N, H, W) uint8 -> (N,) float64 entropy in bits of each image."""
    imgs = np.asarray(images)
    if imgs.dtype != np.uint8:
        raise TypeError(f"entropy is defined on uint8 images, got {imgs.dtype}")
    return entropy_from_counts(histograms(imgs))


def histograms(images: np.ndarray) -> np.ndarray:
    """(N, ...) uint8 -> (N, 256) int64: how many pixels of each image hold each value."""
    imgs = np.ascontiguousarray(images, np.uint8)
    flat = imgs.reshape(imgs.shape[0], -1)
    hist = np.zeros((flat.shape[0], 256), np.int64)
    _histogram_kernel()(flat, hist)
    return hist


def _histogram_loop(flat, hist):  # pragma: no cover - runs compiled
    """Four interleaved partial histograms, summed: runs of one value (the background) do
    not wait on one counter."""
    part = np.zeros((4, 256), np.int64)
    for i in range(flat.shape[0]):
        part[:] = 0
        m = flat.shape[1]
        j = 0
        while j + 4 <= m:
            part[0, flat[i, j]] += 1
            part[1, flat[i, j + 1]] += 1
            part[2, flat[i, j + 2]] += 1
            part[3, flat[i, j + 3]] += 1
            j += 4
        while j < m:
            part[0, flat[i, j]] += 1
            j += 1
        for v in range(256):
            hist[i, v] = part[0, v] + part[1, v] + part[2, v] + part[3, v]


_histogram_kernel = lazy_njit(_histogram_loop)


def entropy_from_counts(hist: np.ndarray) -> np.ndarray:
    """(N, 256) histograms -> (N,) Shannon entropy in bits (same arithmetic as view_entropies)."""
    hist = np.asarray(hist)
    p = hist / hist.sum(axis=1, keepdims=True)
    with np.errstate(divide="ignore", invalid="ignore"):
        terms = np.where(p > 0, -p * np.log2(p), 0.0)
    return terms.sum(axis=1) + 0.0


def entropy_map(entropies: np.ndarray, n_rings: int = N_RINGS, n_azimuths: int = N_AZIMUTHS) -> np.ndarray:
    """(n_views,) entropies in view order -> (n_rings, n_azimuths) map, [ring, azimuth]."""
    return np.asarray(entropies).reshape(n_rings, n_azimuths)
