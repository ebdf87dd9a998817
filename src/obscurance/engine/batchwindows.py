"""The compute windows of a batch: planned over the virtual mosaic, not tile by tile.

A batch computes large windows of the mosaic, each once with one halo, and the writer cuts
each computed window into the tiles it covers (:mod:`obscurance.engine.tilewriters`). Per-tile
windows would compute every tile's halo again: with the default halo of 192 px, tiles of
64 px would cost 45 times a run over the merged mosaic.

* :func:`cuts` splits one axis of the mosaic into as few intervals of at most ``block`` px
  as it can, cut at tile edges where that needs no more of them (so that a regular tiling
  whose tiles divide the window edge is cut between tiles, and each tile is finished within
  one window).
* :func:`plan_batch_windows` makes the windows of the tiles to do (:class:`BatchWindows`): the
  cells of those cuts that hold such tiles, each shrunk to the tiles' parts in it, and split
  further where the tiles leave the cell partly empty and computing the empty part would
  cost more than the extra halos of smaller windows.
* :func:`tiles_near` are the tiles whose outputs read a given tile (within one halo).

Pure planning: nothing here opens a file. Time and memory grow linearly with the number of
tiles (the mosaic's :class:`~obscurance.io.mosaic.TileIndex` answers the queries).
"""

from __future__ import annotations

import bisect
from collections.abc import Collection, Iterable
from dataclasses import dataclass, replace

import numpy as np
from rasterio.windows import Window

from .workers import WindowTask, plan_tasks
from ..methods import Method
from ..io.mosaic import MosaicInfo
from .tiling import clamped_read_window, global_origin, read_window

#: Windows are visited in vertical stripes about this wide (pixels), as in ``run``, so that
#: the blocks under the halos of one row of windows and the next stay in the block cache.
BATCH_STRIPE_WIDTH = 4096

Box = tuple[int, int, int, int]  # (row0, col0, row1, col1), half-open, in the mosaic's grid


@dataclass(frozen=True)
class BatchWindows:
    """The windows of a batch, and how many of them each tile to do has parts in.

    Attributes
    ----------
    tasks : tuple of WindowTask
        Keyed by window number; ``window`` and ``target`` are the window in the mosaic's
        grid, ``read`` the window read for it.
    counts : dict
        Tile index -> the number of windows holding a part of it (its output is complete when
        that many have been written).
    tiles : frozenset of int
        The tiles these windows compute (the writer writes only their parts).
    """

    tasks: tuple[WindowTask, ...]
    counts: dict[int, int]
    tiles: frozenset[int]


def cuts(intervals: Iterable[tuple[int, int]], block: int) -> list[int]:
    """Cut positions along one axis: every stretch covered by ``intervals`` (the tiles'
    [start, end) on this axis) is cut into as few pieces of at most ``block`` px as it needs
    (the pixels read along an axis are its length plus a halo per piece), each cut at the
    farthest tile edge that keeps that number, else ``block`` px on.

    Returns
    -------
    list of int
        Ascending positions; consecutive ones bound a piece, and a gap between two covered
        stretches is one piece that holds no tile.
    """
    spans = sorted(intervals)
    if not spans:
        return []
    edges = sorted({v for span in spans for v in span})
    merged: list[list[int]] = []
    for start, end in spans:
        if merged and start <= merged[-1][1]:
            merged[-1][1] = max(merged[-1][1], end)
        else:
            merged.append([start, end])
    positions: list[int] = []
    for start, end in merged:
        if not positions or positions[-1] != start:
            positions.append(start)
        pos = start
        while pos < end:
            pieces = -(-(end - pos) // block)
            lowest = max(pos + 1, end - (pieces - 1) * block)  # the rest fits in pieces - 1
            reach = min(pos + block, end)
            at = bisect.bisect_right(edges, reach) - 1
            nxt = edges[at] if at >= 0 and edges[at] >= lowest else reach
            positions.append(nxt)
            pos = nxt
    return positions


def _covered(parts: list[Box], box: Box) -> bool:
    """Whether the union of ``parts`` (inside ``box``) is the whole of ``box``."""
    r0, c0, r1, c1 = box
    area = sum((p[2] - p[0]) * (p[3] - p[1]) for p in parts)
    if area < (r1 - r0) * (c1 - c0):
        return False
    rows = np.unique([v for p in parts for v in (p[0], p[2])])
    cols = np.unique([v for p in parts for v in (p[1], p[3])])
    painted = np.zeros((rows.size - 1, cols.size - 1), dtype=bool)
    for p0, q0, p1, q1 in parts:
        painted[np.searchsorted(rows, p0):np.searchsorted(rows, p1),
                np.searchsorted(cols, q0):np.searchsorted(cols, q1)] = True
    return bool(painted.all())


def _bounds(parts: list[Box]) -> Box:
    return (min(p[0] for p in parts), min(p[1] for p in parts),
            max(p[2] for p in parts), max(p[3] for p in parts))


class _Coverer:
    """Splits a cell's parts into windows minimising the pixels read (see :meth:`cover`)."""

    def __init__(self, mosaic: MosaicInfo, method: Method):
        self.halo, self.lattice = method.halo(), method.lattice()
        self.origin = global_origin(mosaic.transform)
        self.width, self.height = mosaic.info.width, mosaic.info.height

    def cost(self, box: Box) -> int:
        """Pixels read to compute ``box``."""
        r0, c0, r1, c1 = box
        read = clamped_read_window(Window(c0, r0, c1 - c0, r1 - r0), self.halo, self.lattice,
                                   self.origin, self.width, self.height)
        return int(read.width) * int(read.height)

    def cover(self, parts: list[Box]) -> list[Box]:
        """Windows covering ``parts``: their bounding box, or (where the parts leave it partly
        empty) the windows of its two halves, split at a tile edge near its middle, when
        those read fewer pixels."""
        box = _bounds(parts)
        if _covered(parts, box):
            return [box]
        r0, c0, r1, c1 = box
        for axis in ((0, 1) if r1 - r0 >= c1 - c0 else (1, 0)):
            low, high = (r0, r1) if axis == 0 else (c0, c1)
            edges = sorted({v for p in parts for v in (p[axis], p[axis + 2]) if low < v < high})
            if edges:
                break
        else:
            return [box]
        middle = (low + high) / 2
        split = min(edges, key=lambda v: abs(v - middle))
        first, second = [], []
        for p in parts:
            if p[axis] < split:
                first.append(p if p[axis + 2] <= split else
                             (p[0], p[1], split, p[3]) if axis == 0 else (p[0], p[1], p[2], split))
            if p[axis + 2] > split:
                second.append(p if p[axis] >= split else
                              (split, p[1], p[2], p[3]) if axis == 0 else (p[0], split, p[2], p[3]))
        windows = self.cover(first) + self.cover(second)
        if sum(self.cost(w) for w in windows) < self.cost(box):
            return windows
        return [box]


def plan_batch_windows(mosaic: MosaicInfo, method: Method, todo: Collection[int], block: int,
                       stripe: int = BATCH_STRIPE_WIDTH) -> BatchWindows:
    """The windows that compute the tiles ``todo`` of ``mosaic``, each once.

    The extent of the tiles to do is cut (:func:`cuts`) into cells of at most ``block`` px;
    only cells holding such tiles are kept, each shrunk to the bounding box of their parts and
    split where that leaves empty space costlier to compute than the extra halos (nothing is
    computed over a gap as wide as a halo). Windows are ordered in vertical stripes about
    ``stripe`` px wide, row-major within each. Tiles in ``mosaic.gaps`` are not computed.

    Parameters
    ----------
    mosaic : MosaicInfo
    method : Method
        Its halo and lattice give the windows' read windows.
    todo : collection of int
        The tiles whose outputs are to be written.
    block : int
        Largest window edge (px), as planned for the memory limit.
    """
    wanted = frozenset(i for i in todo if i not in mosaic.gaps)
    extents = {i: (mosaic.offsets[i][0], mosaic.offsets[i][1],
                   mosaic.offsets[i][0] + mosaic.tiles[i].height,
                   mosaic.offsets[i][1] + mosaic.tiles[i].width) for i in sorted(wanted)}
    extents = {i: e for i, e in extents.items() if e[2] > e[0] and e[3] > e[1]}
    rows = cuts(((e[0], e[2]) for e in extents.values()), block)
    cols = cuts(((e[1], e[3]) for e in extents.values()), block)
    cells: set[tuple[int, int]] = set()
    for r0, c0, r1, c1 in extents.values():
        for ri in range(bisect.bisect_right(rows, r0) - 1, bisect.bisect_left(rows, r1)):
            for ci in range(bisect.bisect_right(cols, c0) - 1, bisect.bisect_left(cols, c1)):
                cells.add((ri, ci))
    stripe_of = _stripes(cols, stripe)
    coverer = _Coverer(mosaic, method)
    windows: list[Window] = []
    counts: dict[int, int] = {}
    for ri, ci in sorted(cells, key=lambda cell: (stripe_of[cell[1]], cell[0], cell[1])):
        cell = (rows[ri], cols[ci], rows[ri + 1], cols[ci + 1])
        parts = _parts(mosaic, cell, wanted)
        if not parts:
            continue
        for box in coverer.cover([box for _, box in parts]):
            windows.append(Window(box[1], box[0], box[3] - box[1], box[2] - box[0]))
            for tile in {t for t, p in parts if p[0] < box[2] and p[2] > box[0]
                         and p[1] < box[3] and p[3] > box[1]}:
                counts[tile] = counts.get(tile, 0) + 1
    tasks = tuple(replace(task, key=number) for number, task
                  in enumerate(plan_tasks(mosaic.info, method, windows)))
    return BatchWindows(tasks=tasks, counts=counts, tiles=frozenset(counts))


def _stripes(cols: list[int], stripe: int) -> list[int]:
    """The stripe number of each column piece (pieces grouped left to right into stripes of
    about ``stripe`` px)."""
    numbers, number, start = [], 0, cols[0] if cols else 0
    for left in cols[:-1]:
        if left - start >= stripe:
            number, start = number + 1, left
        numbers.append(number)
    return numbers


def _parts(mosaic: MosaicInfo, cell: Box, wanted: Collection[int]) -> list[tuple[int, Box]]:
    """The parts of the tiles ``wanted`` within ``cell``: (tile, box in the mosaic's grid)."""
    r0, c0, r1, c1 = cell
    parts = []
    for tile, inner, _ in mosaic.tile_parts(Window(c0, r0, c1 - c0, r1 - r0)):
        if tile in wanted:
            top, left = int(inner.row_off), int(inner.col_off)
            parts.append((tile, (top, left, top + int(inner.height), left + int(inner.width))))
    return parts


def tiles_near(mosaic: MosaicInfo, method: Method, tiles: Iterable[int]) -> set[int]:
    """The tiles within one halo of any of ``tiles`` (whose outputs read them; a superset:
    the halo grown by the lattice's snapping)."""
    halo, lattice = method.halo(), method.lattice()
    reach = (halo[0] + lattice[0], halo[1] + lattice[1])
    near: set[int] = set()
    for tile in tiles:
        grown = read_window(mosaic.tile_window(tile), reach, (1, 1), (0, 0))
        near.update(index for index, _, _ in mosaic.tile_parts(grown))
    return near
