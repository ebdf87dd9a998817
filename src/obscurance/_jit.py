"""numba for our kernels: imported lean, set up only when something compiles.

A run whose kernels are cached needs little of numba: its dispatchers, the machine-code
loader (the target context's JIT and the runtime's symbols) and ``typeof`` for the
arguments. What numba does beyond that at start-up is skipped or put off until a kernel
compiles (CPU times measured on this project's machine; docs/performance.md has a warm
run's whole figures):

* **Its compilation context.** numba fills its typing and lowering registries (``refresh``:
  importing ``numba.np.arraymath``, ``numba.typed``, ``numba.np.random`` and dozens more,
  about 0.17 s and 45 MB) before it compiles and, by default, before it loads a cached kernel too,
  which needs none of them: the registries add only the hash secrets' symbols to what cached
  code can link to (checked for numba 0.68: every other ``llvmlite.binding.add_symbol``
  comes from the target context, the runtime or modules ``import numba`` loads). Here a
  kernel of this package loads from the cache after initialising only the runtime
  (``rtsys.initialize``), and ``numba.cpython.hashing`` if its code names a hash secret
  (:data:`REGISTRY_SYMBOL_PREFIX`); the first
  compile (numba's compiler refreshes its contexts first) fills the registries as usual.
* **Its BLAS probe.** That refresh imports ``numba.np.arraymath``, which probes for BLAS by
  importing ``scipy.linalg.cython_blas``, and so all of ``scipy.linalg`` (0.2-0.4 s and
  13 MB), to learn whether a few helpers (``np.correlate``, ``np.convolve``) may call BLAS,
  which no kernel of ours uses: the first refresh runs with ``scipy.linalg.cython_blas``
  marked as not importable, so the probe records no BLAS; then the mark is removed
  (``np.dot``/``np.linalg`` in compiled code would look again and find scipy; the
  calibration's fits import scipy.linalg as usual). If numba's set-up fails that way, it
  is done again the ordinary way.
* **Its SciPy version check.** ``import numba`` imports ``scipy`` (0.02 s, 4 MB) only to
  refuse a SciPy older than 1.0; unless the process has SciPy loaded already it is hidden
  while numba imports (this project requires a newer SciPy anyway).
* **Its configuration file.** ``import numba`` imports PyYAML (0.02 s) to read a
  ``.numba_config.yaml`` in the working folder: where there is none it is hidden while
  numba imports, and numba's configuration gets it back imported at its first use (numba
  reads the file again before each compile).
* **The modules of its own functions.** A cached kernel holds numba's implementations of
  what it calls (``np.empty``, ``np.zeros`` ...), each with an environment that numba
  rebuilds from its module's globals, importing ``numba.np.arrayobj`` (and with it
  ``numba.cpython.unicode``: 0.05 s) for globals that nopython code never reads: they are
  rebuilt without the import (:func:`_lean_environments`).
* **Its LLVM-lock events.** numba sends two events at each of LLVM's calls, for a timer whose
  figure a kernel loaded from the cache does not keep: not sent while one loads (0.01 s,
  :func:`_llvm_lock_events_off`).

numba's import and set-up create about 10^5 objects that live as long as the process, and
almost no garbage (a few hundred objects): the cyclic garbage collector is off while they
are made, since each collection would traverse them all. A process that has frozen its
start-up objects (``gc.freeze()``, as the command line does) has numba's frozen too, so
that later collections skip them; any other process is left as it was.

Where the compiled kernels are kept: a locator put first in numba's list points every kernel
of this package at the folder :func:`obscurance.kernel_cache.cache_location` chose (keyed by
the package version and all kernel modules' sources), or compiles them in memory when no
folder is writable; saving to a folder that fails (a full disk) keeps the compiled kernel
in memory. A listener on numba's ``numba:compile`` event (sent only when a kernel is not in
the cache) prints the one-line notice of :func:`obscurance.kernel_cache.notify_compiling`.
"""

from __future__ import annotations

import contextlib
import gc
import importlib.util
import os
import sys
import threading
from collections.abc import Iterator
from pathlib import Path

from . import kernel_cache

#: numba's own configuration file, read from the working folder (with PyYAML) when it is there
NUMBA_CONFIG_FILE = ".numba_config.yaml"


class _YamlOnFirstUse:
    """Stands for the ``yaml`` module in numba's configuration: imports PyYAML at the first
    use (numba reads a :data:`NUMBA_CONFIG_FILE` with it when one appears before a compile)."""

    def __getattr__(self, name: str) -> object:
        import yaml

        return getattr(yaml, name)


_COLLECTING = gc.isenabled()
gc.disable()
_HIDE_SCIPY = "scipy" not in sys.modules
if _HIDE_SCIPY:
    sys.modules["scipy"] = None  # type: ignore[assignment]  # numba's version check skips it
_HIDE_YAML = "yaml" not in sys.modules and not os.path.isfile(NUMBA_CONFIG_FILE)
if _HIDE_YAML:
    sys.modules["yaml"] = None  # type: ignore[assignment]  # no file of numba's to read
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
finally:
    if _HIDE_SCIPY and sys.modules.get("scipy", 0) is None:
        del sys.modules["scipy"]
    if _HIDE_YAML and sys.modules.get("yaml", 0) is None:
        del sys.modules["yaml"]


def _restore_yaml() -> None:
    """numba's configuration as ``import numba`` would have left it: PyYAML there when it is
    installed (imported at its first use)."""
    config = sys.modules.get("numba.core.config")
    if config is None or getattr(config, "_HAVE_YAML", True):
        return
    try:
        installed = importlib.util.find_spec("yaml") is not None
    except (ImportError, ValueError):  # pragma: no cover - a broken PyYAML: as numba saw it
        installed = False
    if installed:
        config.yaml = _YamlOnFirstUse()  # type: ignore[attr-defined]
        config._HAVE_YAML = True  # type: ignore[attr-defined]


if _HIDE_YAML:
    _restore_yaml()

__all__ = ["njit", "numba", "prange"]

_PACKAGE = Path(__file__).resolve().parent
#: The symbols that filling numba's registries adds to LLVM's table, and only those
#: (``numba.cpython.hashing``'s hash secrets; tests/test_startup.py checks it): cached code
#: that names them loads after that module, which costs 0.02 s of start-up otherwise.
REGISTRY_SYMBOL_PREFIX = b"_numba_hashsecret_"


#: The members of numba's ``Cache`` the lean load uses (numba's own load where one is missing).
_CACHE_INTERNALS = ("_guard_against_spurious_io_errors", "_enabled", "_cache_file",
                    "_index_key", "_impl")


def _mentions(value: object, needle: bytes) -> bool:
    """Whether ``needle`` is in any bytes of ``value`` (nested tuples and lists: a cached
    kernel's payload, whose library holds the object code)."""
    if isinstance(value, (bytes, bytearray)):
        return needle in value
    if isinstance(value, (tuple, list)):
        return any(_mentions(item, needle) for item in value)
    return False


def _install_cache_locator() -> None:
    """Put :class:`_KeyedLocator` first in numba's locators, and guard its saves."""
    from numba.core import caching
    from numba.core.runtime import rtsys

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
    rebuild_environment = _lean_environments()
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
        if not isinstance(locator, _KeyedLocator):
            return loading(self, sig, target_context)
        if locator._in_memory:
            return None
        # numba's own load refreshes the context first (see the module docstring): the
        # runtime's symbols are what the cached machine code needs, and the hash secrets
        # where it hashes
        if not all(hasattr(self, name) for name in _CACHE_INTERNALS):
            return loading(self, sig, target_context)  # numba changed: its own (slower) load
        rtsys.initialize(target_context)
        with self._guard_against_spurious_io_errors():
            if not self._enabled:
                return None
            with rebuild_environment(), _llvm_lock_events_off():
                data = self._cache_file.load(self._index_key(sig, target_context.codegen()))
                if data is None:
                    return None
                if _mentions(data, REGISTRY_SYMBOL_PREFIX):
                    import numba.cpython.hashing  # noqa: F401 - adds the symbols
                return self._impl.rebuild(target_context, data)

    caching.Cache.save_overload = save_overload  # type: ignore[method-assign]
    caching.Cache.load_overload = load_overload  # type: ignore[method-assign]


@contextlib.contextmanager
def _llvm_lock_events_off() -> Iterator[None]:
    """numba's ``numba:llvm_lock`` events not sent (within a cached kernel's load only).

    numba sends a start and an end event at each of LLVM's calls (about 2000 for the 7
    kernels of a default run: 0.01 s) for the LLVM-lock timer of a kernel's compile
    metadata, which a kernel loaded from the cache does not have (numba drops the figure;
    a compile that loads a callee from the cache counts its own LLVM time without the
    load's). The load holds numba's compiler lock, under which numba makes its LLVM calls
    and sends its other events (passed on)."""
    event = sys.modules.get("numba.core.event")
    start, end = getattr(event, "start_event", None), getattr(event, "end_event", None)
    if event is None or start is None or end is None:  # pragma: no cover - numba changed
        yield
        return

    def start_unless_llvm_lock(kind: str, data: object = None) -> None:
        if kind != "numba:llvm_lock":
            start(kind, data)

    def end_unless_llvm_lock(kind: str, data: object = None, exc_details: object = None
                             ) -> None:
        if kind != "numba:llvm_lock":
            end(kind, data, exc_details)

    setattr(event, "start_event", start_unless_llvm_lock)  # noqa: B010 - a module's function
    setattr(event, "end_event", end_unless_llvm_lock)  # noqa: B010
    try:
        yield
    finally:
        setattr(event, "start_event", start)  # noqa: B010
        setattr(event, "end_event", end)  # noqa: B010


def _lean_environments():  # noqa: ANN202 - a context manager factory
    """While a kernel's cache entry is unpickled: the environment of a function numba itself
    implements (``np.empty``, ``np.zeros``, ``min`` ...: its overloads compiled into the
    kernel) is rebuilt without importing its module when that is not imported yet.

    numba rebuilds each environment a kernel's code refers to from its module's globals
    (``importlib.import_module``), and ``numba.np.arrayobj``, the module of the array
    constructors every kernel calls, imports ``numba.cpython.unicode`` and ``charseq``: about
    0.05 s of a warm run. The globals of an environment are read only by object-mode code
    (and the wrapper of the function called from Python, one of ours, whose module is
    imported); nopython code reads its constants (kept, as numba keeps them). Such an
    environment gets a globals dict with the module's name alone, which pickles as numba's.
    Only while unpickling (numba's compiler lock is held there): what numba builds itself is
    left as it is."""
    from numba.core import environment

    rebuild = getattr(environment, "_rebuild_env", None)
    if rebuild is None or not hasattr(environment, "lookup_environment"):
        return contextlib.nullcontext  # numba changed: its environments as it builds them

    def rebuild_env(modname, consts, env_name):  # noqa: ANN001, ANN202 - numba's signature
        if (not isinstance(modname, str) or not modname.startswith("numba.")
                or modname in sys.modules
                or environment.lookup_environment(env_name) is not None):
            return rebuild(modname, consts, env_name)
        env = environment.Environment({"__name__": modname})
        env.consts[:] = consts
        env.env_name = env_name
        environment.Environment._memo[env_name] = env
        return env

    @contextlib.contextmanager
    def lean():  # noqa: ANN202
        environment._rebuild_env = rebuild_env
        try:
            yield
        finally:
            environment._rebuild_env = rebuild

    return lean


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


def _set_up_without_blas_probe(refresh) -> None:  # noqa: ANN001 - the context's own
    """Fill numba's registries (``refresh``) with SciPy's BLAS hidden from its probe."""
    hidden = "scipy.linalg.cython_blas"
    if hidden in sys.modules:  # the probe costs nothing more
        refresh()
        return
    sys.modules[hidden] = None  # type: ignore[assignment]  # ``import`` raises ImportError
    try:
        refresh()
        done = True
    except Exception:  # noqa: BLE001 - numba changed: set up as usual below
        done = False
    finally:
        if sys.modules.get(hidden, 0) is None:
            del sys.modules[hidden]
    if not done:
        refresh()


def _defer_set_up() -> None:
    """The target context fills its registries at its first ``refresh`` (numba's compiler
    calls it before compiling), not at start-up; that first one hides SciPy's BLAS."""
    if cpu_target is None:
        return
    context = cpu_target.target_context
    refresh = context.refresh
    lock = threading.RLock()  # the first refresh refreshes again within (the runtime's set-up)
    state = {"started": False}

    def refresh_once_without_blas_probe() -> None:
        with lock:  # other threads wait for the first one
            if not state["started"]:
                state["started"] = True
                _set_up_without_blas_probe(refresh)
                return
        refresh()

    context.refresh = refresh_once_without_blas_probe


try:
    try:
        _install_cache_locator()
        _install_compile_notice()
    except (ImportError, AttributeError, TypeError):  # pragma: no cover - numba changed
        pass  # its own locators (next to the sources, or its per-user folder) and no notice
    _defer_set_up()
finally:
    if gc.get_freeze_count():  # the process froze its start-up: numba's objects too
        gc.freeze()
    if _COLLECTING:
        gc.enable()
