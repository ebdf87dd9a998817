"""glibc's allocator and worker threads.

glibc gives each thread that allocates its own arena, and the window-sized arrays that worker
threads allocate and free in turn are then held in several arenas at once: at 16384² the peak
resident memory of a run grew by 20-30 MB over the same run at 8192². One arena for the whole
process keeps the peak flat (the few large allocations per window do not contend).
"""

from __future__ import annotations

import ctypes
import os
import sys

_M_ARENA_MAX = -8  # glibc's mallopt parameter
_done = False


def limit_malloc_arenas(arenas: int = 1) -> bool:
    """Ask glibc for at most ``arenas`` malloc arenas (once per process).

    A no-op (False) off glibc, or when the user set ``MALLOC_ARENA_MAX`` themselves.
    """
    global _done
    if _done or not sys.platform.startswith("linux") or "MALLOC_ARENA_MAX" in os.environ:
        return False
    _done = True
    try:
        mallopt = ctypes.CDLL("libc.so.6").mallopt
    except (OSError, AttributeError):  # not glibc (musl has no mallopt)
        return False
    return bool(mallopt(_M_ARENA_MAX, int(arenas)))
