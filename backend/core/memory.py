"""Keep a long-running process's memory flat under large uploads (glibc malloc tuning).

glibc serves allocations above its mmap threshold with mmap, but raises that threshold (up to
32 MiB) each time such a block is freed; afterwards the upload path's megabyte-sized buffers come
from the heap and fragment it, and RSS grows with every upload though Python frees everything.
Measured with 200 uploads of a 9 MB video through the app in one process: RSS +190 MiB by
default, +1.4 MiB with the threshold fixed. Setting it with mallopt fixes it (and turns off the
dynamic adjustment), as MALLOC_MMAP_THRESHOLD_ would.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import logging
from typing import Any

log = logging.getLogger("egocart.memory")

M_MMAP_THRESHOLD = -3  # glibc's mallopt parameter number
MMAP_THRESHOLD_BYTES = 128 * 1024  # glibc's default starting value


def _libc_function(name: str) -> Any:
    lib = ctypes.util.find_library("c")
    if not lib:
        return None
    try:
        return getattr(ctypes.CDLL(lib), name)
    except (OSError, AttributeError):
        return None


def fix_malloc_thresholds() -> bool:
    """Fix glibc's mmap threshold; False where the C library is not glibc (nothing to do)."""
    mallopt = _libc_function("mallopt")
    if mallopt is None:
        return False
    mallopt.argtypes = [ctypes.c_int, ctypes.c_int]
    mallopt.restype = ctypes.c_int
    ok = bool(mallopt(M_MMAP_THRESHOLD, MMAP_THRESHOLD_BYTES))
    if not ok:
        log.debug("mallopt(M_MMAP_THRESHOLD) refused")
    return ok


def release_free_memory() -> bool:
    """Hand the heap's free pages back to the OS (glibc malloc_trim), e.g. after a large cache
    was dropped; False where the C library has no malloc_trim."""
    trim = _libc_function("malloc_trim")
    if trim is None:
        return False
    trim.argtypes = [ctypes.c_size_t]
    trim.restype = ctypes.c_int
    trim(0)
    return True
