"""The C allocator's settings for tensor work: freed memory kept for reuse instead of returned to the system.

glibc serves every allocation above its mmap threshold (128 KiB, raised on the fly up to 32 MiB) with a
fresh ``mmap`` and gives it back with ``munmap`` when freed, so that a training step whose activations
are tens of MiB each faults in every page of them anew, step after step. On the 2-core machine of
docs/benchmarks/allocator.md this kernel work was a quarter of a camera-mode training step. Raising
the mmap threshold and the trim threshold keeps those blocks in the heap, where the next step reuses
them: the process holds its peak memory instead of returning it between steps.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import sys

M_TRIM_THRESHOLD = -1  # mallopt parameters (glibc's malloc.h)
M_MMAP_THRESHOLD = -3
MMAP_THRESHOLD = 1 << 30  # [bytes] allocations above this still get their own mapping
TRIM_THRESHOLD = (1 << 31) - 1  # [bytes] free heap top kept before any is given back (the largest int)


def keep_freed_memory() -> bool:
    """Set this process's glibc malloc to keep freed blocks up to 1 GiB for reuse.

    Process-wide and idempotent; call it once where a process starts (``multipark`` does in its
    entry point, so every verb and the training processes it starts have it). Returns whether the
    settings took: ``False`` where the C library is not glibc (macOS, Windows, musl), which keeps
    its own allocator's behaviour.
    """
    if not sys.platform.startswith("linux"):
        return False
    try:
        libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6")
        mallopt = libc.mallopt
    except (OSError, AttributeError):
        return False
    mallopt.argtypes = [ctypes.c_int, ctypes.c_int]
    mallopt.restype = ctypes.c_int
    return bool(mallopt(M_MMAP_THRESHOLD, MMAP_THRESHOLD)) and bool(mallopt(M_TRIM_THRESHOLD, TRIM_THRESHOLD))
