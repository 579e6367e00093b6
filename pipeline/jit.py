"""Compiled kernels: numba imported and each kernel compiled on first use (cached on disk)."""

from __future__ import annotations

import functools


def lazy_njit(fn):
    """A getter for ``fn`` compiled with numba (``cache=True, nogil=True``, no fast-math,
    so results equal the same arithmetic in numpy): ``kernel = lazy_njit(loop)`` at
    import time, ``kernel()(*args)`` to run. numba loads only when a kernel first runs."""

    @functools.cache
    def get():
        from numba import njit

        return njit(cache=True, nogil=True)(fn)

    return get
