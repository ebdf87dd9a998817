"""File to file: read windows with halos, compute, crop, encode, write — serial or in parallel.

Parallelism follows rio-mucho: worker processes receive the input's description and the
method once (:func:`_init_worker` opens the dataset once per process), compute whole output
windows and return ``(window, array)``; the parent process is the only writer. ``jobs=1`` runs
the very same worker function in-process.
"""

from __future__ import annotations

import multiprocessing
import signal
import time
from collections.abc import Callable, Iterator
import threading
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass, field

import numpy as np
from rasterio.windows import Window

from . import __version__
from .encoding import encode
from .errors import ObscuranceError
from .io import AtomicGeoTIFF, DemInfo, DemReader, OutputSpec, output_block_shape
from .methods import Method
from .tiling import block_size_for, crop_slices, global_origin, output_windows, read_window

#: Default budget for the working arrays of all windows in flight.
DEFAULT_MEMORY_LIMIT = 512 * 1024 * 1024

ProgressCallback = Callable[[int, int], None]


@dataclass(frozen=True)
class RunPlan:
    """Everything a file-to-file run needs.

    Attributes
    ----------
    dem : DemInfo
        The input band.
    method : Method
        The resolved method.
    output : OutputSpec
        Where and how to write.
    block_size : int or None
        Output window edge in pixels; None derives it from ``memory_limit``.
    jobs : int
        Worker processes; 1 runs in-process.
    memory_limit : int
        Bytes for the working arrays of all windows in flight.
    """

    dem: DemInfo
    method: Method
    output: OutputSpec
    block_size: int | None = None
    jobs: int = 1
    memory_limit: int = DEFAULT_MEMORY_LIMIT

    def resolved_block_size(self) -> int:
        """The window edge used: the user's, or the largest the memory budget allows."""
        if self.block_size:
            return int(self.block_size)
        rows, cols = output_block_shape(self.output.creation_options)
        multiple = cols if cols else 512
        return block_size_for(self.memory_limit, self.method.bytes_per_pixel,
                              self.method.halo(), min(self.jobs, self.window_count_hint()),
                              multiple=multiple)

    def window_count_hint(self) -> int:
        """How many 512-pixel windows the raster has (bounds the useful parallelism)."""
        return max(1, -(-self.dem.width // 512) * -(-self.dem.height // 512))


@dataclass
class RunSummary:
    """What a run did."""

    output: str
    windows: int
    block_size: int
    jobs: int
    seconds: float
    statistics: dict[str, str] = field(default_factory=dict)


# ---------------------------------------------------------------- worker side
_worker_state: dict[str, object] = {}

#: Results one task may hold before returning them (bounds worker memory).
TASK_RESULT_BYTES = 64 * 1024 * 1024


def _init_worker(dem: DemInfo, method: Method, dtype: str, ready=None) -> None:  # noqa: ANN001
    """Open the input once for this process and keep the method."""
    if multiprocessing.parent_process() is not None:
        signal.signal(signal.SIGINT, signal.SIG_IGN)  # the parent handles Ctrl-C
        _single_threaded_kernels()
    old = _worker_state.get("reader")
    if old is not None:
        old.close()
    _worker_state.update(reader=DemReader(dem), method=method, dtype=dtype)
    if ready is not None:
        try:
            ready.wait(timeout=STARTUP_TIMEOUT)
        except threading.BrokenBarrierError:
            pass


def _single_threaded_kernels() -> None:
    """Worker processes are the parallelism: numba's own threads would oversubscribe."""
    try:
        import numba

        numba.set_num_threads(1)
    except (ImportError, ValueError):  # pragma: no cover
        pass


def _close_worker() -> None:
    reader = _worker_state.pop("reader", None)
    if reader is not None:
        reader.close()
    _worker_state.clear()


def compute_window(window: Window) -> tuple[Window, np.ndarray]:
    """Read ``window`` with its method's halo, compute W, crop and encode it."""
    reader: DemReader = _worker_state["reader"]  # type: ignore[assignment]
    method: Method = _worker_state["method"]  # type: ignore[assignment]
    origin = global_origin(reader.info.transform)
    source = read_window(window, method.halo(), method.lattice(), origin)
    dem, valid = reader.read(source)
    lattice_origin = (origin[0] + int(source.row_off), origin[1] + int(source.col_off))
    w = method.compute(dem, valid, source, lattice_origin, crop_slices(window, source))
    return window, encode(w, _worker_state["dtype"])  # type: ignore[arg-type]


def compute_windows(windows: list[Window]) -> list[tuple[Window, np.ndarray]]:
    """:func:`compute_window` for consecutive windows of one band, in order.

    Neighbouring windows share the input blocks of their halos; done by one process in a row,
    those blocks come from that process's GDAL block cache instead of being decompressed again.
    """
    return [compute_window(window) for window in windows]


# ---------------------------------------------------------------- parent side
STARTUP_TIMEOUT = 120.0


def group_windows(windows: list[Window], bytes_per_window: int) -> list[list[Window]]:
    """Group row-major windows into tasks: runs along one band, bounded in result size."""
    per_task = max(1, TASK_RESULT_BYTES // max(bytes_per_window, 1))
    tasks: list[list[Window]] = []
    for window in windows:
        last = tasks[-1] if tasks else None
        if (last and last[-1].row_off == window.row_off and len(last) < per_task):
            last.append(window)
        else:
            tasks.append([window])
    return tasks


def _results_in_process(plan: RunPlan, tasks: list[list[Window]]
                        ) -> Iterator[list[tuple[Window, np.ndarray]]]:
    _init_worker(plan.dem, plan.method, plan.output.dtype)
    try:
        for task in tasks:
            yield compute_windows(task)
    finally:
        _close_worker()


def _results_in_pool(plan: RunPlan, tasks: list[list[Window]]
                     ) -> Iterator[list[tuple[Window, np.ndarray]]]:
    from multiprocessing import forkserver

    context = multiprocessing.get_context("forkserver")
    context.set_forkserver_preload(["obscurance.pipeline"])
    forkserver.ensure_running()
    ready = context.Barrier(plan.jobs + 1)
    pending: set = set()
    queue = iter(tasks)
    pool = None
    try:
        # An interruption while workers are being started would leave a half-started worker
        # to die noisily; it is held back until they are all up, then raised.
        with _deferred_interrupts():
            pool = ProcessPoolExecutor(max_workers=plan.jobs, mp_context=context,
                                       initializer=_init_worker,
                                       initargs=(plan.dem, plan.method, plan.output.dtype, ready))
            for task in queue:
                pending.add(pool.submit(compute_windows, task))
                if len(pending) >= 2 * plan.jobs:
                    break
            try:
                ready.wait(timeout=STARTUP_TIMEOUT)
            except threading.BrokenBarrierError:
                pass
        while pending:
            done, pending = wait(pending, return_when=FIRST_COMPLETED)
            for future in done:
                try:
                    yield future.result()
                except BrokenProcessPool:
                    raise ObscuranceError("a worker process died (out of memory?)") from None
                nxt = next(queue, None)
                if nxt is not None:
                    pending.add(pool.submit(compute_windows, nxt))
    finally:
        if pool is not None:
            pool.shutdown(wait=True, cancel_futures=True)
        del ready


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
    block = plan.resolved_block_size()
    if block < 1:
        raise ObscuranceError(f"block size must be positive, not {block}")
    windows = list(output_windows(plan.dem.width, plan.dem.height, block))
    spec = plan.output
    tasks = group_windows(windows, block * block * np.dtype(spec.dtype).itemsize)
    jobs = max(1, min(plan.jobs, len(tasks)))
    tags = {**spec.tags, "OBSCURANCE_VERSION": __version__}
    spec = OutputSpec(spec.path, spec.dtype, spec.creation_options, spec.overwrite,
                      spec.description, tags)
    results = (_results_in_process if jobs == 1 else _results_in_pool)(
        RunPlan(plan.dem, plan.method, spec, block, jobs, plan.memory_limit), tasks)
    done = 0
    with _terminate_as_interrupt(), AtomicGeoTIFF(spec, plan.dem) as out:
        try:
            for finished in results:
                for window, values in finished:
                    out.write(window, values)
                done += len(finished)
                if progress:
                    progress(done, len(windows))
        finally:
            close = getattr(results, "close", None)
            if close:
                close()
        statistics = out.statistics.tags()
    return RunSummary(output=spec.path, windows=len(windows), block_size=block, jobs=jobs,
                      seconds=time.perf_counter() - start, statistics=statistics)


class _deferred_interrupts:
    """Within the block, SIGINT and SIGTERM are recorded; on leaving, KeyboardInterrupt."""

    def __enter__(self) -> None:
        self._received: list[int] = []
        self._previous = {}
        if not _in_main_thread():
            return
        for signum in (signal.SIGINT, signal.SIGTERM):
            if signal.getsignal(signum) is not signal.SIG_IGN:
                self._previous[signum] = signal.signal(signum, self._record)

    def _record(self, signum, frame):  # noqa: ANN001 - signal handler signature
        self._received.append(signum)

    def __exit__(self, exc_type, *exc: object) -> None:
        for signum, handler in self._previous.items():
            signal.signal(signum, handler)
        if self._received and exc_type is None:
            raise KeyboardInterrupt


class _terminate_as_interrupt:
    """Within the block, SIGTERM raises KeyboardInterrupt so that cleanup runs."""

    def __enter__(self) -> None:
        self._previous = None
        if _in_main_thread():
            self._previous = signal.signal(signal.SIGTERM, self._raise)

    @staticmethod
    def _raise(signum, frame):  # noqa: ANN001 - signal handler signature
        raise KeyboardInterrupt

    def __exit__(self, *exc: object) -> None:
        if self._previous is not None:
            signal.signal(signal.SIGTERM, self._previous)


def _in_main_thread() -> bool:
    return threading.current_thread() is threading.main_thread()
