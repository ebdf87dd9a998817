"""The first run compiles its kernels in a separate process, so that numba's compilation
memory is not added to the run's working memory.

numba compiles each kernel at its first call and caches the machine code on disk; a run that
finds the cache loads it. Compiling takes about 110 MB of resident memory (LLVM's, not given
back to the system), on top of what the run itself takes within ``--memory-limit``: a first
horizon run measured 402 MB at its peak against 290 MB warm. When the kernels a run needs are
not in the cache, :func:`compile_first` computes the same method (product, lighting, output
type) on a small synthetic DEM in a lean child process, which compiles and caches them and
ends, giving its memory back; the run itself then loads them from the cache.

Set ``OBSCURANCE_NO_PRECOMPILE=1`` to compile in the run's own process instead.
"""

from __future__ import annotations

import importlib
import os
import subprocess
import sys

#: The child's environment marks it so that it does not compile first in turn.
NO_PRECOMPILE = "OBSCURANCE_NO_PRECOMPILE"
#: Edge of the synthetic DEM the child shades (pixels).
PRIMER_SIZE = 72

_ALWAYS = ("obscurance.io._nodata_kernels",)
_RELIEF = ("obscurance.methods._relief_kernels",)
#: The encoder each output compiles (module, kernel).
_ENCODERS = {("uint8", "obscurance"): "to_tone_byte", ("uint8", "relief"): "to_byte",
             ("float32", "obscurance"): "to_float", ("float32", "relief"): "to_float"}


def _fresh(dispatcher) -> bool:  # noqa: ANN001 - a numba dispatcher
    """Whether numba's cache holds up-to-date machine code for ``dispatcher`` (its index
    exists and matches the source file); True when that cannot be told."""
    try:
        return bool(dispatcher._cache._cache_file._load_index())
    except Exception:  # noqa: BLE001 - numba's internals changed: do not compile first
        return True


def _module_cached(name: str, kernel: str | None = None) -> bool:
    """Whether kernel ``kernel`` of module ``name`` (or any of its kernels) is cached."""
    from numba.core.registry import CPUDispatcher

    module = importlib.import_module(name)
    kernels = [getattr(module, kernel)] if kernel else [
        value for value in vars(module).values()
        if isinstance(value, CPUDispatcher) and value.py_func.__module__ == name]
    return not kernels or any(_fresh(k) for k in kernels)


def kernels_cached(method: str, relief: bool, dtype: str) -> bool:
    """Whether the kernels a run of ``method`` (with relief shading, into ``dtype``) needs are
    in numba's cache."""
    from .resolvers import method_entries

    by_method = next((entry.kernels for entry in method_entries() if entry.name == method), ())
    modules: list[tuple[str, str | None]] = [
        (name, None) for name in _ALWAYS + by_method + (_RELIEF if relief else ())]
    modules.append(("obscurance._encoding_kernels",
                    _ENCODERS.get((dtype, "relief" if relief else "obscurance"))))
    try:
        return all(_module_cached(name, kernel) for name, kernel in modules)
    except (ImportError, AttributeError):
        return True


class _SyntheticReader:
    """Reads windows of a smooth synthetic DEM with a void (what the child computes on)."""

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


def compile_in_this_process(payload: bytes) -> None:
    """The child's work: compute every window of a small synthetic DEM with the pickled
    ``(info, method, dtype)``, as a run does (the reader's, the method's and the encoder's
    kernels are compiled and cached on the way)."""
    import pickle

    import numpy as np

    from .io._nodata_kernels import mask_nodata
    from .engine.workers import compute_with, plan_tasks
    from .engine.tiling import output_windows

    info, method, dtype = pickle.loads(payload)
    sample = np.ones((4, 4), dtype=np.float32)
    mask_nodata(sample, True, np.float32(-9999.0), np.empty(sample.shape, dtype=bool))
    reader = _SyntheticReader(info)
    for task in plan_tasks(info, method, output_windows(info.width, info.height, 40)):
        result = compute_with(reader, method, dtype, task)
        if result.error is not None:
            raise SystemExit(result.error)


def primer_info():  # noqa: ANN201 - a DemInfo
    """The small DEM the child computes on: :data:`PRIMER_SIZE` px of 10 m, UTM 33."""
    from rasterio.crs import CRS
    from rasterio.transform import from_origin

    from .io.reading import DemInfo

    return DemInfo(path="<kernels' primer>", band=1, width=PRIMER_SIZE, height=PRIMER_SIZE,
                   dtype="float32", crs_wkt=CRS.from_epsg(32633).to_wkt(),
                   transform=from_origin(500000.0, 5200000.0, 10.0, 10.0), nodata=-9999.0,
                   uses_mask_band=False, z_unit_from_file="m", area_or_point=None)


def compile_first(method_opts, relief_opts, dtype: str) -> bool:  # noqa: ANN001
    """Compile and cache a run's kernels in a child process if they are not cached yet.

    The child imports numpy, numba, the kernels and little else (no click, no pyproj): its
    peak memory is about a warm run's fixed cost, whatever the run's ``--memory-limit``.

    Parameters
    ----------
    method_opts : MethodOptions
        The run's method; its lengths are dropped (the child's DEM is small), what chooses
        kernels (method, horizon algorithm) is kept.
    relief_opts : ReliefOptions or None
        Relief shading's lights and shadows (its lengths dropped too).
    dtype : str
        The output's numpy dtype.

    Returns
    -------
    bool
        Whether a child compiled (False: cached already, disabled, or the child failed; the
        run then compiles what it needs itself).
    """
    import pickle
    from dataclasses import replace

    from .errors import ObscuranceError
    from .planning import resolve_product

    relief = relief_opts is not None
    if os.environ.get(NO_PRECOMPILE) or kernels_cached(method_opts.method, relief, dtype):
        return False
    info = primer_info()
    lean = replace(method_opts, piece_size=None, offset=None, decay=None, radius=None,
                   z_factor=None, z_unit=None)
    lean_relief = None if relief_opts is None else replace(relief_opts, shadow_length=None)
    try:
        method = resolve_product(lean, lean_relief, info).method
    except ObscuranceError:
        return False
    payload = pickle.dumps((info, method, dtype))
    code = ("import sys; from obscurance.precompile import compile_in_this_process; "
            "compile_in_this_process(sys.stdin.buffer.read())")
    try:
        done = subprocess.run([sys.executable, "-c", code], input=payload,
                              stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                              env={**os.environ, NO_PRECOMPILE: "1"}, timeout=1800,
                              check=False)
    except (OSError, subprocess.SubprocessError):
        return False
    return done.returncode == 0
