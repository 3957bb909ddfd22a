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
import sys

M_TRIM_THRESHOLD = -1  # mallopt parameters (glibc's malloc.h)
M_MMAP_THRESHOLD = -3
MMAP_THRESHOLD = 1 << 30  # [bytes] allocations above this still get their own mapping
OLD_GLIBC_MMAP_THRESHOLD = 32 << 20  # [bytes] the largest that glibc before 2.35 accepts
TRIM_THRESHOLD = (1 << 31) - 1  # [bytes] free heap top kept before any is given back (the largest int)


def keep_freed_memory() -> bool:
    """Set this process's glibc malloc to keep freed blocks up to 1 GiB for reuse (32 MiB before glibc 2.35).

    Process-wide and idempotent; call it once where a process starts (``multipark`` does in its
    entry point, so every verb and the training processes it starts have it). The mmap threshold is
    set first and the trim threshold only when it took: a trim threshold alone would switch off
    glibc's raising of the mmap threshold and fault in more, not less. Returns whether both took:
    ``False`` where the C library is not glibc (macOS, Windows, musl), which keeps its own behaviour.
    """
    if not sys.platform.startswith("linux"):
        return False
    try:
        mallopt = ctypes.CDLL(None).mallopt  # the C library this process already runs on
    except (OSError, AttributeError):
        return False
    mallopt.argtypes = [ctypes.c_int, ctypes.c_int]
    mallopt.restype = ctypes.c_int
    if not (mallopt(M_MMAP_THRESHOLD, MMAP_THRESHOLD) or mallopt(M_MMAP_THRESHOLD, OLD_GLIBC_MMAP_THRESHOLD)):
        return False
    return bool(mallopt(M_TRIM_THRESHOLD, TRIM_THRESHOLD))
