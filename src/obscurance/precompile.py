"""The first run compiles its kernels in separate processes, one at a time, so that numba's
compilation memory is never added to the run's working memory.

numba compiles each kernel at its first call and caches the machine code on disk; a run that
finds the cache loads it. A process that compiles holds numba's compiler (its registries:
about 45 MB) and whatever LLVM keeps of each kernel compiled (3-18 MB each, 30 MB for the
largest: the default method's ``evaluate``), on top of numpy, numba and GDAL. When the
kernels a run needs are not in the cache (:func:`kernels_cached`: their index files in the
cache folder; numba is not imported to tell), the same method (product, lighting, output
type) is computed on a small synthetic DEM by compiling processes (:func:`_stage_main`), in
:data:`STAGES` (the method's kernels alone, then a window's whole path: reading, nodata,
encoding). Each saves what it compiles to the cache and, once it has grown by
:data:`STAGE_GROWTH_MB` since its first kernel, replaces itself (``exec``: its memory goes
back) by the next one, which loads what is saved and goes on; the run then loads them all.

On POSIX a command started from the command line does not wait for them beside its own
libraries: :func:`restart_compiling_first` replaces it (``exec``: the same process id,
streams and working folder) by the first compiling process, and the last one by the
original command line again, which finds its kernels cached: one process at any time, the
largest the compilation of the largest kernel. Elsewhere, or when the command runs inside
another program (tests, ``rio obscurance``), :func:`compile_first` runs the same chain as a
child of the command's process.

Set ``OBSCURANCE_NO_PRECOMPILE=1`` to compile in the run's own process instead.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
from collections.abc import Sequence

from .kernel_cache import NOTICE_SAID_ENV, cache_location

#: The child's environment marks it so that it does not compile first in turn (also the
#: restarted command's, which compiles what is still missing in its own process).
NO_PRECOMPILE = "OBSCURANCE_NO_PRECOMPILE"
#: Set in the restarted command: the compile notice was said already.
NOTICE_SAID = NOTICE_SAID_ENV
#: Set in the compiling processes: the file the last of them creates once every stage is
#: done (:func:`ready_marker`).
READY_MARKER = "OBSCURANCE_READY_MARKER"
#: Edge of the synthetic DEM the children shade (pixels).
PRIMER_SIZE = 72
#: What each child computes, in order: ``method`` the method's own kernels (the largest
#: part), ``window`` a run's whole path for a window (reader, nodata, method, encoder: the
#: method's kernels load from the cache by then).
STAGES = ("method", "window")

_ALWAYS = ("obscurance.io._nodata_kernels",)
_RELIEF = ("obscurance.methods._relief_kernels",)
#: The encoder each output compiles (module, kernel).
_ENCODERS = {("uint8", "obscurance"): "to_tone_byte", ("uint8", "relief"): "to_byte",
             ("float32", "obscurance"): "to_float", ("float32", "relief"): "to_float"}


def _numba_version() -> str | None:
    """numba's version, imported as the run will (:mod:`obscurance._jit`: cheap where the
    kernels are cached, and where they are not the process is replaced before it runs)."""
    try:
        import importlib

        return str(importlib.import_module("obscurance._jit").numba.__version__)
    except Exception:  # noqa: BLE001 - no numba that loads: nothing to compile first
        return None


def _module_cached(folder: str | os.PathLike, name: str, kernel: str | None = None,
                   listings: dict | None = None) -> bool:
    """Whether the cache folder holds an index of kernel ``kernel`` of module ``name`` (or of
    any of its kernels): the file names numba gives them (``<module>.<kernel>-<line>.py<X><Y>
    <abiflags>.nbi``) in the folder :mod:`obscurance._jit`'s locator points it at. The key's
    folder is that of these sources, so an index there is of their current code.
    ``listings`` keeps each folder's names between calls."""
    parts = name.split(".")[1:]  # beneath the package
    where = os.path.join(folder, *parts[:-1])
    listings = {} if listings is None else listings
    if where not in listings:
        try:
            listings[where] = os.listdir(where)
        except OSError:
            listings[where] = []
    tag = f".py{sys.version_info[0]}{sys.version_info[1]}{getattr(sys, 'abiflags', '')}.nbi"
    prefix = f"{parts[-1]}.{kernel}-" if kernel else f"{parts[-1]}."
    return any(entry.startswith(prefix) and entry.endswith(tag) for entry in listings[where])


def ready_marker(method: str, relief: bool, dtype: str, variant: str | None = None
                 ) -> str | None:
    """The file that says every kernel of such a run is in the cache (None: no cache
    folder, or no numba).

    A compiling chain creates it when its last stage is done, ``obscurance warm-up`` for
    every run it warms. Index files alone cannot tell: a chain stopped part-way (Ctrl-C), or
    another method's run, leaves some kernels of a module cached and not others, and a run
    that took them for all would compile the rest beside its own windows. ``variant``: an
    option that chooses other kernels of the same modules (``--horizon-algorithm``)."""
    folder = cache_location().folder
    numba_version = _numba_version()
    if folder is None or numba_version is None:
        return None
    name = f"{method}-{variant or 'default'}-{'relief' if relief else 'plain'}-{dtype}"
    return os.path.join(folder, f"numba-{numba_version}", "ready", name)


def mark_ready(marker: str | None) -> None:
    """Create ``marker`` (see :func:`ready_marker`); a cache that cannot be written is
    left as it is (the next run compiles first again)."""
    if not marker:
        return
    try:
        os.makedirs(os.path.dirname(marker), exist_ok=True)
        with open(marker, "a"):
            pass
    except OSError:
        pass


def kernels_cached(method: str, relief: bool, dtype: str, variant: str | None = None
                   ) -> bool:
    """Whether the kernels a run of ``method`` (with relief shading, into ``dtype``) needs are
    in numba's cache (True when that cannot be told: nothing is compiled first then): its
    :func:`ready_marker` is there and so are the modules' index files. Does not import
    numba."""
    from .resolvers import method_entries

    marker = ready_marker(method, relief, dtype, variant)
    if marker is None:
        return True
    if not os.path.exists(marker):
        return False
    folder = os.path.dirname(os.path.dirname(marker))
    by_method = next((entry.kernels for entry in method_entries() if entry.name == method), ())
    modules: list[tuple[str, str | None]] = [
        (name, None) for name in _ALWAYS + by_method + (_RELIEF if relief else ())]
    modules.append(("obscurance._encoding_kernels",
                    _ENCODERS.get((dtype, "relief" if relief else "obscurance"))))
    listings: dict[str, list[str]] = {}
    return all(_module_cached(folder, name, kernel, listings) for name, kernel in modules)


class _SyntheticReader:
    """Reads windows of a smooth synthetic DEM with a void (what the children compute on)."""

    def __init__(self, info) -> None:  # noqa: ANN001 - a DemInfo
        self.info = info

    def read(self, window):  # noqa: ANN001, ANN201 - a Window; (heights, valid)
        import numpy as np

        rows, cols = int(window.height), int(window.width)
        r0, c0 = int(window.row_off), int(window.col_off)
        y, x = np.mgrid[r0:r0 + rows, c0:c0 + cols].astype(np.float32)
        z = (100.0 + 20.0 * np.sin(x / 7.0) * np.cos(y / 5.0) + 0.3 * x).astype(np.float32)
        inside = (y >= 0) & (x >= 0) & (y < self.info.height) & (x < self.info.width)
        inside &= ~((y >= 3) & (y < 6) & (x >= 3) & (x < 6))
        z[~inside] = np.nan
        return z, inside


def compile_in_this_process(payload: bytes, stage: str = "window") -> None:
    """A child's work: compute every window of a small synthetic DEM with the pickled
    ``(info, method, dtype)``, as a run does, compiling and caching the kernels on the way:
    with ``stage`` ``"method"`` the method's computation alone, with ``"window"`` the whole
    path of a window (reading, nodata, the method, the encoder)."""
    import pickle

    import numpy as np

    from .engine.tiling import crop_slices, global_origin, output_windows
    from .engine.workers import compute_with, plan_tasks

    info, method, dtype = pickle.loads(payload)
    reader = _SyntheticReader(info)
    tasks = plan_tasks(info, method, output_windows(info.width, info.height, 40))
    if stage == "method":
        origin = global_origin(info.transform)
        for task in tasks:
            dem, valid = reader.read(task.read)
            method.compute(dem, valid, task.read, (origin[0] + int(task.read.row_off),
                                                   origin[1] + int(task.read.col_off)),
                           crop_slices(task.target, task.read))
        return
    from .io._nodata_kernels import mask_nodata

    sample = np.ones((4, 4), dtype=np.float32)
    mask_nodata(sample, True, np.float32(-9999.0), np.empty(sample.shape, dtype=bool))
    for task in tasks:
        result = compute_with(reader, method, dtype, task)
        if result.error is not None:
            raise SystemExit(result.error)


def primer_info():  # noqa: ANN201 - a DemInfo
    """The small DEM the children compute on: :data:`PRIMER_SIZE` px of 10 m, UTM 33."""
    from rasterio.crs import CRS
    from rasterio.transform import from_origin

    from .io.reading import DemInfo

    return DemInfo(path="<kernels' primer>", band=1, width=PRIMER_SIZE, height=PRIMER_SIZE,
                   dtype="float32", crs_wkt=CRS.from_epsg(32633).to_wkt(),
                   transform=from_origin(500000.0, 5200000.0, 10.0, 10.0), nodata=-9999.0,
                   uses_mask_band=False, z_unit_from_file="m", area_or_point=None)


def _primer_payload(method_opts, relief_opts, dtype: str) -> bytes | None:  # noqa: ANN001
    """The pickled ``(info, method, dtype)`` the children compute with (None: the options do
    not resolve on the primer; the run compiles what it needs itself)."""
    import pickle
    from dataclasses import replace

    from .errors import ObscuranceError
    from .planning import resolve_product

    info = primer_info()
    lean = replace(method_opts, piece_size=None, offset=None, decay=None, radius=None,
                   z_factor=None, z_unit=None)
    lean_relief = None if relief_opts is None else replace(relief_opts, shadow_length=None)
    try:
        method = resolve_product(lean, lean_relief, info).method
    except ObscuranceError:
        return None
    return pickle.dumps((info, method, dtype))


def _run_children(payload: bytes, marker: str | None) -> bool:
    """Run the compiling processes (:func:`_stage_main`, the payload on their standard input)
    as a child of this one, ending with ``python -c pass``; whether that child ended well.
    The last of them creates ``marker``."""
    env = {**os.environ, NO_PRECOMPILE: "1"}
    if marker:
        env[READY_MARKER] = marker
    try:
        done = subprocess.run([sys.executable, "-m", "obscurance.precompile", "0", "0.0",
                               sys.executable, "-c", "pass"], input=payload,
                              stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                              env=env, timeout=1800, check=False)
    except (OSError, subprocess.SubprocessError):
        return False
    return done.returncode == 0


def compile_first(method_opts, relief_opts, dtype: str) -> bool:  # noqa: ANN001
    """Compile and cache a run's kernels in child processes if they are not cached yet.

    The children import numpy, numba, the kernels and little else (no click, no pyproj).

    Parameters
    ----------
    method_opts : MethodOptions
        The run's method; its lengths are dropped (the children's DEM is small), what
        chooses kernels (method, horizon algorithm) is kept.
    relief_opts : ReliefOptions or None
        Relief shading's lights and shadows (its lengths dropped too).
    dtype : str
        The output's numpy dtype.

    Returns
    -------
    bool
        Whether the children compiled (False: cached already, disabled, or a child failed;
        the run then compiles what it needs itself).
    """
    relief = relief_opts is not None
    variant = method_opts.horizon_algorithm
    if os.environ.get(NO_PRECOMPILE) or kernels_cached(method_opts.method, relief, dtype,
                                                       variant):
        return False
    payload = _primer_payload(method_opts, relief_opts, dtype)
    return payload is not None and _run_children(
        payload, ready_marker(method_opts.method, relief, dtype, variant))


def can_restart() -> bool:
    """Whether this process can be replaced (POSIX, Python >= 3.10's ``sys.orig_argv``)."""
    return os.name == "posix" and bool(getattr(sys, "orig_argv", None))


def _exec_stage(payload: bytes, stage: str, command: Sequence[str]) -> None:
    """Replace this process by ``python -m obscurance.precompile FD STAGE COMMAND...``, the
    payload in a pipe at descriptor FD; returns only if that cannot be done."""
    if len(payload) > 60_000:  # more than a pipe holds before it is read
        return
    read_end, write_end = os.pipe()
    try:
        os.write(write_end, payload)
    finally:
        os.close(write_end)
    os.set_inheritable(read_end, True)
    for number, stream in ((1, sys.stdout), (2, sys.stderr)):
        try:
            stream.flush()
            if stream.fileno() != number:  # the command holds C libraries' lines back:
                os.dup2(stream.fileno(), number)  # the next process writes where we do
        except (OSError, ValueError, AttributeError):
            pass
    try:
        os.execv(sys.executable, [sys.executable, "-m", "obscurance.precompile", str(read_end), stage,
                                  *command])
    except OSError:
        os.close(read_end)


def restart_compiling_first(method_opts, relief_opts, dtype: str) -> None:  # noqa: ANN001
    """Replace this process by the first compiling stage (see :func:`_stage_main`), after
    which this process's command line runs again (:data:`NO_PRECOMPILE` and
    :data:`NOTICE_SAID` set) and finds its kernels cached. Returns only when that cannot be
    done (the caller then compiles first from here: :func:`compile_first`); call it before
    anything is reported or written."""
    if not can_restart():
        return
    payload = _primer_payload(method_opts, relief_opts, dtype)
    if payload is not None:
        marker = ready_marker(method_opts.method, relief_opts is not None, dtype,
                              method_opts.horizon_algorithm)
        if marker:
            os.environ[READY_MARKER] = marker  # (the stages inherit it)
        _exec_stage(payload, "0.0", sys.orig_argv)
        os.environ.pop(READY_MARKER, None)


#: A compiling stage starts afresh (``exec``, giving its memory back) after saving a kernel
#: once it has grown by this much (MB) since its first kernel compiled: each kernel's
#: compilation adds 3-18 MB that LLVM keeps; loading the saved ones costs little.
STAGE_GROWTH_MB = 8.0
#: At most this many processes compile in turn (each saves at least one kernel).
MAX_STAGE_PROCESSES = 64


def _resident_mb() -> float:
    """This process's resident memory now (MB; its peak where /proc is not there)."""
    try:
        with open("/proc/self/statm") as statm:
            return int(statm.read().split()[1]) * os.sysconf("SC_PAGE_SIZE") / 2**20
    except (OSError, ValueError, IndexError):
        import resource

        peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss  # bytes on macOS, else kB
        return peak / (2**20 if sys.platform == "darwin" else 1024.0)


def _start_afresh_when_grown(again) -> None:  # noqa: ANN001 - a callable
    """After each kernel this package saves to the cache: ``again()`` once the process has
    grown by :data:`STAGE_GROWTH_MB` since the first one."""
    from numba.core import caching

    from . import _jit  # noqa: F401 - its locator and guarded saves

    saving = caching.Cache.save_overload
    first: list[float] = []

    def save_overload(self, sig, data):  # noqa: ANN001, ANN202 - numba's signature
        saved = saving(self, sig, data)
        module = getattr(getattr(self, "_py_func", None), "__module__", "") or ""
        if module.startswith("obscurance."):
            now = _resident_mb()
            if not first:
                first.append(now)
            elif now - first[0] > STAGE_GROWTH_MB:
                again()
        return saved

    caching.Cache.save_overload = save_overload  # type: ignore[method-assign]


def _terminate(signum: int, frame: object) -> None:
    raise KeyboardInterrupt(signum)


def _stage_main(argv: Sequence[str]) -> None:
    """``python -m obscurance.precompile FD STAGE COMMAND...``: one compiling process.

    Reads the payload from descriptor FD and computes :data:`STAGES` from number STAGE on
    (``STAGE`` is ``<stage>.<process>``), compiling and caching kernels; once grown by
    :data:`STAGE_GROWTH_MB` (after a kernel is saved), or when a stage is done, it replaces
    itself (``exec``) by the next process, which loads what is saved and goes on; after the
    last stage, by COMMAND (the original command line, its interpreter first) with
    :data:`NO_PRECOMPILE` and :data:`NOTICE_SAID` set. A failure anywhere goes straight to
    COMMAND, which compiles what is still missing itself. One process at a time: the
    command's memory is never beside the compiler's.
    """
    fd, stage_text, command = int(argv[0]), argv[1], list(argv[2:])
    stage, _, count = stage_text.partition(".")
    number, processes = int(stage), int(count or 0)
    with os.fdopen(fd, "rb") as pipe:
        payload = pipe.read()
    signal.signal(signal.SIGTERM, _terminate)
    environ = {**os.environ, NO_PRECOMPILE: "1", NOTICE_SAID: "1"}
    marker = environ.pop(READY_MARKER, None)  # the command itself does not need it
    os.environ.update({NO_PRECOMPILE: "1", NOTICE_SAID: "1"})  # no notice again, nor a child
    import warnings

    warnings.simplefilter("ignore")  # numba's performance hints are not for the user

    def run_command() -> None:
        for stream in (sys.stdout, sys.stderr):
            stream.flush()
        os.execve(sys.executable, command, environ)

    try:
        if processes < MAX_STAGE_PROCESSES:
            _start_afresh_when_grown(
                lambda: _exec_stage(payload, f"{number}.{processes + 1}", command))
        compile_in_this_process(payload, STAGES[number])
    except KeyboardInterrupt as exc:
        status = 143 if exc.args == (signal.SIGTERM,) else 130
        name = "SIGTERM" if status == 143 else "SIGINT"
        sys.stderr.write(f"Interrupted ({name}): no partial output left\n")
        sys.stderr.flush()
        os._exit(status)
    except BaseException:  # noqa: BLE001 - whatever failed, the command compiles it itself
        run_command()
    if number + 1 < len(STAGES):
        _exec_stage(payload, f"{number + 1}.{processes + 1}", command)
    else:
        mark_ready(marker)  # every stage done: all the run's kernels are cached
    run_command()


if __name__ == "__main__":
    _stage_main(sys.argv[1:])
