"""``obscurance warm-up``: compile every kernel the commands use, ahead of the first run.

The kernels compile the first time they run (see :mod:`obscurance.kernel_cache`); warming up
runs every method, the relief with its lights and shadows, both output types and a batch of
two tiles on small synthetic DEMs in a temporary folder, through the same code as the
commands, so that every kernel compiles (or loads from the cache) with the signatures the
commands use. Nothing is written outside the temporary folder but the cache.
"""

from __future__ import annotations

import functools
import tempfile
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from .kernel_cache import CacheLocation, cache_location, compiled_in_this_process

__all__ = ["WarmUp", "warm_up"]

#: the synthetic DEM's edge in pixels (small: the work is compiling, not computing)
_EDGE = 72


@dataclass(frozen=True)
class WarmUp:
    """What :func:`warm_up` did.

    Attributes
    ----------
    seconds : float
        Wall time of the warm-up.
    compiled : bool
        Whether any kernel compiled (False: all of them came from the cache).
    location : CacheLocation
        Where the compiled kernels are kept.
    """

    seconds: float
    compiled: bool
    location: CacheLocation


#: a warm-up already done in this process (its kernels are loaded: nothing more to do)
_done: list[WarmUp] = []


def _write_dem(path: Path, origin_x: float, seed: int) -> None:
    import numpy as np
    import rasterio
    from rasterio.transform import from_origin

    rows = cols = _EDGE
    y, x = np.mgrid[0:rows, 0:cols].astype(np.float64)
    rng = np.random.default_rng(seed)
    z = (200.0 + 40.0 * np.sin(x / 9.0) * np.cos(y / 7.0) + 0.004 * (x - 30) ** 2 * 3.0
         + rng.normal(0.0, 0.5, (rows, cols)))
    dem = z.astype(np.float32)
    dem[:3, :5] = -9999.0  # a void: the nodata paths compile too
    with rasterio.open(path, "w", driver="GTiff", width=cols, height=rows, count=1,
                       dtype="float32", crs="EPSG:32633", nodata=-9999.0,
                       transform=from_origin(origin_x, 5_200_000.0, 10.0, 10.0)) as dst:
        dst.write(dem, 1)


def _mark_every_run_ready(methods: tuple[str, ...]) -> None:
    """Every kind of run (method, horizon algorithm, relief or not, output type) has its
    kernels cached now: say so to the first runs' check (:func:`~.precompile.ready_marker`)."""
    from .precompile import mark_ready, ready_marker

    for method in methods:
        for variant in (None, "pyramid", "exact"):
            for relief in (False, True):
                for dtype in ("uint8", "float32"):
                    mark_ready(ready_marker(method, relief, dtype, variant))


def warm_up(on_step: Callable[[str], None] | None = None) -> WarmUp:
    """Compile (or load) every kernel the commands use.

    Parameters
    ----------
    on_step : callable, optional
        Called with the name of each step before it runs.

    Returns
    -------
    WarmUp
    """
    from .api import WriteOptions, obscurance_file, relief_file
    from .batch import BatchOptions, plan_batch, run_batch
    from .params import MethodOptions, ReliefOptions
    from .resolvers import DEFAULT_METHOD, method_names
    from .resolvers.horizon import HORIZON

    if _done:
        return _done[0]
    start = time.perf_counter()
    location = cache_location()
    with tempfile.TemporaryDirectory(prefix="obscurance-warm-up-") as folder:
        work = Path(folder)
        tiles = work / "tiles"
        tiles.mkdir()
        dem = tiles / "a.tif"
        _write_dem(dem, 500_000.0, 0)
        _write_dem(tiles / "b.tif", 500_000.0 + 10.0 * _EDGE, 1)
        write = WriteOptions(jobs=1, overwrite=True)
        as_float = WriteOptions(jobs=1, overwrite=True, dtype="float32")
        steps: list[tuple[str, Callable[[], object]]] = [
            (f"run ({DEFAULT_METHOD})", lambda: obscurance_file(str(dem), str(work / "m.tif"),
                                                              MethodOptions(), write)),
            ("run --dtype float32", lambda: obscurance_file(str(dem), str(work / "f.tif"),
                                                            MethodOptions(), as_float)),
            *((f"run --method {name}", functools.partial(
                obscurance_file, str(dem), str(work / f"{name}.tif"), MethodOptions(method=name),
                write)) for name in method_names() if name != DEFAULT_METHOD),
            ("run --method horizon --horizon-algorithm exact", lambda: obscurance_file(
                str(dem), str(work / "e.tif"),
                MethodOptions(method=HORIZON.name, horizon_algorithm="exact"), write)),
            ("relief --shadows", lambda: relief_file(
                str(dem), str(work / "r.tif"), MethodOptions(),
                ReliefOptions(shadows=True, lights=("315,45", "45,30,0.5")), write)),
            ("relief --multidirectional --shadows", lambda: relief_file(
                str(dem), str(work / "d.tif"), MethodOptions(),
                ReliefOptions(multidirectional=True, shadows=True), write)),
            ("batch", lambda: run_batch(plan_batch(
                [str(tiles)], MethodOptions(), write,
                BatchOptions(out_dir=str(work / "out")))[0])),
        ]
        for name, step in steps:
            if on_step is not None:
                on_step(name)
            step()
    _mark_every_run_ready(method_names())
    _done.append(WarmUp(time.perf_counter() - start, compiled_in_this_process(), location))
    return _done[0]
