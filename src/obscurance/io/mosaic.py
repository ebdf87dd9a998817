"""A virtual mosaic of adjacent tiles (a batch's input), read without copying the tiles.

* :class:`MosaicInfo` describes the tiles as one raster (their offsets in its grid, the
  factors to one vertical unit, the tiles found unreadable during a run).
* :class:`MosaicReader` reads windows of the mosaic as :class:`~obscurance.io.reading.DemReader`
  reads a DEM's, straight from the tiles (each through its own ``DemReader``).
* :func:`open_reader` opens a reader for a DEM or a mosaic; :func:`elevation_limits` are the
  lowest and highest valid heights of either (from exact band statistics, or read),
  :func:`elevation_range` their difference (read).
"""

from __future__ import annotations

import functools
import math
import uuid
from collections import OrderedDict
from collections.abc import Hashable
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from rasterio.errors import RasterioError
from rasterio.windows import Window

from .blockcache import BlockCache, cache_unit
from ..errors import InputError
from .mosaicvrt import NOT_PLAIN, plain_nodata, plain_unit, read_plain_window
from .reading import (READER_ENV, DemInfo, DemReader, elevation_bounds, gdal_env,
                      gdal_message, no_data_window, statistics_bounds)


class TileReadError(InputError):
    """A tile of a mosaic cannot be read; ``tile`` is its index."""

    def __init__(self, tile: int, message: str):
        super().__init__(message)
        self.tile = tile


@dataclass(frozen=True)
class MosaicInfo:
    """A virtual mosaic of tiles that share CRS, pixel size and grid alignment.

    Attributes
    ----------
    tiles : tuple of DemInfo
        The tiles, in priority order: where tiles overlap the first valid value wins.
    offsets : tuple of (int, int)
        (row, column) of each tile's pixel (0, 0) in the mosaic's grid.
    scales : tuple of float
        Factor converting each tile's values to the mosaic's vertical unit.
    info : DemInfo
        The mosaic as one raster (grid, CRS, float32, common vertical unit); its ``path`` is
        only a label.
    token : str
        Identifies this mosaic in per-process reader caches.
    """

    tiles: tuple[DemInfo, ...]
    offsets: tuple[tuple[int, int], ...]
    scales: tuple[float, ...]
    info: DemInfo
    token: str = field(default_factory=lambda: uuid.uuid4().hex, compare=False)
    #: Indices of tiles found unreadable during a run: read as gaps (nodata) from then on.
    gaps: set[int] = field(default_factory=set, compare=False)

    @property
    def transform(self):
        """The mosaic's geotransform."""
        return self.info.transform

    def tile_window(self, index: int) -> Window:
        """Tile ``index``'s extent as a window of the mosaic."""
        tile = self.tiles[index]
        row, col = self.offsets[index]
        return Window(col, row, tile.width, tile.height)

    @functools.cached_property
    def _index(self) -> TileIndex:
        """The tiles' extents in a grid of buckets (for :meth:`tile_parts`; a mosaic may have
        millions of tiles)."""
        return TileIndex([(r, c, r + t.height, c + t.width)
                          for (r, c), t in zip(self.offsets, self.tiles)])

    @functools.cached_property
    def plain(self) -> Any:
        """The nodata value of a mosaic read through VRTs of many tiles at once (None: no
        nodata), or :data:`~obscurance.io.mosaicvrt.NOT_PLAIN` for one read tile by tile
        (see :func:`~obscurance.io.mosaicvrt.plain_nodata`)."""
        index = self._index
        overlapping = any(len(index.query(*extent)) > 1 for extent in index.extents)
        return plain_nodata(self.tiles, self.scales, index.extents, overlapping)

    def cache_rasters(self) -> list[tuple[Hashable, tuple[int, int], int, int]]:
        """The rasters a :class:`BlockCache` of this mosaic holds: (key, unit (rows, cols),
        width, height); each tile (keyed by its index), or for a plain mosaic the mosaic
        itself in units of :func:`~obscurance.io.mosaicvrt.plain_unit` (key
        :data:`MOSAIC_UNITS`)."""
        if self.plain is not NOT_PLAIN:
            edge = plain_unit(self._index.extents)
            return [(MOSAIC_UNITS, (edge, edge), self.info.width, self.info.height)]
        return [(index, cache_unit(t.block_shape, t.width, t.height), t.width, t.height)
                for index, t in enumerate(self.tiles)]

    def cache_parts(self, window: Window) -> list[tuple[Hashable, Window]]:
        """The parts of a read of ``window`` in the rasters of :meth:`cache_rasters`."""
        if self.plain is not NOT_PLAIN:
            return [(MOSAIC_UNITS, window)]
        return [(index, part) for index, _, part in self.tile_parts(window)]

    def tile_parts(self, window: Window) -> list[tuple[int, Window, Window]]:
        """The tiles ``window`` (of the mosaic) touches, in priority order: (index, the part
        in the mosaic's grid, the same part in the tile's grid)."""
        r0, c0 = int(window.row_off), int(window.col_off)
        r1, c1 = r0 + int(window.height), c0 + int(window.width)
        index = self._index
        parts = []
        for tile in index.query(r0, c0, r1, c1):
            tr0, tc0, tr1, tc1 = index.extents[tile]
            top, left = max(r0, tr0), max(c0, tc0)
            inner = Window(left, top, min(c1, tc1) - left, min(r1, tr1) - top)
            parts.append((tile, inner, Window(left - tc0, top - tr0, inner.width, inner.height)))
        return parts


#: The key of a plain mosaic's units in a :class:`BlockCache` (see
#: :meth:`MosaicInfo.cache_rasters`).
MOSAIC_UNITS = "mosaic"

#: A rectangle of a :class:`TileIndex` in more buckets than this is kept aside (checked by
#: every query) rather than bucketed.
MAX_BUCKETS = 64


class TileIndex:
    """Rectangles (row0, col0, row1, col1) in a grid of square buckets about the size of the
    typical one: built in time linear in their number; a query costs the buckets it covers
    and the rectangles found.

    Parameters
    ----------
    extents : list of (int, int, int, int)
        Half-open (row0, col0, row1, col1) of each rectangle (tile), in priority order.
    """

    def __init__(self, extents: list[tuple[int, int, int, int]]):
        self.extents = [tuple(int(v) for v in e) for e in extents]
        sides = sorted(max(r1 - r0, c1 - c0, 1) for r0, c0, r1, c1 in self.extents)
        self.cell = sides[len(sides) // 2] if sides else 1
        self._buckets: dict[tuple[int, int], list[int]] = {}
        #: Rectangles spanning more than :data:`MAX_BUCKETS` buckets: met by every query.
        self._large: list[int] = []
        cell = self.cell
        for number, (r0, c0, r1, c1) in enumerate(self.extents):
            if r1 <= r0 or c1 <= c0:
                continue
            if ((r1 - 1) // cell - r0 // cell + 1) * ((c1 - 1) // cell - c0 // cell + 1) \
                    > MAX_BUCKETS:
                self._large.append(number)
                continue
            for br in range(r0 // cell, (r1 - 1) // cell + 1):
                for bc in range(c0 // cell, (c1 - 1) // cell + 1):
                    self._buckets.setdefault((br, bc), []).append(number)

    def query(self, r0: int, c0: int, r1: int, c1: int) -> list[int]:
        """Indices (ascending: priority order) of the rectangles meeting (r0, c0, r1, c1)."""
        if r1 <= r0 or c1 <= c0:
            return []
        cell = self.cell
        rows = range(r0 // cell, (r1 - 1) // cell + 1)
        cols = range(c0 // cell, (c1 - 1) // cell + 1)
        if len(rows) * len(cols) > 4 * len(self._buckets):  # larger than the mosaic: scan
            keys = [key for key in self._buckets
                    if rows.start <= key[0] < rows.stop and cols.start <= key[1] < cols.stop]
        else:
            keys = [(br, bc) for br in rows for bc in cols if (br, bc) in self._buckets]
        found: set[int] = set()
        extents = self.extents
        for key in [None] + keys:
            for number in self._buckets[key] if key is not None else self._large:
                if number in found:
                    continue
                tr0, tc0, tr1, tc1 = extents[number]
                if tr0 < r1 and tr1 > r0 and tc0 < c1 and tc1 > c0:
                    found.add(number)
        return sorted(found)


class MosaicReader:
    """Reads windows of a :class:`MosaicInfo` as float32 with a validity mask.

    The interface of :class:`DemReader` in the mosaic's pixel grid: each tile intersecting a
    window is read straight from its file (honouring its own nodata), scaled to the common
    vertical unit, and the first tile with a valid value wins. Gaps and the outside are NaN /
    invalid. Tiles are opened at first use and kept open (at most ``max_open`` at once).
    Worker threads may share a :class:`BlockCache` whose rasters are the tile indices.
    """

    def __init__(self, mosaic: MosaicInfo, max_open: int = 64,
                 cache: BlockCache | None = None):
        self.mosaic = mosaic
        self.info = mosaic.info
        self._max_open = max_open
        self._cache = cache
        self._plain = mosaic.plain
        # a plain mosaic's cache holds its units, not tiles: tiles read one by one (to name a
        # damaged one) are then not cached
        self._tile_cache = cache if self._plain is NOT_PLAIN else None
        self._readers: OrderedDict[int, DemReader] = OrderedDict()

    def _reader(self, index: int) -> DemReader:
        reader = self._readers.get(index)
        if reader is not None:
            self._readers.move_to_end(index)
            return reader
        while len(self._readers) >= self._max_open:
            self._readers.popitem(last=False)[1].close()
        reader = self._readers[index] = DemReader(self.mosaic.tiles[index], self._tile_cache,
                                                  index, lazy=True)
        return reader

    def close(self) -> None:
        """Close every open tile."""
        while self._readers:
            self._readers.popitem()[1].close()

    def __enter__(self) -> MosaicReader:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def read(self, window: Window) -> tuple[np.ndarray, np.ndarray]:
        """Read ``window`` of the mosaic (may reach outside it).

        Returns
        -------
        dem : ndarray of float32, shape (window.height, window.width)
            In the mosaic's vertical unit; NaN where there is no data.
        valid : ndarray of bool

        Raises
        ------
        TileReadError
            A tile cannot be read; the message names it. Tiles in ``mosaic.gaps`` are not
            read (they are nodata).
        """
        with gdal_env(READER_ENV):  # once for all tiles (the readers' calls nest)
            if self._plain is not NOT_PLAIN:
                return self._read_plain(window)
            return self._read(window)

    def _read_plain(self, window: Window) -> tuple[np.ndarray, np.ndarray]:
        """Read ``window`` of a plain mosaic through VRTs of its units (see
        :mod:`~obscurance.io.mosaicvrt`)."""
        rows, cols = int(window.height), int(window.width)
        info = self.info
        top, left = max(int(window.row_off), 0), max(int(window.col_off), 0)
        bottom = min(int(window.row_off) + rows, info.height)
        right = min(int(window.col_off) + cols, info.width)
        if bottom <= top or right <= left:
            return no_data_window(rows, cols)
        inner = Window(left, top, right - left, bottom - top)
        if self._cache is not None:
            values, ok = self._cache.read(MOSAIC_UNITS, inner, self._decode_plain)
        else:
            values, ok = self._decode_plain(inner)
        if inner == window:
            return values, ok
        dem, valid = no_data_window(rows, cols)
        r0, c0 = top - int(window.row_off), left - int(window.col_off)
        dem[r0:r0 + values.shape[0], c0:c0 + values.shape[1]] = values
        valid[r0:r0 + values.shape[0], c0:c0 + values.shape[1]] = ok
        return dem, valid

    def _decode_plain(self, window: Window) -> tuple[np.ndarray, np.ndarray]:
        """Read ``window`` (inside the mosaic) in one VRT of its tiles; tile by tile if that
        fails (which names the tile that cannot be read)."""
        tiles, gaps = self.mosaic.tiles, self.mosaic.gaps
        parts = [(tiles[index], inner, part)
                 for index, inner, part in self.mosaic.tile_parts(window) if index not in gaps]
        if not parts:
            return no_data_window(int(window.height), int(window.width))
        try:
            return read_plain_window(window, parts, self._plain)
        except RasterioError:
            return self._read(window)

    def _read(self, window: Window) -> tuple[np.ndarray, np.ndarray]:
        rows, cols = int(window.height), int(window.width)
        parts = self.mosaic.tile_parts(window)
        dem = valid = None
        parts = [part for part in parts if part[0] not in self.mosaic.gaps]
        for index, inner, tile_window in parts:
            try:
                values, ok = self._reader(index).read(tile_window)
            except RasterioError as exc:
                raise TileReadError(index, f"{self.mosaic.tiles[index].path}: "
                                    f"{gdal_message(exc)}") from None
            except InputError as exc:
                raise TileReadError(index, str(exc)) from None
            scale = self.mosaic.scales[index]
            if scale != 1.0:
                values = (values.astype(np.float64) * scale).astype(np.float32)
            if len(parts) == 1 and inner == window:  # one tile covers the window
                return values, ok
            if dem is None or valid is None:
                dem, valid = no_data_window(rows, cols)
            r0 = int(inner.row_off - window.row_off)
            c0 = int(inner.col_off - window.col_off)
            target = (slice(r0, r0 + values.shape[0]), slice(c0, c0 + values.shape[1]))
            take = ok & ~valid[target]  # the first tile with a valid value wins
            np.copyto(dem[target], values, where=take)
            valid[target] |= take
        if dem is None or valid is None:
            return no_data_window(rows, cols)
        return dem, valid


def open_reader(source: DemInfo | MosaicInfo, cache: BlockCache | None = None
                ) -> DemReader | MosaicReader:
    """A reader for one DEM band or a mosaic of tiles (sharing ``cache``, if given)."""
    if isinstance(source, MosaicInfo):
        return MosaicReader(source, cache=cache)
    return DemReader(source, cache)


@dataclass(frozen=True)
class ElevationLimits:
    """The lowest and highest valid heights of a DEM or a mosaic (its vertical unit).

    Attributes
    ----------
    low, high : float
    from_statistics : bool
        Whether any of them came from band statistics (which can be stale: check the heights
        read against them) rather than from reading every pixel.
    """

    low: float
    high: float
    from_statistics: bool = False

    @property
    def range(self) -> float:
        return self.high - self.low


def elevation_limits(source: DemInfo | MosaicInfo,
                     use_statistics: bool = True) -> ElevationLimits | None:
    """Lowest and highest valid heights of ``source``; None if all nodata.

    Heights are the band's values with its scale and offset applied (for a
    :class:`MosaicInfo`, over all its tiles, in the mosaic's vertical unit; a tile that cannot
    be read is left out: the run reports it and reads it as a gap). A band with exact
    statistics (:func:`~obscurance.io.reading.statistics_bounds`) is not read when
    ``use_statistics``; any other is read whole (:func:`~obscurance.io.reading.elevation_bounds`),
    so that the limits hold every pixel.
    """
    if isinstance(source, MosaicInfo) and source.plain is not NOT_PLAIN:
        return _plain_limits(source, use_statistics)
    tiles = ([(source, 1.0)] if not isinstance(source, MosaicInfo)
             else [(tile, factor) for index, (tile, factor)
                   in enumerate(zip(source.tiles, source.scales)) if index not in source.gaps])
    low, high, stated = math.inf, -math.inf, False
    for tile, factor in tiles:
        bounds = statistics_bounds(tile) if use_statistics else None
        stated = stated or bounds is not None
        if bounds is None:
            try:
                bounds = elevation_bounds(tile)
            except InputError:
                if not isinstance(source, MosaicInfo):
                    raise
                continue
        if bounds is None:
            continue
        values = (bounds[0] * factor, bounds[1] * factor)
        low, high = min(low, *values), max(high, *values)
    return None if low > high else ElevationLimits(float(low), float(high), stated)


def _plain_limits(mosaic: MosaicInfo, use_statistics: bool) -> ElevationLimits | None:
    """:func:`elevation_limits` of a plain mosaic: the tiles without statistics read in
    VRTs of the mosaic's units (each tile alone where a unit's VRT cannot be read)."""
    low, high, stated = math.inf, -math.inf, False
    unread: set[int] = set()
    for index, tile in enumerate(mosaic.tiles):
        if index in mosaic.gaps:
            continue
        bounds = statistics_bounds(tile) if use_statistics else None
        if bounds is None:
            unread.add(index)
            continue
        stated = True
        low, high = min(low, bounds[0]), max(high, bounds[1])
    edge = plain_unit(mosaic._index.extents)
    units: set[tuple[int, int]] = set()
    for index in unread:  # the units each tile to read covers
        r0, c0, r1, c1 = mosaic._index.extents[index]
        units.update((row, col) for row in range(r0 // edge, (r1 - 1) // edge + 1)
                     for col in range(c0 // edge, (c1 - 1) // edge + 1))
    with gdal_env(READER_ENV):
        for row, col in sorted(units):
            window = Window(col * edge, row * edge, min(edge, mosaic.info.width - col * edge),
                            min(edge, mosaic.info.height - row * edge))
            parts = [(index, inner, part) for index, inner, part in mosaic.tile_parts(window)
                     if index in unread]
            try:
                values, ok = read_plain_window(
                    window, [(mosaic.tiles[i], inner, part) for i, inner, part in parts],
                    mosaic.plain)
                found = [(float(values[ok].min()), float(values[ok].max()))] if ok.any() else []
            except RasterioError:  # each tile alone: one that cannot be read is left out
                found = []
                for index, _, _ in parts:
                    try:
                        bounds = elevation_bounds(mosaic.tiles[index], workers=1)
                    except InputError:
                        continue
                    if bounds is not None:
                        found.append(bounds)
            for bounds in found:
                low, high = min(low, bounds[0]), max(high, bounds[1])
    return None if low > high else ElevationLimits(float(low), float(high), stated)


def elevation_range(source: DemInfo | MosaicInfo) -> float | None:
    """Range (max - min) of the valid elevations, every pixel read; None if all nodata.

    See :func:`elevation_limits` (here without statistics). Computed once per batch, it is the
    same for every tile.
    """
    limits = elevation_limits(source, use_statistics=False)
    return None if limits is None else limits.range
