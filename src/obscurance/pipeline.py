"""File to file: read windows with halos, compute, crop, encode, write — serial or in parallel.

Parallelism follows rio-mucho: worker processes receive the input's description and the
method once (:func:`_init_worker` opens the dataset once per process), compute whole output
windows and return ``(window, array)``; the parent process is the only writer. ``jobs=1`` runs
the very same worker function in-process.
"""

from __future__ import annotations

import dataclasses
import multiprocessing
import signal
import time
from collections.abc import Callable, Iterator
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from dataclasses import dataclass, field

import numpy as np
from rasterio.windows import Window

from . import __version__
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


def encode(w: np.ndarray, dtype: str) -> np.ndarray:
    """Encode W for output: byte 1..255 (``1 + round(254 W)``, 0 nodata) or float32 (-9999)."""
    invalid = ~np.isfinite(w)
    w = np.clip(np.where(invalid, 0.0, w), 0.0, 1.0).astype(np.float32, copy=False)
    if dtype == "uint8":
        return np.where(invalid, np.uint8(0),
                        (np.rint(w * np.float32(254.0)) + 1).astype(np.uint8))
    return np.where(invalid, np.float32(-9999.0), w)


# ---------------------------------------------------------------- worker side
_worker_state: dict[str, object] = {}


def _init_worker(dem: DemInfo, method: Method, dtype: str) -> None:
    """Open the input once for this process and keep the method."""
    if multiprocessing.parent_process() is not None:
        signal.signal(signal.SIGINT, signal.SIG_IGN)  # the parent handles Ctrl-C
    old = _worker_state.get("reader")
    if old is not None:
        old.close()
    _worker_state.update(reader=DemReader(dem), method=method, dtype=dtype)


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
    w = method.compute(dem, valid, source, lattice_origin)
    return window, encode(w[crop_slices(window, source)], _worker_state["dtype"])  # type: ignore[arg-type]


# ---------------------------------------------------------------- parent side
def _results_in_process(plan: RunPlan, windows: list[Window]) -> Iterator[tuple[Window, np.ndarray]]:
    _init_worker(plan.dem, plan.method, plan.output.dtype)
    try:
        for window in windows:
            yield compute_window(window)
    finally:
        _close_worker()


def _results_in_pool(plan: RunPlan, windows: list[Window]) -> Iterator[tuple[Window, np.ndarray]]:
    context = multiprocessing.get_context("forkserver")
    context.set_forkserver_preload(["obscurance.pipeline"])
    in_flight_max = 2 * plan.jobs
    pool = ProcessPoolExecutor(max_workers=plan.jobs, mp_context=context,
                               initializer=_init_worker,
                               initargs=(plan.dem, plan.method, plan.output.dtype))
    try:
        pending: set = set()
        queue = iter(windows)
        for window in queue:
            pending.add(pool.submit(compute_window, window))
            if len(pending) >= in_flight_max:
                break
        while pending:
            done, pending = wait(pending, return_when=FIRST_COMPLETED)
            for future in done:
                yield future.result()
                nxt = next(queue, None)
                if nxt is not None:
                    pending.add(pool.submit(compute_window, nxt))
    finally:
        pool.shutdown(wait=True, cancel_futures=True)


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
    jobs = max(1, min(plan.jobs, len(windows)))
    spec = plan.output
    tags = {**spec.tags, "OBSCURANCE_VERSION": __version__}
    spec = dataclasses.replace(spec, tags=tags)
    results = (_results_in_process if jobs == 1 else _results_in_pool)(
        RunPlan(plan.dem, plan.method, spec, block, jobs, plan.memory_limit), windows)
    with _terminate_as_interrupt(), AtomicGeoTIFF(spec, plan.dem) as out:
        try:
            for done, (window, values) in enumerate(results, start=1):
                out.write(window, values)
                if progress:
                    progress(done, len(windows))
        finally:
            close = getattr(results, "close", None)
            if close:
                close()
        statistics = out.statistics.tags()
    return RunSummary(output=spec.path, windows=len(windows), block_size=block, jobs=jobs,
                      seconds=time.perf_counter() - start, statistics=statistics)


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
    import threading

    return threading.current_thread() is threading.main_thread()
