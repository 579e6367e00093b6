"""Viewpoint entropy: Shannon entropy of an 8-bit depth image, and the entropy map."""

from __future__ import annotations

import numpy as np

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
    n = imgs.shape[0]
    flat = imgs.reshape(n, -1)
    # one bincount over all views: offset each view's values by 256 * view
    hist = np.bincount((flat + (np.arange(n, dtype=np.int64) * 256)[:, None]).ravel(),
                       minlength=256 * n).reshape(n, 256)
    return entropy_from_counts(hist)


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
