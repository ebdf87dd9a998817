"""numba for our kernels, loaded without its BLAS probe.

When numba first sets up its compilation context it imports ``numba.np.arraymath``, which
probes for BLAS by importing ``scipy.linalg.cython_blas``, and so all of ``scipy.linalg``:
0.2-0.4 s of every command's start-up and 13 MB of its resident memory (measured on this
project's machine), to learn whether a few helpers (``np.correlate``, ``np.convolve``) may
call BLAS, which no kernel of ours uses. Every kernel module imports numba through here: the
context is set up once with ``scipy.linalg.cython_blas`` marked as not importable (an import
of it then fails at once, before its parents load), so the probe records no BLAS; then the
mark is removed (``np.dot``/``np.linalg`` in compiled code would look again and find scipy;
the calibration's fits import scipy.linalg as usual). If numba's set-up fails that way, it
is done again the ordinary way.

numba's import and set-up create about 10^5 objects that live as long as the process, and
almost no garbage (a few hundred objects): the cyclic garbage collector is off while they
are made, since each collection would traverse them all. A process that has frozen its
start-up objects (``gc.freeze()``, as the command line does) has numba's frozen too, so
that later collections skip them; any other process is left as it was. Collections during a
horizon command took 75-105 ms before, 18-28 ms after (``gc.callbacks``).
"""

from __future__ import annotations

import gc
import sys

_COLLECTING = gc.isenabled()
gc.disable()
try:
    import numba
    from numba import njit, prange

    try:
        from numba.core.registry import cpu_target
    except ImportError:  # pragma: no cover - numba moved it: it sets itself up as usual
        cpu_target = None
except BaseException:
    if _COLLECTING:
        gc.enable()
    raise

__all__ = ["njit", "numba", "prange"]


def _set_up_without_blas_probe() -> None:
    hidden = "scipy.linalg.cython_blas"
    if cpu_target is None or hidden in sys.modules:  # the probe costs nothing more
        return
    sys.modules[hidden] = None  # type: ignore[assignment]  # ``import`` raises ImportError
    try:
        cpu_target.target_context.refresh()
        done = True
    except Exception:  # noqa: BLE001 - numba changed: set up as usual below
        done = False
    finally:
        if sys.modules.get(hidden, 0) is None:
            del sys.modules[hidden]
    if not done:
        cpu_target.target_context.refresh()


try:
    _set_up_without_blas_probe()
finally:
    if gc.get_freeze_count():  # the process froze its start-up: numba's objects too
        gc.freeze()
    if _COLLECTING:
        gc.enable()
