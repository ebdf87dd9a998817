"""The batch's single writer: cuts each computed window of the mosaic into the tiles it
covers and writes each part into that tile's own output.

:class:`TileWriters` has the interface :func:`~obscurance.engine.pipeline.compute_and_write`
expects
of its writers (``write``, ``fail``, ``failed``, ``unreadable``, ``statistics``,
``max_open``; a context manager). Each output is an
:class:`~obscurance.io.geotiff.AtomicGeoTIFF`, created at its first part and committed when its
last window has been written. At most ``max_open`` are open at once: beyond that the least
recently written is suspended (its temporary file closed, reopened at its next part), so a
tiling whose tiles straddle many windows still keeps few files open.
"""

from __future__ import annotations

from collections import OrderedDict
from collections.abc import Collection, Hashable, Mapping

from .workers import WindowResult
from ..encoding import BandStatistics
from ..errors import ObscuranceError
from ..io.geotiff import AtomicGeoTIFF, OutputSpec
from ..io.mosaic import MosaicInfo
from ..io.outputpaths import remove_quietly, temporary_path
from ..io.reading import WRITER_ENV, gdal_env
from .tiling import crop_slices

#: Default bound of the outputs a batch keeps open (file handles and GDAL datasets).
MAX_OPEN_OUTPUTS = 64


#: TIFF tile edges are multiples of this.
TIFF_TILE_MULTIPLE = 16


class OutputBlocks:
    """Each output's creation options: our default tile size shrunk to an output smaller than
    one tile (a 64 px output in 512 px tiles would compress 64 times its pixels), unless the
    user gave ``BLOCKXSIZE``/``BLOCKYSIZE``. The values are the same either way.

    Parameters
    ----------
    options : dict
        The outputs' creation options (ours under the user's).
    user : mapping
        The user's ``--co``.
    """

    def __init__(self, options: dict[str, str], user: Mapping[str, object]):
        given = {key.upper() for key in user}
        tiled = options.get("TILED", "NO").upper() in ("YES", "TRUE", "1")
        self._options = options
        self._edge = (int(options.get("BLOCKXSIZE", 0)) if tiled and not
                      given & {"BLOCKXSIZE", "BLOCKYSIZE"} and
                      options.get("BLOCKXSIZE") == options.get("BLOCKYSIZE") else 0)
        self._shrunk: dict[int, dict[str, str]] = {}

    def options(self, width: int, height: int) -> dict[str, str]:
        """The creation options of a ``width`` x ``height`` output (shared between outputs
        of one tile size)."""
        m = TIFF_TILE_MULTIPLE
        edge = -(-max(width, height, 1) // m) * m
        if not self._edge or edge >= self._edge:
            return self._options
        shrunk = self._shrunk.get(edge)
        if shrunk is None:
            shrunk = self._shrunk[edge] = {**self._options, "BLOCKXSIZE": str(edge),
                                           "BLOCKYSIZE": str(edge)}
        return shrunk


class TileWriters:
    """Writes computed windows of a mosaic into one atomic GeoTIFF per tile.

    Parameters
    ----------
    mosaic : MosaicInfo
        Whose grid the windows are in.
    specs : dict
        Tile index -> its output's :class:`OutputSpec`.
    counts : dict
        Tile index -> the number of windows holding a part of it.
    tiles : collection of int
        The tiles to write: parts of other tiles in a window are not written.
    max_open : int, optional
        Most outputs open at once; default :data:`MAX_OPEN_OUTPUTS`.
    """

    def __init__(self, mosaic: MosaicInfo, specs: dict[int, OutputSpec],
                 counts: dict[int, int], tiles: Collection[int],
                 max_open: int | None = None):
        self._mosaic = mosaic
        self._specs = specs
        #: The outputs' encoding (what the workers encode to).
        self.dtype = next(iter(specs.values())).dtype if specs else "uint8"
        self._left = dict(counts)
        self._tiles = frozenset(tiles)
        self._max_open = max(1, MAX_OPEN_OUTPUTS if max_open is None else max_open)
        self._open: OrderedDict[int, AtomicGeoTIFF] = OrderedDict()
        self._active: set[int] = set()  # open, not suspended
        self.failed: dict[Hashable, str] = {}
        #: Mosaic tiles found unreadable (tile index -> message): their windows failed.
        self.unreadable: dict[int, str] = {}
        #: Tiles that failed because a window holding them read an unreadable tile.
        self.failed_reading: set[int] = set()
        self.statistics: dict[Hashable, dict[str, str]] = {}
        self.band_statistics: dict[Hashable, BandStatistics] = {}
        #: All windows' statistics merged (the terrain's pixels counted: the batch's one
        #: display range).
        self.window_statistics = BandStatistics()
        self.window_errors: dict[Hashable, str] = {}
        self.max_open = 0
        self.suspensions = 0
        self._creating: str | None = None

    def __enter__(self) -> TileWriters:
        return self

    def _tiles_of(self, result: WindowResult) -> list[tuple[int, object, object]]:
        return [part for part in self._mosaic.tile_parts(result.window)
                if part[0] in self._tiles]

    def write(self, result: WindowResult) -> None:
        """Write one computed window into the outputs of the tiles it covers (an error result
        fails them all; one that could not read a tile also records it in
        :attr:`unreadable`)."""
        with gdal_env(WRITER_ENV):  # once for all the outputs' calls
            self._write(result)

    def _write(self, result: WindowResult) -> None:
        parts = self._tiles_of(result)
        if result.bad_tile is not None or result.error is not None or result.values is None:
            message = result.error or "unreadable"
            if result.bad_tile is not None:
                self.unreadable.setdefault(result.bad_tile, message)
            for tile, _, _ in parts:
                if result.bad_tile is not None:
                    self.failed_reading.add(tile)
                self.fail_tile(tile, message)
            return
        if result.statistics is not None:
            self.window_statistics.merge(result.statistics)
        for tile, inner, tile_window in parts:
            if tile in self.failed:
                continue
            values = result.values[crop_slices(inner, result.window)]
            try:
                out = self._writer(tile)
                out.write(tile_window, values)
            except ObscuranceError as exc:
                self.fail_tile(tile, str(exc))
                continue
            self._left[tile] -= 1
            if self._left[tile] == 0:
                self._finish(tile)

    def _writer(self, tile: int) -> AtomicGeoTIFF:
        """The open output of ``tile`` (created or resumed), keeping at most ``max_open``."""
        out = self._open.get(tile)
        if out is not None:
            self._open.move_to_end(tile)
            if tile in self._active:
                return out
        while len(self._active) >= self._max_open:
            oldest = next(key for key in self._open if key in self._active)
            self._open[oldest].suspend()
            self._active.discard(oldest)
            self.suspensions += 1
        if out is None:
            self._creating = temporary_path(self._specs[tile].path)
            out = self._open[tile] = AtomicGeoTIFF(self._specs[tile], self._mosaic.tiles[tile],
                                                   self._creating)
            self._creating = None
        else:
            out.resume()
        self._active.add(tile)
        self.max_open = max(self.max_open, len(self._active))
        return out

    def _finish(self, tile: int) -> None:
        out = self._open.pop(tile)
        self._active.discard(tile)
        try:
            out.__exit__(None, None, None)
        except ObscuranceError as exc:
            self.failed[tile] = str(exc)
            return
        self.statistics[tile] = out.statistics_tags
        self.band_statistics[tile] = out.statistics

    def fail_tile(self, tile: int, message: str) -> None:
        """Discard ``tile``'s output and remember why."""
        self.failed.setdefault(tile, message)
        out = self._open.pop(tile, None)
        self._active.discard(tile)
        if out is not None:
            error = ObscuranceError(message)
            out.__exit__(ObscuranceError, error, None)

    def fail(self, key: Hashable, message: str) -> None:
        """Record an error the write loop met writing window ``key`` (:meth:`write` fails
        the tiles it could not write itself, so this is only a record)."""
        self.window_errors.setdefault(key, message)

    def __exit__(self, exc_type, exc, tb) -> None:
        error = exc if exc is not None else ObscuranceError("incomplete")
        if self._creating is not None:  # interrupted between creating and registering
            remove_quietly(self._creating, self._creating + ".aux.xml")
        while self._open:
            tile, out = self._open.popitem()
            self._active.discard(tile)
            out.__exit__(type(error), error, None)
