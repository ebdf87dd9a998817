"""Where windows are computed: in-process, on worker threads, or on dask.

Parallelism follows rio-mucho: workers receive the input's description and the method once,
open the input once each, compute whole output windows and return ``(key, window, array)``;
the calling thread is the only writer. :func:`compute_with` is the one worker function, run
by one worker thread for ``jobs=1`` (so that the main thread stays free to handle Ctrl-C and
SIGTERM while a long kernel runs; in-process when called from another thread), by ``jobs``
worker threads (the compiled kernels and GDAL release the GIL, so threads compute in
parallel without copying results, and the process is loaded once) or by dask.

The readers share a :class:`~obscurance.io.blockcache.BlockCache` planned from the task list, so
the input blocks under overlapping halos are decoded once.

* :class:`WindowTask` names one output window: which output (``key``), the window in that
  output's grid and in the reader's, and the window to read for it; :func:`plan_tasks` makes
  them once, when a run or batch is planned (the block cache is planned from them, and the
  workers read them).
* :func:`compute_tasks` computes tasks in-process, on worker threads, or on a dask cluster,
  yielding :class:`WindowResult` in completion order.
"""

from __future__ import annotations

import threading
from collections.abc import Callable, Hashable, Iterable, Iterator
from concurrent.futures import FIRST_COMPLETED, ThreadPoolExecutor, wait
from dataclasses import dataclass
from itertools import islice
from typing import Any, NamedTuple

import numpy as np
from rasterio.errors import RasterioError
from rasterio.windows import Window

from .allocator import limit_malloc_arenas
from ..io.blockcache import BlockCache, cache_unit
from ..encoding import BandStatistics, encode_with_statistics
from ..errors import ObscuranceError
from ..methods import Method
from ..io.mosaic import MosaicInfo, TileReadError, open_reader
from ..io.reading import DemInfo
from .signals import in_main_thread, interrupted
from .tiling import clamped_read_window, crop_slices, global_origin

#: Bound of the decoded input blocks shared by worker threads, at most a quarter of the
#: memory limit (with 512-pixel blocks and :data:`STRIPE_WIDTH`: each block decoded 1.0-1.25
#: times; at least three units are kept).
DEFAULT_CACHE_BYTES = 32 * 1024 * 1024


@dataclass(frozen=True)
class WindowTask:
    """One output window to compute, with the windows it is computed from (see
    :func:`plan_tasks`: computed once, when the run or batch is planned).

    Attributes
    ----------
    key : hashable
        Which output the window belongs to.
    window : Window
        The window in the output's pixel grid.
    target : Window
        The same window in the reader's pixel grid (for a mosaic, the mosaic's).
    read : Window
        The window to read for it: ``target`` grown by the method's halo (never beyond the
        raster) and snapped to its lattice.
    """

    key: Hashable
    window: Window
    target: Window
    read: Window


def plan_tasks(grid: DemInfo, method: Method, windows: Iterable[Window], key: Hashable = 0,
               offset: tuple[int, int] = (0, 0)) -> list[WindowTask]:
    """The tasks of ``windows`` of output ``key``, each with the window to read for it.

    Parameters
    ----------
    grid : DemInfo
        The reader's grid (for a mosaic, the mosaic's :class:`DemInfo`).
    method : Method
        Its halo and lattice shape the read windows.
    windows : iterable of Window
        Windows in the output's pixel grid.
    key : hashable
    offset : (int, int)
        (row, column) of the output's pixel (0, 0) in ``grid`` (a tile's place in a mosaic).
    """
    origin = global_origin(grid.transform)
    halo, lattice = method.halo(), method.lattice()
    row, col = offset
    tasks = []
    for window in windows:
        target = Window(int(window.col_off) + col, int(window.row_off) + row,
                        int(window.width), int(window.height))
        tasks.append(WindowTask(key, window, target,
                                clamped_read_window(target, halo, lattice, origin, grid.width,
                                                    grid.height)))
    return tasks


class WindowResult(NamedTuple):
    """A computed window: encoded ``values`` and their statistics, or ``error`` (a one-line
    message) if it failed; ``bad_tile`` is the mosaic tile that could not be read, if that is
    why."""

    key: Hashable
    window: Window
    values: np.ndarray | None
    error: str | None = None
    statistics: BandStatistics | None = None
    bad_tile: int | None = None


# ---------------------------------------------------------------- worker side
def compute_with(reader: Any, method: Method, dtype: str, task: WindowTask) -> WindowResult:
    """Read ``task``'s read window from ``reader``, compute W, crop to the task's window,
    encode.

    Errors a user can cause (unreadable data, a window too large for the memory there is) are
    returned as the result's ``error``.
    """
    window, source = task.window, task.read
    origin = global_origin(reader.info.transform)
    try:
        dem, valid = reader.read(source)
        lattice_origin = (origin[0] + int(source.row_off), origin[1] + int(source.col_off))
        crop = crop_slices(task.target, source)
        w = method.compute(dem, valid, source, lattice_origin, crop)
        values, statistics = encode_with_statistics(w, dtype, method.product, dem,
                                                    (crop[0].start or 0, crop[1].start or 0))
    except TileReadError as exc:
        return WindowResult(task.key, window, None, str(exc).splitlines()[0], bad_tile=exc.tile)
    except (ObscuranceError, RasterioError) as exc:
        return WindowResult(task.key, window, None, str(exc).splitlines()[0])
    except MemoryError:
        return WindowResult(task.key, window, None, f"out of memory computing a window of "
                            f"{int(source.width)} x {int(source.height)} px (lower "
                            f"--memory-limit, --block-size or --jobs)")
    return WindowResult(task.key, window, values, statistics=statistics)


_CACHED_BYTES_PER_PIXEL = 5  # float32 heights and a bool mask
#: How far the decoded-block cache may grow beyond its budget to hold a row of strips.
STRIP_CACHE_FACTOR = 4


def shared_block_cache(source: Any, tasks: list[WindowTask], max_bytes: int) -> BlockCache:
    """A cache of decoded blocks for the reads of ``tasks`` (their read windows), in order: of
    one DEM band, or of the tiles of a mosaic (keyed by tile index).

    At most ``max_bytes``, but at least three units, and for a stripped input the rows one row
    of windows reads across the whole width, up to :data:`STRIP_CACHE_FACTOR` × ``max_bytes``
    (a wider stripped input decodes parts of its strips more than once: tile it for speed).
    """
    if isinstance(source, DemInfo):
        rasters = [(0, cache_unit(source.block_shape, source.width, source.height),
                    source.width, source.height)]
    else:  # a mosaic: its tiles, or its units (see MosaicInfo.cache_rasters)
        rasters = source.cache_rasters()
    reads = [task.read for task in tasks]
    tallest = max((int(w.height) for w in reads), default=0)
    budget = max_bytes
    for _, (rows, cols), width, _ in rasters:
        budget = max(budget, 3 * rows * cols * _CACHED_BYTES_PER_PIXEL)
        if cols >= width:
            # Strips: a row of windows reads the same rows of the whole width; holding them
            # (and the next units down) decodes each strip once.
            strips = (tallest + 2 * rows) * width * _CACHED_BYTES_PER_PIXEL
            budget = max(budget, min(strips, STRIP_CACHE_FACTOR * max_bytes))
    cache = BlockCache(budget)
    for key, unit, width, height in rasters:
        cache.add_raster(key, unit, width, height)
    if isinstance(source, DemInfo):
        cache.plan([(0, window)] for window in reads)
    else:
        cache.plan(source.cache_parts(window) for window in reads)
    return cache


_dask_local = threading.local()


def compute_task_dask(source: Any, method: Method, dtype: str, task: WindowTask) -> WindowResult:
    """The dask task: open the input (once per worker thread and source) and compute ``task``.

    ``source`` carries only paths and descriptions, so any worker that sees the same files
    (shared file system, /vsis3/, ...) can run it.
    """
    readers: dict = getattr(_dask_local, "readers", None) or {}
    _dask_local.readers = readers
    # A mosaic's gaps grow between passes (tiles found unreadable): a reader of the same
    # mosaic with fewer gaps would read a known-bad tile again.
    token = ((source.token, frozenset(source.gaps)) if isinstance(source, MosaicInfo)
             else repr(source))
    reader = readers.get(token)
    if reader is None:
        for old in readers.values():
            old.close()
        readers.clear()
        reader = readers[token] = open_reader(source)
    return compute_with(reader, method, dtype, task)


# ---------------------------------------------------------------- parent side
def _results_in_process(source: Any, method: Method, dtype: str, tasks: list[WindowTask],
                        cache_bytes: int) -> Iterator[WindowResult]:
    reader = open_reader(source, shared_block_cache(source, tasks, cache_bytes))
    try:
        for task in tasks:
            yield compute_with(reader, method, dtype, task)
    finally:
        reader.close()


def _results_in_threads(source: Any, method: Method, dtype: str, tasks: list[WindowTask],
                        jobs: int, cache_bytes: int) -> Iterator[WindowResult]:
    """Worker threads, each with its own reader; the kernels and GDAL release the GIL.

    The readers share one :class:`BlockCache` of at most ``cache_bytes``.
    """
    limit_malloc_arenas()
    local = threading.local()
    readers: list = []
    lock = threading.Lock()
    cache = shared_block_cache(source, tasks, cache_bytes)

    def work(run: list[WindowTask]) -> list[WindowResult]:
        reader = getattr(local, "reader", None)
        if reader is None:
            reader = local.reader = open_reader(source, cache)
            with lock:
                readers.append(reader)
        return [compute_with(reader, method, dtype, task) for task in run]

    runs = [[task] for task in tasks]  # no transfer cost: one window per task balances best
    pool = ThreadPoolExecutor(max_workers=jobs, thread_name_prefix="obscurance")
    try:
        for finished in _bounded(runs, lambda run: pool.submit(work, run), 2 * jobs,
                                 lambda pending: wait(pending, return_when=FIRST_COMPLETED)):
            yield from finished
    finally:
        # Interrupted, the kernels still running are abandoned (the process is ending): a
        # long kernel must not hold Ctrl-C back.
        abandon = interrupted()
        pool.shutdown(wait=not abandon, cancel_futures=True)
        if not abandon:
            for reader in readers:
                reader.close()


def _bounded(tasks: Iterable, submit: Callable, in_flight: int,
             wait_some: Callable) -> Iterator:
    """Submit tasks in order keeping at most ``in_flight`` pending; yield results as done."""
    pending: set = set()
    queue = iter(tasks)
    for task in queue:
        pending.add(submit(task))
        if len(pending) >= in_flight:
            break
    while pending:
        done, pending = wait_some(pending)
        for future in done:
            yield future.result()
            nxt = next(queue, None)
            if nxt is not None:
                pending.add(submit(nxt))


def _results_on_dask(source: Any, method: Method, dtype: str, tasks: list[WindowTask],
                     scheduler: str) -> Iterator[WindowResult]:
    try:
        from distributed import Client, as_completed
    except ImportError:
        raise ObscuranceError("--scheduler needs dask.distributed: "
                              "pip install 'obscurance[dask]'") from None
    try:
        # connection timeout: dask's distributed.comm.timeouts.connect (30 s by default)
        client = Client(scheduler, set_as_default=False)
    except (OSError, TimeoutError, ValueError) as exc:
        raise ObscuranceError(f"cannot connect to the dask scheduler {scheduler}: "
                              f"{str(exc).splitlines()[0] if str(exc) else exc!r}") from None
    try:
        threads = sum(client.nthreads().values()) or 1
        # hash=False: a key of its own for each pass (a mosaic's gaps grow between passes)
        [shared] = client.scatter([source], broadcast=True, hash=False)

        def submit(task: WindowTask):
            return client.submit(compute_task_dask, shared, method, dtype, task, pure=False)

        queue = iter(tasks)
        completed = as_completed([submit(task) for task in islice(queue, 2 * threads)],
                                 loop=client.loop)
        for future in completed:
            try:
                result = future.result()
            except (ObscuranceError, RasterioError, MemoryError):
                raise
            except Exception as exc:  # noqa: BLE001 - the cluster's own failures
                # (a worker lost, a task cancelled): one line, not dask's traceback
                raise ObscuranceError(f"the dask cluster at {scheduler} failed: "
                                      f"{type(exc).__name__}: {exc}".rstrip(": ")) from None
            nxt = next(queue, None)
            if nxt is not None:
                completed.add(submit(nxt))
            yield result
    finally:
        client.close()


def compute_tasks(source: Any, method: Method, dtype: str, tasks: list[WindowTask],
                  jobs: int = 1, scheduler: str | None = None,
                  cache_bytes: int = DEFAULT_CACHE_BYTES) -> Iterator[WindowResult]:
    """Compute ``tasks`` with ``method`` on ``source``, yielding results as they complete.

    Parameters
    ----------
    source : DemInfo or MosaicInfo
        What to read (see :func:`obscurance.io.mosaic.open_reader`).
    method : Method
    dtype : str
        Output encoding, see :func:`~obscurance.encoding.encode_with_statistics`.
    tasks : list of WindowTask
        Submitted in this order, at most a few per worker in flight.
    jobs : int
        Local worker threads of this process (the kernels and GDAL release the GIL, results
        need no copying); 1: one worker thread, or this thread when it is not the main one.
    cache_bytes : int
        Bound of the decoded blocks the threads share (see :class:`BlockCache`).
    scheduler : str, optional
        Address of a dask.distributed scheduler: run the tasks on its workers instead.
    """
    if scheduler:
        return _results_on_dask(source, method, dtype, tasks, scheduler)
    if jobs <= 1 and not in_main_thread():
        return _results_in_process(source, method, dtype, tasks, cache_bytes)
    if jobs <= 1:  # one worker thread: the main thread stays free to handle signals
        return _results_in_threads(source, method, dtype, tasks, 1, cache_bytes)
    return _results_in_threads(source, method, dtype, tasks, jobs, cache_bytes)
