"""Window arithmetic on :mod:`rasterio.windows`: output windows, halos, lattice anchoring.

Pure functions: nothing here opens a file.

The *global lattice index* of a pixel is its column (row) counted from the CRS origin in
whole pixels: ``floor(x0 / dx) + col``. Separate rasters on one grid share it, which is what
lets pieces of the spline method line up across windows, files and tiles.
"""

from __future__ import annotations

import math
from collections.abc import Iterator

from rasterio.windows import Window

#: Tolerance when a grid origin is meant to be a whole number of pixels from the CRS origin.
_ORIGIN_EPS = 1e-6


def global_origin(transform) -> tuple[int, int]:
    """Global (row, column) lattice index of pixel (0, 0) of a north-up raster."""
    col = math.floor(transform.c / transform.a + _ORIGIN_EPS)
    row = math.floor(transform.f / transform.e + _ORIGIN_EPS)
    return row, col


def output_windows(width: int, height: int, block: int,
                   stripe: int | None = None) -> Iterator[Window]:
    """Windows of at most ``block`` × ``block`` pixels covering the raster.

    Row-major; with ``stripe`` (a multiple of ``block``), row-major within vertical stripes
    ``stripe`` pixels wide, taken left to right.
    """
    stripe = max(1, width if not stripe or stripe >= width else stripe)
    for left in range(0, width, stripe):
        right = min(left + stripe, width)
        for row in range(0, height, block):
            for col in range(left, right, block):
                yield Window(col, row, min(block, right - col), min(block, height - row))


def read_window(window: Window, halo: tuple[int, int], lattice: tuple[int, int],
                origin: tuple[int, int]) -> Window:
    """The window to read for ``window``: grown by ``halo`` and snapped out to the lattice.

    Parameters
    ----------
    window : Window
        Output window in raster pixel coordinates.
    halo : (int, int)
        Context (x, y) in pixels the method needs on each side.
    lattice : (int, int)
        Period (x, y) the read window must be aligned to in global lattice indices.
    origin : (int, int)
        Global (row, column) of the raster's pixel (0, 0), see :func:`global_origin`.

    Returns
    -------
    Window
        May extend beyond the raster (negative offsets, past the far edge).
    """
    hx, hy = halo
    lx, ly = lattice
    col0 = int(window.col_off) - hx
    row0 = int(window.row_off) - hy
    col1 = int(window.col_off + window.width) + hx
    row1 = int(window.row_off + window.height) + hy
    col0 = _snap_down(col0 + origin[1], lx) - origin[1]
    row0 = _snap_down(row0 + origin[0], ly) - origin[0]
    col1 = -_snap_down(-(col1 + origin[1]), lx) - origin[1]
    row1 = -_snap_down(-(row1 + origin[0]), ly) - origin[0]
    return Window(col0, row0, col1 - col0, row1 - row0)


def _snap_down(value: int, period: int) -> int:
    return (value // period) * period


def crop_slices(window: Window, within: Window) -> tuple[slice, slice]:
    """Array slices selecting ``window`` from an array read for ``within``."""
    r0 = int(window.row_off - within.row_off)
    c0 = int(window.col_off - within.col_off)
    return slice(r0, r0 + int(window.height)), slice(c0, c0 + int(window.width))


def block_size_for(memory_bytes: int, bytes_per_pixel: float, halo: tuple[int, int],
                   workers: int, multiple: int = 512, largest: int = 8192) -> int:
    """The largest window edge (a multiple of ``multiple``) whose working set fits.

    Each of ``workers`` concurrent windows holds ``(block + 2*halo)^2 * bytes_per_pixel``.
    Never below ``multiple`` (or 256 when ``multiple`` is larger).
    """
    per_worker = memory_bytes / max(workers, 1)
    edge = math.sqrt(per_worker / bytes_per_pixel) - 2 * max(halo)
    block = int(edge // multiple) * multiple
    return max(min(block, largest), multiple)


#: Relative tolerance for pixel sizes that are meant to be equal.
PIXEL_SIZE_RTOL = 1e-9


def same_pixel_size(transform, reference, rtol: float = PIXEL_SIZE_RTOL) -> bool:
    """Whether two north-up transforms have the same pixel size (relative tolerance)."""
    return (math.isclose(transform.a, reference.a, rel_tol=rtol)
            and math.isclose(transform.e, reference.e, rel_tol=rtol))


def grid_offset(transform, reference, eps: float = _ORIGIN_EPS) -> tuple[int, int] | None:
    """(row, column) of ``transform``'s pixel (0, 0) in ``reference``'s grid.

    None when the origin is not a whole number of ``reference`` pixels away (within ``eps``
    pixels), i.e. the grids are not aligned. Both transforms must be north-up with the same
    pixel size (see :func:`same_pixel_size`).
    """
    col = (transform.c - reference.c) / reference.a
    row = (transform.f - reference.f) / reference.e
    if abs(col - round(col)) > eps or abs(row - round(row)) > eps:
        return None
    return int(round(row)), int(round(col))


def mosaic_extent(offsets: list[tuple[int, int]], shapes: list[tuple[int, int]]
                  ) -> tuple[int, int, int, int]:
    """The union of tiles: (row0, col0, height, width) in the reference grid.

    ``offsets`` are the tiles' (row, column) from :func:`grid_offset`, ``shapes`` their
    (height, width).
    """
    row0 = min(r for r, _ in offsets)
    col0 = min(c for _, c in offsets)
    row1 = max(r + h for (r, _), (h, _) in zip(offsets, shapes))
    col1 = max(c + w for (_, c), (_, w) in zip(offsets, shapes))
    return row0, col0, row1 - row0, col1 - col0


def clamped_read_window(window: Window, halo: tuple[int, int], lattice: tuple[int, int],
                        origin: tuple[int, int], width: int, height: int) -> Window:
    """:func:`read_window`, never reaching beyond the raster (``width`` × ``height``)
    by more than the lattice's snapping.

    Everything beyond the raster is nodata, which every method treats as it treats the end of
    its array: the read window is :func:`read_window`'s intersected with the raster snapped
    out to the lattice. A halo longer than the raster (a radius or shadow length past it)
    therefore reads, costs and gives the same as one just reaching across it, and a window
    near an edge reads no padding.
    """
    hx, hy = halo
    read = read_window(window, (min(hx, width), min(hy, height)), lattice, origin)
    col0, row0 = int(read.col_off), int(read.row_off)
    col1, row1 = col0 + int(read.width), row0 + int(read.height)
    lx, ly = lattice
    col0 = max(col0, _snap_down(origin[1], lx) - origin[1])
    col1 = min(col1, -_snap_down(-(width + origin[1]), lx) - origin[1])
    row0 = max(row0, _snap_down(origin[0], ly) - origin[0])
    row1 = min(row1, -_snap_down(-(height + origin[0]), ly) - origin[0])
    return Window(col0, row0, col1 - col0, row1 - row0)


def read_extent(block: int, halo: tuple[int, int], lattice: tuple[int, int], width: int,
                height: int) -> tuple[int, int]:
    """(columns, rows) of the largest window :func:`clamped_read_window` reads for output
    windows of ``block`` px: the window with its halo, at most the raster (each plus the
    lattice's snapping)."""
    extents = []
    for size, h, period in ((width, halo[0], lattice[0]), (height, halo[1], lattice[1])):
        slack = 2 * max(period - 1, 0)
        extents.append(min(min(block, size) + 2 * min(h, size), size) + slack)
    return extents[0], extents[1]


#: Window edges tried below the output's block size when a window's halo does not fit.
SMALL_BLOCKS = (384, 256, 128, 64, 32, 16)


def fit_windows(memory_bytes: int, bytes_per_pixel: float, halo: tuple[int, int],
                lattice: tuple[int, int], width: int, height: int, workers: int,
                multiple: int = 512, block: int | None = None, largest: int = 8192,
                threaded: bool = False) -> tuple[int, int] | None:
    """The window edge and the number of workers whose working sets fit in ``memory_bytes``.

    The edge is :func:`block_size_for`'s when its windows fit; else, among smaller edges
    (:data:`SMALL_BLOCKS`) and fewer workers, the pair computing most output per unit of
    work: windows shrink as halos grow. With ``block`` (the user's), only the workers are
    reduced. One window covering the raster is taken instead whenever it fits and computes
    more output per unit of time (when the halo reaches across most of the raster, every
    window reads nearly all of it: one read then serves all the output). ``threaded``: the
    method spreads one window over the cores itself (the work is then the pixels read by all
    windows, however many workers).

    Returns
    -------
    (block, workers), or None when even one window of the smallest edge cannot fit.
    """
    def fits(edge: int, count: int) -> bool:
        cols, rows = read_extent(edge, halo, lattice, width, height)
        return cols * rows * bytes_per_pixel * count <= memory_bytes

    def score(edge: int, count: int) -> tuple[float, int, int]:
        # output per unit of time: the pixels read by all windows shared by the workers, or
        # the largest window alone (a serial kernel); larger windows on ties
        cols, rows = _axis_reads(width, edge, halo[0], lattice[0]), \
            _axis_reads(height, edge, halo[1], lattice[1])
        total = sum(cols) * sum(rows)
        work = total if threaded else max(total / count, max(cols) * max(rows))
        return width * height / max(work, 1), edge, count

    if block is not None:
        for count in range(max(workers, 1), 0, -1):
            if fits(block, count):
                return block, count
        return None
    clamped = (min(halo[0], width), min(halo[1], height))
    whole = -(-max(width, height) // multiple) * multiple
    best: tuple[float, int, int] | None = None
    if whole <= largest and fits(whole, 1):
        best = score(whole, 1)
    first = block_size_for(memory_bytes, bytes_per_pixel, clamped, max(workers, 1), multiple)
    if fits(first, max(workers, 1)):
        candidate = score(first, max(workers, 1))
        return (first, max(workers, 1)) if best is None or candidate[0] > best[0] \
            else (best[1], best[2])
    # Smaller windows or fewer workers: the pair that computes most output per unit of work.
    for count in range(max(workers, 1), 0, -1):
        edge_first = block_size_for(memory_bytes, bytes_per_pixel, clamped, count, multiple)
        smallest = 64 if count > 1 else 16
        for edge in (edge_first,) + tuple(b for b in SMALL_BLOCKS if smallest <= b < edge_first):
            if not fits(edge, count):
                continue
            candidate = score(edge, count)
            if best is None or candidate > best:
                best = candidate
            break  # the largest edge that fits for this count
    return None if best is None else (best[1], best[2])


def _axis_reads(size: int, edge: int, halo: int, period: int) -> list[int]:
    """Along one axis of ``size`` px, the read length of each window of ``edge`` px (its
    halo, snapped to ``period`` and clamped to the raster as :func:`clamped_read_window`
    does, taking the lattice origin at 0)."""
    end = -(-size // period) * period
    reads = []
    for start in range(0, max(size, 1), max(edge, 1)):
        stop = min(start + edge, size)
        lo = max(((start - halo) // period) * period, 0)
        hi = min(-((-(stop + halo)) // period) * period, end)
        reads.append(hi - lo)
    return reads


def window_bytes(block: int, bytes_per_pixel: float, halo: tuple[int, int],
                 lattice: tuple[int, int], width: int, height: int) -> int:
    """Working bytes of one window of ``block`` px (see :func:`read_extent`)."""
    cols, rows = read_extent(block, halo, lattice, width, height)
    return int(cols * rows * bytes_per_pixel)
