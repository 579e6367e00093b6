"""Compiled kernels: numba imported and each kernel compiled on first use (cached on disk)."""

from __future__ import annotations

import functools


def lazy_njit(fn, **options):
    """A getter for ``fn`` compiled with numba (``cache=True, nogil=True``, no fast-math,
    so results equal the same arithmetic in numpy; ``options`` are added, e.g.
    ``error_model="numpy"``: a division by zero gives inf instead of raising, which lets
    numba drop a check per division): ``kernel = lazy_njit(loop)`` at import time,
    ``kernel()(*args)`` to run. numba loads only when a kernel first runs."""

    @functools.cache
    def get():
        from numba import njit

        return njit(cache=True, nogil=True, **options)(fn)

    return get
