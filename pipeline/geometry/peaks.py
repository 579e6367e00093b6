"""Best views: the local maxima of an entropy map.

A peak is a connected plateau of equal values (8-connected: neighbours in
ring and azimuth, diagonals included) every cell around which is strictly
lower. Azimuth wraps around (azimuth ``n-1`` neighbours azimuth 0); rings do
not wrap (ring 0 and the last ring are not neighbours, nor are cells across a
pole). A plateau gives one peak, its cell with the lowest view index. Peaks are
sorted by entropy, highest first, ties by view index. (The MORE authors' code
did not wrap in azimuth; we do, because azimuth is periodic.)
"""

from __future__ import annotations

import numpy as np


def _neighbours(r: int, a: int, n_r: int, n_a: int):
    for dr in (-1, 0, 1):
        rr = r + dr
        if not 0 <= rr < n_r:
            continue
        for da in (-1, 0, 1):
            if dr == 0 and da == 0:
                continue
            if n_a == 1 and da != 0:
                continue
            aa = (a + da) % n_a
            if (rr, aa) != (r, a):
                yield rr, aa


def find_peaks(emap: np.ndarray, top_k: int | None = None) -> list[tuple[int, int]]:
    """(n_rings, n_azimuths) map -> list of ``(ring, azimuth)`` peaks, best first.

    ``top_k`` keeps at most that many. A constant map is one plateau: one peak.
    """
    m = np.asarray(emap, dtype=np.float64)
    if m.ndim != 2 or m.size == 0:
        raise ValueError(f"entropy map must be a non-empty 2-D array (rings x azimuths), got shape {m.shape}")
    if not np.all(np.isfinite(m)):
        raise ValueError("entropy map holds non-finite values")
    n_r, n_a = m.shape
    seen = np.zeros(m.shape, dtype=bool)
    peaks = []
    for r in range(n_r):
        for a in range(n_a):
            if seen[r, a]:
                continue
            # flood the plateau of equal values containing (r, a)
            val = m[r, a]
            stack, plateau, is_peak = [(r, a)], [], True
            seen[r, a] = True
            while stack:
                cr, ca = stack.pop()
                plateau.append((cr, ca))
                for nr, na in _neighbours(cr, ca, n_r, n_a):
                    if m[nr, na] == val:
                        if not seen[nr, na]:
                            seen[nr, na] = True
                            stack.append((nr, na))
                    elif m[nr, na] > val:
                        is_peak = False
            if is_peak:
                peaks.append(min(plateau))
    peaks.sort(key=lambda p: (-m[p], p[0] * n_a + p[1]))
    return peaks[:top_k] if top_k is not None else peaks
