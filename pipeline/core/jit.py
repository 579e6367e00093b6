"""Compiled kernels: numba imported and each kernel compiled on first use (cached on disk)."""

from __future__ import annotations

import functools


def lazy_njit(fn, helpers: tuple = (), inline: tuple = (), **options):
    """A getter for ``fn`` compiled with numba (``cache=True, nogil=True``, no fast-math,
    so results equal the same arithmetic in numpy; ``options`` are added, e.g.
    ``error_model="numpy"``: a division by zero gives inf instead of raising, which lets
    numba drop a check per division): ``kernel = lazy_njit(loop)`` at import time,
    ``kernel()(*args)`` to run. numba loads only when a kernel first runs. ``helpers``: the
    plain functions ``fn`` calls, compiled first and inlined (each is rebound, compiled, in
    the module that ``fn``'s globals are, by the name ``fn`` calls it; a helper's own helpers
    come in the same list, innermost first); those also in ``inline`` are inlined where they are
    called (small ones that take arrays: a call of a compiled function counts references to
    every array it is passed, which costs more than their body)."""

    @functools.cache
    def get():
        from numba import njit

        for h in helpers:
            how = {"inline": "always"} if h in inline else {}
            compiled = h if hasattr(h, "py_func") else njit(cache=True, nogil=True, **how, **options)(h)
            for g in {id(fn.__globals__): fn.__globals__, **{id(x.__globals__): x.__globals__ for x in helpers
                                                             if hasattr(x, "__globals__")}}.values():
                if g.get(h.__name__) is h:
                    g[h.__name__] = compiled
        return njit(cache=True, nogil=True, **options)(fn)

    return get
