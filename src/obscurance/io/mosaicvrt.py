"""Reading many small tiles of a mosaic at once, through a GDAL VRT of just those tiles.

Opening a tile through rasterio costs about 1 ms of CPU, most of it building the tile's CRS
(PROJ), which a read never needs. A window of a mosaic of small tiles touches hundreds of them.
:func:`read_plain_window` writes a VRT of the tiles under one window (in memory, never on
disk), opens it once and lets GDAL open and read each tile (in C, georeferencing left out:
``GEOREF_SOURCES=NONE``), about 0.2 ms per tile. The values are then masked exactly as
:class:`~obscurance.io.reading.DemReader` masks one tile.

This holds only for a *plain* mosaic (:func:`plain_nodata`): tiles that do not overlap, of
dtypes float32 converts exactly, with one nodata value (or none), no mask band, no scale,
offset or extra nodata values, in one vertical unit. Any other mosaic, and any window whose
VRT read fails (a damaged tile: the caller reads it tile by tile to name the tile), is read
tile by tile (:class:`~obscurance.io.mosaic.MosaicReader`).
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from typing import Any

import numpy as np
import rasterio
from rasterio.windows import Window

from .reading import DemInfo, is_local

#: Tile dtypes whose every value float32 holds exactly (GDAL converts them as numpy does).
PLAIN_DTYPES = frozenset({"float32", "int16", "uint16", "uint8", "int8"})
#: Tiles with a longer edge than this are read tile by tile (each is then read in few
#: opens; its blocks are decoded once through the block cache).
MAX_PLAIN_TILE_EDGE = 256
#: The edge of the mosaic's cache units read in one VRT (rounded up to whole tiles).
PLAIN_UNIT = 512

_NO_NODATA = object()
#: What :func:`plain_nodata` returns for a mosaic read tile by tile.
NOT_PLAIN = object()


def plain_nodata(tiles: Sequence[DemInfo], scales: Sequence[float],
                 extents: Sequence[tuple[int, ...]], overlapping: bool) -> Any:
    """The one nodata value (None: none) of a mosaic that can be read through VRTs, or
    :data:`NOT_PLAIN` when it cannot (see the module's description).

    Parameters
    ----------
    tiles : sequence of DemInfo
    scales : sequence of float
        Each tile's factor to the mosaic's vertical unit.
    extents : sequence of (row0, col0, row1, col1)
        The tiles in the mosaic's grid.
    overlapping : bool
        Whether any two tiles overlap (the first valid value wins there: read tile by tile).
    """
    if not tiles or overlapping or any(s != 1.0 for s in scales):
        return NOT_PLAIN
    edges = sorted(max(r1 - r0, c1 - c0) for r0, c0, r1, c1 in extents)
    if edges[len(edges) // 2] > MAX_PLAIN_TILE_EDGE:
        return NOT_PLAIN
    nodata: Any = _NO_NODATA
    for tile in tiles:
        if (tile.dtype not in PLAIN_DTYPES or tile.uses_mask_band or tile.extra_nodata
                or tile.scale != 1.0 or tile.offset != 0.0 or tile.band != 1
                or not is_local(tile.path)):
            return NOT_PLAIN
        value = None if tile.nodata is None or np.isnan(tile.nodata) else float(tile.nodata)
        if nodata is _NO_NODATA:
            nodata = value
        elif value != nodata:
            return NOT_PLAIN
    return nodata


def plain_unit(extents: Sequence[tuple[int, ...]]) -> int:
    """The edge of the cache units of a plain mosaic: :data:`PLAIN_UNIT` rounded up to whole
    tiles of the median edge (so that a regular tiling's units hold whole tiles)."""
    edges = sorted(max(r1 - r0, c1 - c0, 1) for r0, c0, r1, c1 in extents)
    edge = edges[len(edges) // 2]
    return edge * -(-PLAIN_UNIT // edge)


_VRT_TYPES = {"float32": "Float32", "int16": "Int16", "uint16": "UInt16", "uint8": "Byte",
              "int8": "Int8"}


def window_vrt(window: Window, parts: list[tuple[DemInfo, Window, Window]]) -> str:
    """The XML of a VRT of ``window`` (float32, NaN where no tile is) holding ``parts``:
    (tile, the part in the mosaic's grid, the same part in the tile's grid)."""
    from xml.sax.saxutils import escape

    r0, c0 = int(window.row_off), int(window.col_off)
    sources = []
    for tile, inner, tile_window in parts:
        w, h = int(inner.width), int(inner.height)
        rows, cols = tile.block_shape
        sources.append(
            "<SimpleSource><SourceFilename relativeToVRT=\"0\">"
            f"{escape(os.path.abspath(tile.path))}</SourceFilename>"
            "<OpenOptions><OOI key=\"GEOREF_SOURCES\">NONE</OOI></OpenOptions>"
            "<SourceBand>1</SourceBand>"
            f"<SourceProperties RasterXSize=\"{tile.width}\" RasterYSize=\"{tile.height}\" "
            f"DataType=\"{_VRT_TYPES[tile.dtype]}\" BlockXSize=\"{cols or tile.width}\" "
            f"BlockYSize=\"{rows or 1}\"/>"
            f"<SrcRect xOff=\"{int(tile_window.col_off)}\" yOff=\"{int(tile_window.row_off)}\" "
            f"xSize=\"{w}\" ySize=\"{h}\"/>"
            f"<DstRect xOff=\"{int(inner.col_off) - c0}\" yOff=\"{int(inner.row_off) - r0}\" "
            f"xSize=\"{w}\" ySize=\"{h}\"/></SimpleSource>")
    return (f"<VRTDataset rasterXSize=\"{int(window.width)}\" "
            f"rasterYSize=\"{int(window.height)}\"><GeoTransform>{c0}, 1, 0, {-r0}, 0, -1"
            "</GeoTransform><VRTRasterBand dataType=\"Float32\" band=\"1\">"
            "<NoDataValue>nan</NoDataValue>" + "".join(sources)
            + "</VRTRasterBand></VRTDataset>")


def read_plain_window(window: Window, parts: list[tuple[DemInfo, Window, Window]],
                      nodata: float | None) -> tuple[np.ndarray, np.ndarray]:
    """Read ``window`` of a plain mosaic (see :func:`plain_nodata`) from the tiles' ``parts``
    in one VRT: float32 heights, NaN where not valid, and where valid (finite, not
    ``nodata``), as :class:`~obscurance.io.reading.DemReader` reads each tile.

    Raises
    ------
    rasterio.errors.RasterioError
        GDAL could not read a tile (the caller reads the window tile by tile to name it).
    """
    from ._nodata_kernels import mask_nodata

    xml = window_vrt(window, parts).encode()
    with rasterio.MemoryFile(xml, ext=".vrt") as memory, memory.open() as vrt:
        data = vrt.read(1)
    ok = np.empty(data.shape, dtype=bool)
    has_nodata = nodata is not None and abs(nodata) <= float(np.finfo(np.float32).max)
    mask_nodata(data, has_nodata, np.float32(nodata if has_nodata else 0.0), ok)
    return data, ok
