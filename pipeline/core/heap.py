"""The process heap: keep freed blocks for reuse instead of returning them to the kernel.

glibc's ``malloc`` serves a block above its mmap threshold (128 KiB, raised on the fly
up to the size of the last such block freed) with fresh pages from the kernel, and gives
the top of the heap back once more than twice that lies free. A training step allocates
and frees its activations, tens of MiB each at a batch of 64 views of 56², so by default
every step faults in and zero-fills fresh pages: the view classifier's fp32 step spent
7 % of its CPU time in the kernel doing so and trained 11 % fewer views/s than with the
heap kept (``benchmarks/heap.py``).
"""

from __future__ import annotations

import ctypes
import ctypes.util

#: glibc's ``mallopt`` parameters (malloc.h)
M_TRIM_THRESHOLD, M_MMAP_THRESHOLD = -1, -3
#: blocks up to this size come from the heap: glibc's upper limit for the threshold on a
#: 64-bit system (``4 * 1024 * 1024 * sizeof(long)``); larger ones stay mapped as before
MMAP_THRESHOLD = 32 << 20
#: free memory kept at the top of the heap before it is given back
TRIM_THRESHOLD = 1 << 30


def retain_freed_memory() -> bool:
    """Fix glibc's mmap threshold at 32 MiB and its trim threshold at 1 GiB for this
    process, so that freed activations are reused rather than faulted in anew.

    Changes where memory comes from, never a value. Returns whether it applied (False
    where the C library is not glibc: there it does nothing)."""
    name = ctypes.util.find_library("c")
    try:
        libc = ctypes.CDLL(name)
        mallopt = libc.mallopt
    except (OSError, AttributeError, TypeError):
        return False
    mallopt.argtypes, mallopt.restype = [ctypes.c_int, ctypes.c_int], ctypes.c_int
    return bool(mallopt(M_MMAP_THRESHOLD, MMAP_THRESHOLD)) and bool(mallopt(M_TRIM_THRESHOLD, TRIM_THRESHOLD))
