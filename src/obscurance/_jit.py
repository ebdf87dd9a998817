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

Where the compiled kernels are kept: a locator put first in numba's list points every kernel
of this package at the folder :func:`obscurance.kernel_cache.cache_location` chose (keyed by
the package version and all kernel modules' sources), or compiles them in memory when no
folder is writable; saving to a folder that fails (a full disk) keeps the compiled kernel
in memory. A listener on numba's ``numba:compile`` event (sent only when a kernel is not in
the cache) prints the one-line notice of :func:`obscurance.kernel_cache.notify_compiling`.
"""

from __future__ import annotations

import gc
import os
import sys
from pathlib import Path

from . import kernel_cache

_COLLECTING = gc.isenabled()
gc.disable()
try:
    import numba
    from numba import njit, prange

    try:
        from numba.core.registry import cpu_target
    except ImportError:  # pragma: no cover - numba moved it: it sets itself up as usual
        cpu_target = None  # type: ignore[assignment]
except BaseException:
    if _COLLECTING:
        gc.enable()
    raise

__all__ = ["njit", "numba", "prange"]

_PACKAGE = Path(__file__).resolve().parent


def _install_cache_locator() -> None:
    """Put :class:`_KeyedLocator` first in numba's locators, and guard its saves."""
    from numba.core import caching

    impl = getattr(caching, "CacheImpl", None) or caching._CacheImpl  # type: ignore[attr-defined]  # numba < 0.62
    location = kernel_cache.cache_location()
    source_stamp = kernel_cache.cache_key()

    class _KeyedLocator(caching._SourceFileBackedLocatorMixin, caching._CacheLocator):
        """This package's kernels: cached in the key's folder (one subfolder per package
        folder), stamped with the key; in memory when there is no folder."""

        def __init__(self, py_func, py_file: str, relative: Path) -> None:
            self._py_file = py_file
            self._lineno = py_func.__code__.co_firstlineno
            folder = location.folder
            self._in_memory = folder is None
            # numba's own version apart: its index holds one version's code at a time
            self._cache_path = str((folder or Path(os.devnull)) / f"numba-{numba.__version__}"
                                   / relative)

        def get_cache_path(self) -> str:
            return self._cache_path

        def get_source_stamp(self) -> str:
            return source_stamp

        def ensure_cache_path(self) -> None:
            if self._in_memory:
                raise OSError("compiled in memory")
            super().ensure_cache_path()

        @classmethod
        def from_function(cls, py_func, py_file):  # noqa: ANN206 - numba's signature
            try:
                relative = Path(py_file).resolve().parent.relative_to(_PACKAGE)
            except (OSError, ValueError):  # not one of ours: numba's own locators
                return None
            return cls(py_func, py_file, relative)

    impl._locator_classes.insert(0, _KeyedLocator)
    saving = caching.Cache.save_overload
    loading = caching.Cache.load_overload

    def save_overload(self, sig, data):  # noqa: ANN001, ANN202 - numba's signature
        if not isinstance(getattr(self._impl, "locator", None), _KeyedLocator):
            return saving(self, sig, data)
        if self._impl.locator._in_memory:
            return None
        try:
            return saving(self, sig, data)
        except OSError:  # the folder went away or filled up: the kernel stays in memory
            return None

    def load_overload(self, sig, target_context):  # noqa: ANN001, ANN202
        locator = getattr(self._impl, "locator", None)
        if isinstance(locator, _KeyedLocator) and locator._in_memory:
            return None
        return loading(self, sig, target_context)

    caching.Cache.save_overload = save_overload  # type: ignore[method-assign]
    caching.Cache.load_overload = load_overload  # type: ignore[method-assign]


def _install_compile_notice() -> None:
    """The notice when one of this package's kernels compiles (not when it loads)."""
    from numba.core import event

    class _CompileNotice(event.Listener):
        def on_start(self, event: event.Event) -> None:
            dispatcher = (event.data or {}).get("dispatcher")
            module = getattr(getattr(dispatcher, "py_func", None), "__module__", "") or ""
            if module.startswith(f"{__package__}."):
                kernel_cache.notify_compiling()

        def on_end(self, event: event.Event) -> None:
            pass

    event.register("numba:compile", _CompileNotice())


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
    try:
        _install_cache_locator()
        _install_compile_notice()
    except (ImportError, AttributeError, TypeError):  # pragma: no cover - numba changed
        pass  # its own locators (next to the sources, or its per-user folder) and no notice
    _set_up_without_blas_probe()
finally:
    if gc.get_freeze_count():  # the process froze its start-up: numba's objects too
        gc.freeze()
    if _COLLECTING:
        gc.enable()
