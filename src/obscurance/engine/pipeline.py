"""File to file: plan the windows, compute them (:mod:`obscurance.engine.workers`), write
atomically.

The machinery is shared by ``obscurance run`` (one output) and ``obscurance batch`` (one output
per tile of a mosaic):

* :func:`plan_windows`: the window edge and the workers a memory budget allows;
  :func:`plan_run` plans a run once (:class:`RunPlan`: the edge, the workers and the window
  tasks with their read windows); windows are visited in vertical stripes
  (:data:`STRIPE_WIDTH`) to keep the decoded-block cache small.
* :class:`OutputWriters` writes results into one :class:`~obscurance.io.geotiff.AtomicGeoTIFF` per
  key, opened at the key's first result and committed at its last, so that with tasks ordered
  key by key only a few outputs are open at once.
* :func:`compute_and_write` is the one write loop (results to writers, progress, signals) of
  :func:`run` (``obscurance run``) and of :func:`obscurance.batch.run_batch`.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Hashable
from dataclasses import dataclass, field
from typing import Any

from ..io.blockcache import cache_unit
from ..encoding import BandStatistics
from .workers import (DEFAULT_CACHE_BYTES, WindowResult, WindowTask, compute_tasks,
                      compute_with, plan_tasks, shared_block_cache)
from ..errors import ObscuranceError, ParameterError
from ..io.geotiff import AtomicGeoTIFF, OutputSpec, output_block_shape
from ..io.outputpaths import remove_quietly, temporary_path
from ..methods import Method
from ..io.mosaic import MosaicInfo
from ..io.reading import DemInfo
from .signals import terminate_as_interrupt
from .tiling import SMALL_BLOCKS, fit_windows, output_windows, window_bytes

__all__ = ["DEFAULT_CACHE_BYTES", "DEFAULT_MEMORY_LIMIT", "MIN_MEMORY_LIMIT",
           "OutputWriters", "ProgressCallback", "RunPlan", "RunSummary", "STRIPE_WIDTH",
           "WindowResult", "WindowTask", "cache_budget", "compute_and_write",
           "compute_tasks", "compute_with", "plan_run", "plan_tasks", "plan_windows", "run",
           "shared_block_cache", "stripe_width"]

#: Default budget for the working arrays of all windows in flight and the decoded-block cache.
DEFAULT_MEMORY_LIMIT = 128 * 1024 * 1024
#: The least ``memory_limit`` accepted (a quarter for the cache, windows of 16 px and more).
MIN_MEMORY_LIMIT = 16 * 1024 * 1024
#: Windows are visited in vertical stripes about this wide (pixels): the blocks under the
#: halos between one row of windows and the next are then few, whatever the raster's width.
STRIPE_WIDTH = 4096

ProgressCallback = Callable[[int, int], None]


@dataclass(frozen=True)
class RunPlan:
    """Everything a file-to-file run needs, planned once (see :func:`plan_run`).

    Attributes
    ----------
    dem : DemInfo
        The input band.
    method : Method
        The resolved method.
    output : OutputSpec
        Where and how to write.
    block_size : int
        Output window edge in pixels: the user's, or the largest the memory budget allows.
    jobs : int
        Workers used: no more than asked for, than there are windows, nor than fit in memory;
        1 computes on one worker thread (the main thread only writes).
    memory_limit : int
        Bytes for the working arrays of all windows in flight and the decoded-block cache
        (see :func:`cache_budget`).
    tasks : tuple of WindowTask
        The windows in the order they are computed, each with the window to read for it.
    """

    dem: DemInfo
    method: Method
    output: OutputSpec
    block_size: int
    jobs: int
    memory_limit: int
    tasks: tuple[WindowTask, ...]


def plan_run(dem: DemInfo, method: Method, output: OutputSpec, block_size: int | None = None,
             jobs: int = 1, memory_limit: int = DEFAULT_MEMORY_LIMIT) -> RunPlan:
    """Plan the windows of a run: their edge and the workers within ``memory_limit`` (see
    :func:`plan_windows`), in vertical stripes (:func:`stripe_width`), with their read
    windows.

    Parameters
    ----------
    block_size : int, optional
        The user's window edge; default the largest that fits.
    jobs : int
        Workers asked for.

    Raises
    ------
    ParameterError
        When no window fits in ``memory_limit``.
    ObscuranceError
        A window edge that is not positive.
    """
    # how many 512-pixel windows the raster has bounds the useful parallelism
    hint = max(1, -(-dem.width // 512) * -(-dem.height // 512))
    block, workers = plan_windows(block_size, output, method, memory_limit, min(jobs, hint),
                                  dem.width, dem.height)
    if block < 1:
        raise ObscuranceError(f"block size must be positive, not {block}")
    windows = list(output_windows(dem.width, dem.height, block, stripe=stripe_width(dem, block)))
    return RunPlan(dem=dem, method=method, output=output, block_size=block,
                   jobs=max(1, min(jobs, workers, len(windows))), memory_limit=memory_limit,
                   tasks=tuple(plan_tasks(dem, method, windows)))


def cache_budget(memory_limit: int) -> int:
    """The part of ``memory_limit`` for the decoded-block cache (the rest is for windows)."""
    return min(DEFAULT_CACHE_BYTES, memory_limit // 4)


def plan_windows(block_size: int | None, output: OutputSpec, method: Method, memory_limit: int,
                 workers: int, width: int, height: int) -> tuple[int, int]:
    """The window edge and the workers whose windows fit in ``memory_limit`` beside the cache.

    The halo is never larger than the raster (``width`` × ``height``: the mosaic in a batch);
    windows shrink as halos grow, then fewer workers compute at once.

    Raises
    ------
    ParameterError
        When even one window of 16 px (or the user's ``block_size``) cannot fit: the message
        says how much it needs and which option to lower.
    """
    rows, cols = output_block_shape(output.creation_options)
    budget = memory_limit - cache_budget(memory_limit)
    halo, lattice = method.halo(), method.lattice()
    user = int(block_size) if block_size else None
    fitted = fit_windows(budget, method.bytes_per_pixel, halo, lattice, width, height,
                         workers, multiple=cols if cols else 512, block=user,
                         threaded=getattr(method, "threaded", False))
    if fitted is not None:
        return fitted
    smallest = user or SMALL_BLOCKS[-1]
    need = window_bytes(smallest, method.bytes_per_pixel, halo, lattice, width, height)
    hx, hy = min(halo[0], width), min(halo[1], height)
    option = halo_option(method)
    # the halo one window of the smallest edge could have: (edge + 2 h)^2 * bytes <= budget
    reach = int((math.sqrt(max(budget, 0) / method.bytes_per_pixel) - smallest) // 2)
    per_halo = {"--radius": (1, ""), "--shadow-length": (1, "px"), "--piece-size": (3, "px")}
    pieces, unit = per_halo[option]
    hint = f" (to about {reach // pieces}{unit})" if reach // pieces >= 2 else ""
    lower = f"lower {option}{hint}" + (" or --block-size" if user else "")
    suggest = -(-(need + cache_budget(need * 2)) // 2 ** 20) + 1
    raise ParameterError(
        f"--memory-limit {memory_limit / 2 ** 20:g}MB: one window of {smallest} px with its "
        f"halo of {hx} x {hy} px needs {need / 2 ** 20:.0f} MB; {lower}, or raise "
        f"--memory-limit to at least {suggest}MB")


def halo_option(method: Method) -> str:
    """The option that sets ``method``'s halo (for messages)."""
    params = getattr(method, "params", None)
    if getattr(params, "shadows", False):
        inner = getattr(method, "inner", None)
        if inner is None or max(inner.halo()) < max(method.halo()):
            return "--shadow-length"
        method = inner
    inner = getattr(method, "inner", None)
    if inner is not None:
        method = inner
    return ("--radius" if type(method).__name__ in ("HorizonMethod", "SkyMethod")
            else "--piece-size")


@dataclass
class RunSummary:
    """What a run did."""

    output: str
    windows: int
    block_size: int
    jobs: int
    seconds: float
    statistics: dict[str, str] = field(default_factory=dict)
    band_statistics: BandStatistics | None = None


class OutputWriters:
    """Writes window results into one atomic GeoTIFF per key.

    An output is created at its first result and committed when its last expected window has
    been written; an output whose window failed is discarded (see :meth:`fail`). Leaving the
    context with an exception discards every output still open.

    Parameters
    ----------
    outputs : dict
        ``key -> (OutputSpec, DemInfo whose grid the output has, number of windows)``.
    """

    def __init__(self, outputs: dict[Hashable, tuple[OutputSpec, DemInfo, int]]):
        self._outputs = outputs
        self._open: dict[Hashable, AtomicGeoTIFF] = {}
        self._left = {key: count for key, (_, _, count) in outputs.items()}
        self.failed: dict[Hashable, str] = {}
        #: Mosaic tiles found unreadable (tile index -> message): their windows failed.
        self.unreadable: dict[int, str] = {}
        self.statistics: dict[Hashable, dict[str, str]] = {}
        #: The committed outputs' statistics as merged (for one display range of a batch).
        self.band_statistics: dict[Hashable, BandStatistics] = {}
        self.max_open = 0
        self._creating: str | None = None  # the temporary file of an output being created

    def __enter__(self) -> OutputWriters:
        return self

    def write(self, result: WindowResult) -> None:
        """Write one result (an error result fails its output; one that could not read a
        mosaic tile also records the tile in :attr:`unreadable`)."""
        key = result.key
        if result.bad_tile is not None:
            message = result.error or "unreadable"
            self.unreadable.setdefault(result.bad_tile, message)
            self.fail(key, message)
            return
        if key in self.failed:
            return
        if result.error is not None:
            self.fail(key, result.error)
            return
        out = self._open.get(key)
        if out is None:
            spec, like, _ = self._outputs[key]
            self._creating = temporary_path(spec.path)
            out = self._open[key] = AtomicGeoTIFF(spec, like, self._creating)
            self._creating = None
            self.max_open = max(self.max_open, len(self._open))
        assert result.values is not None  # no error: the window's values
        try:
            out.write(result.window, result.values, result.statistics)
        except BaseException as exc:
            self._open.pop(key).__exit__(type(exc), exc, None)
            raise
        self._left[key] -= 1
        if self._left[key] == 0:
            self._open.pop(key).__exit__(None, None, None)
            self.statistics[key] = out.statistics_tags
            self.band_statistics[key] = out.statistics

    def fail(self, key: Hashable, message: str) -> None:
        """Discard ``key``'s output and remember why."""
        self.failed[key] = message
        out = self._open.pop(key, None)
        if out is not None:
            error = ObscuranceError(message)
            out.__exit__(ObscuranceError, error, None)

    def __exit__(self, exc_type, exc, tb) -> None:
        error = exc if exc is not None else ObscuranceError("incomplete")
        if self._creating is not None:  # interrupted between creating and registering
            remove_quietly(self._creating, self._creating + ".aux.xml")
        for key in list(self._open):
            self._open.pop(key).__exit__(type(error), error, None)


def compute_and_write(source: DemInfo | MosaicInfo, method: Method, tasks: list[WindowTask],
                      outputs: dict[Hashable, tuple[OutputSpec, DemInfo, int]], jobs: int, *,
                      cache_bytes: int = DEFAULT_CACHE_BYTES,
                      scheduler: str | None = None, keep_going: bool = False,
                      progress: ProgressCallback | None = None, done: int = 0,
                      total: int | None = None, writers: Any = None) -> Any:
    """The one write loop of ``run`` and ``batch``: compute ``tasks`` (:func:`compute_tasks`)
    and write each result as it comes into its output (:class:`OutputWriters`).

    SIGINT and SIGTERM stop it between two results (every output still open is discarded).

    Parameters
    ----------
    source : DemInfo or MosaicInfo
        What the workers read.
    method : Method
    tasks : list of WindowTask
    outputs : dict
        ``key -> (OutputSpec, DemInfo whose grid it has, windows of that key in tasks)``.
    jobs, cache_bytes, scheduler :
        Where the windows are computed (see :func:`compute_tasks`).
    keep_going : bool
        False: the first failed window fails the whole run (raised). True (a batch): it fails
        only its output, as does an error writing it; the others go on.
    progress : callable, optional
        ``progress(done, total)`` after each window written.
    done, total : int
        The progress count before these tasks and its total (default ``done + len(tasks)``).
    writers : optional
        The writer to give the results to instead of an :class:`OutputWriters` of
        ``outputs`` (its interface; e.g. a batch's
        :class:`~obscurance.engine.tilewriters.TileWriters`,
        which cuts windows of the mosaic into tiles; with ``outputs`` empty, its ``dtype`` is
        the encoding).

    Returns
    -------
    OutputWriters
        Its ``statistics`` (outputs committed), ``failed`` and ``unreadable`` (tiles that could
        not be read) say what happened.

    Raises
    ------
    ObscuranceError
        Unless ``keep_going``, the first window that failed.
    """
    total = done + len(tasks) if total is None else total
    dtype = (next(iter(outputs.values()))[0].dtype if outputs
             else getattr(writers, "dtype", "uint8"))
    if writers is None:
        writers = OutputWriters(outputs)
    results = compute_tasks(source, method, dtype, tasks, jobs, scheduler, cache_bytes)
    with terminate_as_interrupt() as signals, writers:
        try:
            for result in results:
                signals.check()
                if not keep_going:
                    if result.error is not None:
                        raise ObscuranceError(result.error)
                    writers.write(result)
                else:
                    try:
                        writers.write(result)
                    except ObscuranceError as exc:
                        writers.fail(result.key, str(exc))
                done += 1
                if progress:
                    progress(done, total)
            signals.check()
        finally:
            close = getattr(results, "close", None)
            if close:
                close()
    return writers


def run(plan: RunPlan, progress: ProgressCallback | None = None) -> RunSummary:
    """Compute the method over the whole input and write the output atomically.

    Parameters
    ----------
    plan : RunPlan
    progress : callable, optional
        Called as ``progress(done_windows, total_windows)`` after each window is written.

    Returns
    -------
    RunSummary

    Raises
    ------
    ObscuranceError
        On bad input or output; the output is then left as it was.
    """
    start = time.perf_counter()
    tasks = list(plan.tasks)
    out = compute_and_write(plan.dem, plan.method, tasks, {0: (plan.output, plan.dem, len(tasks))},
                            plan.jobs, cache_bytes=cache_budget(plan.memory_limit), progress=progress)
    return RunSummary(output=plan.output.path, windows=len(tasks), block_size=plan.block_size,
                      jobs=plan.jobs, seconds=time.perf_counter() - start,
                      statistics=out.statistics.get(0, {}),
                      band_statistics=out.band_statistics.get(0))


def stripe_width(dem: DemInfo, block: int) -> int | None:
    """The width of the stripes windows are visited in (see :data:`STRIPE_WIDTH`): none for a
    stripped input, whose every cache unit spans the raster's width."""
    if cache_unit(dem.block_shape, dem.width, dem.height)[1] >= dem.width:
        return None
    return -(-STRIPE_WIDTH // block) * block

