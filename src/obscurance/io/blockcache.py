"""Decoded input blocks shared by the worker threads of one process.

Windows read with halos overlap, and a compressed GeoTIFF is decoded a whole block at a time,
so without sharing, every block a halo touches is decoded again by the next window: 1.7–2.8
times the decoding of the raster itself, the largest single cost of a run. A
:class:`BlockCache` is built from the list of windows the run will read; it decodes each
block once, hands it to every read that needs it, and drops it after the last one. It is
bounded (``max_bytes``): when it is full, the block whose next planned read is farthest away
is dropped (Belady's rule), and decoded again when that read comes.

Nothing here opens a file: the reader passes the function that decodes one block.
"""

from __future__ import annotations

import math
import threading
from collections import OrderedDict, deque
from collections.abc import Callable, Hashable, Iterable, Iterator

import numpy as np
from rasterio.windows import Window

#: Smallest cache unit edge in pixels (or the raster's): small tiles are grouped into units.
MIN_UNIT = 256
#: Smallest cache unit in pixels: strips are grouped into units of at least this many pixels.
MIN_UNIT_PIXELS = 65536
#: Blocks larger than this (pixels; a whole-image strip, say) are not cached whole: they are
#: read in squares of 2 × :data:`MIN_UNIT` pixels, as GDAL would read them without the cache.
MAX_BLOCK_PIXELS = 4 * 1024 * 1024

Decoded = tuple[np.ndarray, np.ndarray]  # (float32 values, bool valid)


def cache_unit(block_shape: tuple[int, int], width: int, height: int) -> tuple[int, int]:
    """The (rows, cols) of one cache unit: whole input blocks, so that a unit never splits a
    block; at least :data:`MIN_UNIT` columns and :data:`MIN_UNIT_PIXELS` pixels (or the
    raster's size). A 512×512 tile is one unit; strips of a 8192-pixel-wide raster go by 8.
    An unknown (0) or huge block shape gives 512×512 units."""
    rows, cols = (int(n) for n in block_shape)
    if rows <= 0 or cols <= 0 or rows * cols > MAX_BLOCK_PIXELS:
        return min(2 * MIN_UNIT, max(height, 1)), min(2 * MIN_UNIT, max(width, 1))

    def whole(block: int, size: int, at_least: int) -> int:
        block = max(1, min(int(block) or size, size))
        return min(block * math.ceil(at_least / block), max(size, 1))

    cols = whole(block_shape[1], width, MIN_UNIT)
    rows = whole(block_shape[0], height, max(MIN_UNIT if cols < width else 1,
                                             math.ceil(MIN_UNIT_PIXELS / cols)))
    return rows, cols


class _Entry:
    __slots__ = ("ready", "data", "nbytes")

    def __init__(self) -> None:
        self.ready = threading.Event()
        self.data: Decoded | None = None
        self.nbytes = 0


class BlockCache:
    """Decoded units of raster bands, each kept until the last planned read that needs it.

    One cache serves one raster (a DEM band) or many (the tiles of a mosaic), each known by a
    key: :meth:`add_raster` describes them, :meth:`plan` lists the reads to come.

    Parameters
    ----------
    max_bytes : int
        The most decoded data to hold; beyond it, the units needed last are dropped.

    Notes
    -----
    Reads are assumed to come roughly in the planned order (a few in flight at once); the
    order only affects which unit is dropped when the cache is full, never the data.
    """

    def __init__(self, max_bytes: int):
        self.max_bytes = max_bytes
        self._grids: dict[Hashable, tuple[tuple[int, int], int, int]] = {}
        # positions in the plan of the reads still to come, per (raster, row, col) unit
        self._plan: dict[tuple, deque[int]] = {}
        self._entries: OrderedDict[tuple, _Entry] = OrderedDict()
        self._lock = threading.Lock()
        self._bytes = 0
        self.decoded = 0  # units decoded, for tests and benchmarks

    def add_raster(self, raster: Hashable, unit: tuple[int, int], width: int,
                   height: int) -> None:
        """Describe raster ``raster``: its size and its unit (see :func:`cache_unit`)."""
        self._grids[raster] = (unit, width, height)

    def plan(self, reads: Iterable[Iterable[tuple[Hashable, Window]]]) -> None:
        """Add reads to come, in order; each read is a list of (raster, window) parts
        (parts outside a raster are ignored)."""
        position = max((p[-1] for p in self._plan.values() if p), default=-1) + 1
        for parts in reads:
            for raster, window in parts:
                for index in self.units(raster, window):
                    self._plan.setdefault((raster, *index), deque()).append(position)
            position += 1

    def units(self, raster: Hashable, window: Window) -> Iterator[tuple[int, int]]:
        """(row, col) indices of the units ``window`` touches inside raster ``raster``."""
        (ur, uc), width, height = self._grids[raster]
        r0 = max(int(window.row_off), 0)
        c0 = max(int(window.col_off), 0)
        r1 = min(int(window.row_off + window.height), height)
        c1 = min(int(window.col_off + window.width), width)
        if r1 <= r0 or c1 <= c0:
            return
        for i in range(r0 // ur, (r1 - 1) // ur + 1):
            for j in range(c0 // uc, (c1 - 1) // uc + 1):
                yield i, j

    def unit_window(self, raster: Hashable, index: tuple[int, int]) -> Window:
        """The window of unit ``index`` in raster ``raster``."""
        (ur, uc), width, height = self._grids[raster]
        row, col = index[0] * ur, index[1] * uc
        return Window(col, row, min(uc, width - col), min(ur, height - row))

    def read(self, raster: Hashable, window: Window,
             decode: Callable[[Window], Decoded]) -> Decoded:
        """Assemble ``window`` (inside raster ``raster``) from its units, decoding the missing
        ones with ``decode(unit_window) -> (values, valid)``."""
        rows, cols = int(window.height), int(window.width)
        values = np.empty((rows, cols), dtype=np.float32)
        valid = np.empty((rows, cols), dtype=bool)
        for unit_index in list(self.units(raster, window)):
            index = (raster, *unit_index)
            unit = self.unit_window(raster, unit_index)
            data = self._acquire(index, unit, decode)
            r0 = int(unit.row_off - window.row_off)
            c0 = int(unit.col_off - window.col_off)
            # the overlap of the unit and the window, in each one's coordinates
            top, left = max(r0, 0), max(c0, 0)
            bottom = min(r0 + int(unit.height), rows)
            right = min(c0 + int(unit.width), cols)
            src = (slice(top - r0, bottom - r0), slice(left - c0, right - c0))
            values[top:bottom, left:right] = data[0][src]
            valid[top:bottom, left:right] = data[1][src]
            self._release(index)
        return values, valid

    def _acquire(self, index: tuple, unit: Window,
                 decode: Callable[[Window], Decoded]) -> Decoded:
        with self._lock:
            entry = self._entries.get(index)
            owner = entry is None
            if entry is None:
                entry = self._entries[index] = _Entry()
        if not owner:
            entry.ready.wait()
            if entry.data is not None:
                return entry.data
            return decode(unit)  # the owner failed: let this read fail (or succeed) alone
        try:
            data = decode(unit)
        except BaseException:
            with self._lock:
                self._entries.pop(index, None)
            entry.ready.set()
            raise
        with self._lock:
            self.decoded += 1
            entry.data = data
            entry.nbytes = data[0].nbytes + data[1].nbytes
            self._bytes += entry.nbytes
            entry.ready.set()
            if not self._plan.get(index):  # not planned: used by this read only
                self._drop(index)
            self._trim()
        return data

    def _release(self, index: tuple) -> None:
        with self._lock:
            plan = self._plan.get(index)
            if plan:
                plan.popleft()
            if not plan:
                self._plan.pop(index, None)
                if index in self._entries and self._entries[index].ready.is_set():
                    self._drop(index)

    def _drop(self, index: tuple) -> None:
        # a reader waiting on the entry keeps its own reference to the data
        self._bytes -= self._entries.pop(index).nbytes

    def _trim(self) -> None:
        """While over budget, drop the decoded unit whose next planned read is farthest away
        (the lock is held)."""
        while self._bytes > self.max_bytes:
            ready = [index for index, entry in self._entries.items() if entry.ready.is_set()]
            if not ready:
                return
            self._drop(max(ready, key=self._next_use))

    def _next_use(self, index: tuple) -> float:
        plan = self._plan.get(index)
        return plan[0] if plan else math.inf

    @property
    def nbytes(self) -> int:
        """Decoded bytes held now."""
        return self._bytes
