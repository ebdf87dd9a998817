"""Raster input and output: the only module that opens files.

* :func:`describe_dem` reads what the rest of the package needs to know about an input.
* :class:`DemReader` reads windows (with halos reaching beyond the raster) as float32 plus a
  validity mask.
* :class:`MosaicReader` reads windows of a virtual mosaic of adjacent tiles
  (:class:`MosaicInfo`) the same way, straight from the tiles, without copying them.
* :class:`AtomicGeoTIFF` writes an output beside its final name and renames it into place only
  when complete, so that an interrupted run never leaves a partial or clobbered OUTPUT.
"""

from __future__ import annotations

import functools
import glob
import math
import os
import uuid
import warnings
from collections import OrderedDict
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import rasterio
from rasterio.enums import ColorInterp, MaskFlags
from rasterio.errors import NotGeoreferencedWarning, RasterioError, RasterioIOError
from rasterio.windows import Window

from .blockcache import BlockCache
from .encoding import NODATA, BandStatistics
from .errors import InputError, OutputError

#: GDAL settings for every dataset we open: a bounded block cache, threaded (de)compression.
GDAL_ENV: dict[str, Any] = {"GDAL_CACHEMAX": 8, "GDAL_NUM_THREADS": "ALL_CPUS",
                            "GDAL_PAM_ENABLED": "NO"}
#: The readers of the pipeline decode on their own thread: the pipeline's workers (``--jobs``)
#: are the parallelism, and GDAL's decoding threads would compete with them for the cores.
READER_ENV: dict[str, Any] = {**GDAL_ENV, "GDAL_NUM_THREADS": "1"}

#: Our GeoTIFF creation options, under the user's ``--co``.
DEFAULT_CREATION_OPTIONS: dict[str, str] = {
    "TILED": "YES", "BLOCKXSIZE": "512", "BLOCKYSIZE": "512",
    "COMPRESS": "DEFLATE", "BIGTIFF": "IF_SAFER",
}



@dataclass(frozen=True)
class DemInfo:
    """What we know about one band of an input DEM.

    Attributes
    ----------
    path : str
    band : int
    width, height : int
    dtype : str
    crs_wkt : str
    transform : affine.Affine
    nodata : float or None
        The effective nodata value (the ``--nodata`` override or the band's).
    uses_mask_band : bool
        True when validity comes from a mask band / alpha rather than a value.
    z_unit_from_file : str or None
        The band's unit string as stored (``ft``, ``metre``, ...), or None.
    area_or_point : str or None
    tags : dict
    scale, offset : float
        The band's scale and offset: heights are ``raw * scale + offset`` (GDAL's convention).
    block_shape : (int, int)
        The band's (rows, cols) block: GDAL decodes whole blocks.
    """

    path: str
    band: int
    width: int
    height: int
    dtype: str
    crs_wkt: str
    transform: Any
    nodata: float | None
    uses_mask_band: bool
    z_unit_from_file: str | None
    area_or_point: str | None
    tags: dict[str, str] = field(default_factory=dict)
    scale: float = 1.0
    offset: float = 0.0
    block_shape: tuple[int, int] = (0, 0)


def _is_local(path: str) -> bool:
    return not (path.startswith("/vsi") or "://" in path)


def _open(path: str):
    if _is_local(path) and not os.path.exists(path):
        raise InputError(f"{path}: no such file")
    if _is_local(path) and os.path.isdir(path):
        raise InputError(f"{path}: is a folder, not a raster")
    try:
        return rasterio.open(path)
    except RasterioIOError as exc:
        message = str(exc).splitlines()[0] if str(exc) else "unreadable"
        if _is_local(path) and not os.access(path, os.R_OK):
            raise InputError(f"{path}: permission denied") from None
        raise InputError(f"{path}: not a raster GDAL can read ({message})") from None
    except RasterioError as exc:  # pragma: no cover - other GDAL failures
        raise InputError(f"{path}: {exc}") from None


def describe_dem(path: str, band: int = 1, nodata: float | None = None) -> DemInfo:
    """Open ``path`` and describe one band, checking it can be processed.

    Parameters
    ----------
    path : str
        Any GDAL-readable raster (GeoTIFF, .hgt, VRT, /vsi paths).
    band : int
        1-based band index.
    nodata : float, optional
        Overrides the band's nodata value.

    Returns
    -------
    DemInfo

    Raises
    ------
    InputError
        Missing or unreadable file, no CRS, rotated or sheared geotransform, band out of range.
    """
    with rasterio.Env(**GDAL_ENV), _open(path) as src:
        if not 1 <= band <= src.count:
            raise InputError(f"{path}: band {band} out of range (the file has {src.count})")
        if src.crs is None:
            raise InputError(f"{path}: has no CRS (assign one, e.g. gdal_edit.py -a_srs EPSG:...)")
        t = src.transform
        if t.b != 0 or t.d != 0:
            raise InputError(f"{path}: rotated or sheared geotransforms are not supported "
                             "(warp it north-up first, e.g. gdalwarp)")
        if t.a == 0 or t.e == 0 or t.is_identity:
            raise InputError(f"{path}: has no geotransform")
        if np.dtype(src.dtypes[band - 1]).kind == "c":
            raise InputError(f"{path}: complex-valued bands are not elevations")
        flags = src.mask_flag_enums[band - 1]
        own_nodata = src.nodatavals[band - 1]
        effective = nodata if nodata is not None else own_nodata
        uses_mask = (nodata is None and own_nodata is None
                     and MaskFlags.all_valid not in flags
                     and (MaskFlags.per_dataset in flags or MaskFlags.alpha in flags))
        unit = src.units[band - 1] if src.units else None
        return DemInfo(
            path=path, band=band, width=src.width, height=src.height,
            dtype=src.dtypes[band - 1], crs_wkt=src.crs.to_wkt(), transform=t,
            nodata=None if effective is None else float(effective), uses_mask_band=uses_mask,
            z_unit_from_file=unit or None, area_or_point=src.tags().get("AREA_OR_POINT"),
            tags=dict(src.tags()), scale=float(src.scales[band - 1] or 1.0),
            offset=float(src.offsets[band - 1] or 0.0),
            block_shape=tuple(int(n) for n in src.block_shapes[band - 1]),
        )


class DemReader:
    """Reads windows of one DEM band as float32 with a validity mask.

    Opened once per worker; windows may extend beyond the raster (halos), where the result is
    NaN / invalid. Worker threads of one process may share a :class:`BlockCache` so that the
    blocks under overlapping halos are decoded once.
    """

    def __init__(self, info: DemInfo, cache: BlockCache | None = None, cache_key: Any = 0):
        self.info = info
        self._cache = cache
        self._cache_key = cache_key
        # The GDAL environment is entered around each call, not held: a MosaicReader keeps
        # many readers and closes them in any order, and rasterio environments must nest.
        with rasterio.Env(**READER_ENV):
            self._src = _open(info.path)

    def close(self) -> None:
        """Close the dataset."""
        with rasterio.Env(**READER_ENV):
            self._src.close()

    def __enter__(self) -> DemReader:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def read(self, window: Window) -> tuple[np.ndarray, np.ndarray]:
        """Read ``window`` (may reach outside the raster).

        Returns
        -------
        dem : ndarray of float32, shape (window.height, window.width)
            NaN where there is no data.
        valid : ndarray of bool
        """
        info = self.info
        rows, cols = int(window.height), int(window.width)
        try:
            inner = window.intersection(Window(0, 0, info.width, info.height))
        except rasterio.errors.WindowError:
            inner = None
        if inner is None or inner.width <= 0 or inner.height <= 0:
            return _no_data(rows, cols)
        if self._cache is not None:
            values, ok = self._cache.read(self._cache_key, inner, self._decode)
        else:
            values, ok = self._decode(inner)
        if inner == window:  # inside the raster: no copy into a padded array
            return values, ok
        dem, valid = _no_data(rows, cols)
        r0 = int(inner.row_off - window.row_off)
        c0 = int(inner.col_off - window.col_off)
        target = (slice(r0, r0 + values.shape[0]), slice(c0, c0 + values.shape[1]))
        dem[target] = values
        valid[target] = ok
        return dem, valid

    def _decode(self, inner: Window) -> tuple[np.ndarray, np.ndarray]:
        """Read ``inner`` (inside the raster): float32 heights, NaN where not valid."""
        info = self.info
        with rasterio.Env(**READER_ENV):
            data = self._src.read(info.band, window=inner)
            masks = (self._src.read_masks(info.band, window=inner)
                     if info.uses_mask_band else None)
        if (data.dtype == np.float32 and masks is None and info.scale == 1.0
                and info.offset == 0.0 and data.flags.c_contiguous):
            from ._nodata_kernels import mask_nodata

            ok = np.empty(data.shape, dtype=bool)
            has_nodata = (info.nodata is not None and not np.isnan(info.nodata)
                          and abs(info.nodata) <= float(np.finfo(np.float32).max))
            mask_nodata(data, has_nodata, np.float32(info.nodata if has_nodata else 0.0), ok)
            return data, ok
        ok = _valid_values(data, masks, info.nodata)
        if info.scale != 1.0 or info.offset != 0.0:
            values = (data * np.float64(info.scale) + np.float64(info.offset)).astype(np.float32)
        else:
            values = data if data.dtype == np.float32 else data.astype(np.float32)
        np.copyto(values, np.float32(np.nan), where=~ok)
        return values, ok


def _no_data(rows: int, cols: int) -> tuple[np.ndarray, np.ndarray]:
    """A window with no data: NaN heights, all invalid."""
    return np.full((rows, cols), np.nan, dtype=np.float32), np.zeros((rows, cols), dtype=bool)


def _valid_values(data: np.ndarray, masks: np.ndarray | None, nodata: float | None) -> np.ndarray:
    """Where ``data`` holds elevations: the mask band, else not nodata, and finite."""
    if masks is not None:
        ok = masks > 0
    elif nodata is None or np.isnan(nodata):
        ok = None
    elif data.dtype.kind in "iu":
        limits = np.iinfo(data.dtype)
        inside = limits.min <= nodata <= limits.max and float(nodata).is_integer()
        ok = data != int(nodata) if inside else None
    else:
        ok = data != np.asarray(nodata).astype(data.dtype)
    if data.dtype.kind == "f":
        finite = np.isfinite(data)
        ok = finite if ok is None else np.logical_and(ok, finite, out=ok)
    return np.ones(data.shape, dtype=bool) if ok is None else ok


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
    def _extents(self) -> np.ndarray:
        """(row0, col0, row1, col1) of every tile in the mosaic's grid (for :meth:`tile_parts`;
        a mosaic may have thousands of tiles)."""
        return np.array([(r, c, r + t.height, c + t.width)
                         for (r, c), t in zip(self.offsets, self.tiles)],
                        dtype=np.int64).reshape(-1, 4)

    def tile_parts(self, window: Window) -> list[tuple[int, Window, Window]]:
        """The tiles ``window`` (of the mosaic) touches, in priority order: (index, the part
        in the mosaic's grid, the same part in the tile's grid)."""
        r0, c0 = int(window.row_off), int(window.col_off)
        r1, c1 = r0 + int(window.height), c0 + int(window.width)
        e = self._extents
        hits = np.flatnonzero((e[:, 0] < r1) & (e[:, 2] > r0) & (e[:, 1] < c1) & (e[:, 3] > c0))
        parts = []
        for index in hits.tolist():
            tr0, tc0, tr1, tc1 = (int(v) for v in e[index])
            top, left = max(r0, tr0), max(c0, tc0)
            inner = Window(left, top, min(c1, tc1) - left, min(r1, tr1) - top)
            parts.append((index, inner, Window(left - tc0, top - tr0, inner.width, inner.height)))
        return parts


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
        self._readers: OrderedDict[int, DemReader] = OrderedDict()

    def _reader(self, index: int) -> DemReader:
        reader = self._readers.get(index)
        if reader is not None:
            self._readers.move_to_end(index)
            return reader
        while len(self._readers) >= self._max_open:
            self._readers.popitem(last=False)[1].close()
        reader = self._readers[index] = DemReader(self.mosaic.tiles[index], self._cache, index)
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
        InputError
            A tile cannot be read; the message names it.
        """
        rows, cols = int(window.height), int(window.width)
        parts = self.mosaic.tile_parts(window)
        dem = valid = None
        for index, inner, tile_window in parts:
            try:
                values, ok = self._reader(index).read(tile_window)
            except RasterioError as exc:
                message = str(exc).splitlines()[0] if str(exc) else "read failed"
                raise InputError(f"{self.mosaic.tiles[index].path}: {message}") from None
            scale = self.mosaic.scales[index]
            if scale != 1.0:
                values = (values.astype(np.float64) * scale).astype(np.float32)
            if len(parts) == 1 and inner == window:  # one tile covers the window
                return values, ok
            if dem is None:
                dem, valid = _no_data(rows, cols)
            r0 = int(inner.row_off - window.row_off)
            c0 = int(inner.col_off - window.col_off)
            target = (slice(r0, r0 + values.shape[0]), slice(c0, c0 + values.shape[1]))
            take = ok & ~valid[target]  # the first tile with a valid value wins
            np.copyto(dem[target], values, where=take)
            valid[target] |= take
        if dem is None:
            return _no_data(rows, cols)
        return dem, valid


def open_reader(source: DemInfo | MosaicInfo, cache: BlockCache | None = None
                ) -> DemReader | MosaicReader:
    """A reader for one DEM band or a mosaic of tiles (sharing ``cache``, if given)."""
    if isinstance(source, MosaicInfo):
        return MosaicReader(source, cache=cache)
    return DemReader(source, cache)


#: DEFLATE level unless the user gives one. With the predictor, level 1 (libdeflate) writes
#: byte shading 4x faster than level 6 and smaller than gdaldem's default (level 6, no
#: predictor); see the README's Performance section.
DEFAULT_DEFLATE_LEVEL = "1"


def creation_options(user: dict[str, str], dtype: str, threads: int | None = None
                     ) -> dict[str, str]:
    """Our defaults (tiled 512×512, DEFLATE level 1, a predictor for the dtype, ``threads``
    compression threads or all cores) under the user's."""
    options = dict(DEFAULT_CREATION_OPTIONS)
    options["PREDICTOR"] = "3" if dtype == "float32" else "2"
    options["NUM_THREADS"] = str(threads) if threads else "ALL_CPUS"
    options.update({k.upper(): str(v) for k, v in user.items()})
    if options.get("COMPRESS", "").upper() == "DEFLATE" and "ZLEVEL" not in options:
        options["ZLEVEL"] = DEFAULT_DEFLATE_LEVEL
    return options


def output_block_shape(options: dict[str, str]) -> tuple[int, int]:
    """Block (rows, cols) the output will have with these creation options."""
    if options.get("TILED", "NO").upper() in ("YES", "TRUE", "1"):
        return int(options.get("BLOCKYSIZE", 256)), int(options.get("BLOCKXSIZE", 256))
    return int(options.get("BLOCKYSIZE", 1)), 0


def check_output_path(path: str, overwrite: bool) -> None:
    """Refuse an existing output without ``overwrite`` and a missing output folder."""
    folder = os.path.dirname(os.path.abspath(path))
    if not os.path.isdir(folder):
        raise OutputError(f"{path}: output folder {folder} does not exist")
    if os.path.isdir(path):
        raise OutputError(f"{path}: is a folder")
    if os.path.exists(path) and not overwrite:
        raise OutputError(f"{path}: exists (use --overwrite to replace it)")
    if not os.access(folder, os.W_OK):
        raise OutputError(f"{path}: output folder {folder} is not writable")


@dataclass(frozen=True)
class OutputSpec:
    """How an output raster is written.

    Attributes
    ----------
    path : str
    dtype : str
        ``uint8`` or ``float32``.
    creation_options : dict
        Final GDAL creation options.
    overwrite : bool
    description : str
        Band description.
    tags : dict
        Dataset metadata (method, parameters, version).
    overviews : bool
        Build internal overviews (average resampling, nodata excluded).
    cog : bool
        Convert the completed file into a Cloud-Optimized GeoTIFF (with overviews).
    unit : str, optional
        Band unit; default ``1`` (dimensionless) for float32 and ``DN`` for byte.
    """

    path: str
    dtype: str
    creation_options: dict[str, str]
    overwrite: bool
    description: str
    tags: dict[str, str]
    overviews: bool = False
    cog: bool = False
    unit: str | None = None

    @property
    def nodata(self) -> float:
        """The output's nodata value."""
        return NODATA[self.dtype]


class AtomicGeoTIFF:
    """A GeoTIFF written to a hidden temporary file beside its path and renamed when complete.

    Use as a context manager; leaving it with an exception (Ctrl-C included) deletes the
    temporary file and leaves any existing output untouched.
    """

    def __init__(self, spec: OutputSpec, like: DemInfo):
        check_output_path(spec.path, spec.overwrite)
        self.spec = spec
        folder, name = os.path.split(os.path.abspath(spec.path))
        self.temp_path = os.path.join(folder, f".{name}.{uuid.uuid4().hex[:8]}.partial")
        self.statistics = BandStatistics()
        profile = {
            "driver": "GTiff", "count": 1, "dtype": spec.dtype,
            "width": like.width, "height": like.height,
            "crs": rasterio.crs.CRS.from_wkt(like.crs_wkt), "transform": like.transform,
            "nodata": spec.nodata, **spec.creation_options,
        }
        # The GDAL environment is entered around each call, not held: several outputs may be
        # open at once (batch) and rasterio environments must nest.
        try:
            with rasterio.Env(**GDAL_ENV):
                self._dst = rasterio.open(self.temp_path, "w", **profile)
        except RasterioError as exc:
            raise OutputError(f"{spec.path}: cannot create ({exc})") from None
        self._like = like

    def write(self, window: Window, values: np.ndarray,
              statistics: BandStatistics | None = None) -> None:
        """Write one window of encoded values (with their statistics, if already known)."""
        with rasterio.Env(**GDAL_ENV):
            self._dst.write(values, 1, window=window)
        if statistics is None:
            self.statistics.add(values, self.spec.nodata)
        else:
            self.statistics.merge(statistics)

    def _finish_metadata(self) -> None:
        dst = self._dst
        dst.set_band_description(1, self.spec.description)
        dst.units = (self.spec.unit or ("1" if self.spec.dtype == "float32" else "DN"),)
        dst.colorinterp = [ColorInterp.gray]
        tags = dict(self.spec.tags)
        if self._like.area_or_point:
            tags["AREA_OR_POINT"] = self._like.area_or_point
        dst.update_tags(**tags)
        dst.update_tags(1, **self.statistics.tags())

    def __enter__(self) -> AtomicGeoTIFF:
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        try:
            with rasterio.Env(**GDAL_ENV):
                if exc_type is None:
                    self._finish_metadata()
                self._dst.close()
                if exc_type is None:
                    self._publish()
        except BaseException:
            self._discard()
            raise
        finally:
            if exc_type is not None:
                self._discard()
        if exc_type is None:
            self._commit()

    def _publish(self) -> None:
        """Overviews and COG conversion of the completed temporary file (still hidden)."""
        if self.spec.overviews or self.spec.cog:
            build_overviews(self.temp_path)
        if self.spec.cog:
            cog_path = self.temp_path + ".cog"
            try:
                convert_to_cog(self.temp_path, cog_path, self.spec.creation_options)
                os.replace(cog_path, self.temp_path)
            finally:
                if os.path.exists(cog_path):
                    os.unlink(cog_path)

    def _discard(self) -> None:
        try:
            os.unlink(self.temp_path)
        except FileNotFoundError:
            pass

    def _commit(self) -> None:
        path = self.spec.path
        if self.spec.overwrite:
            os.replace(self.temp_path, path)
            return
        try:  # link() refuses to replace: a file that appeared meanwhile is never clobbered
            os.link(self.temp_path, path)
        except FileExistsError:
            self._discard()
            raise OutputError(f"{path}: appeared while running; result discarded "
                              "(use --overwrite to replace it)") from None
        except OSError:  # file systems without hard links
            if os.path.exists(path):
                self._discard()
                raise OutputError(f"{path}: exists (use --overwrite to replace it)") from None
            os.replace(self.temp_path, path)
            return
        self._discard()


#: Extensions a folder given as batch input is searched for (case-insensitive).
RASTER_EXTENSIONS = (".tif", ".tiff", ".hgt", ".vrt", ".asc", ".img", ".bil", ".flt", ".dem",
                     ".jp2")


def expand_inputs(items: Iterable[str],
                  exclude: Callable[[str], bool] = lambda path: False) -> list[str]:
    """The input paths that files, globs, folders and ``@list`` files name, in order.

    Parameters
    ----------
    items : iterable of str
        A path (kept as given, even if missing: it fails later like any unreadable input);
        a glob (``*.tif``, sorted); a folder (its files with a :data:`RASTER_EXTENSIONS`
        extension, sorted, not recursive); ``@FILE``: one item per line (blank lines and ``#``
        comments ignored, relative paths relative to FILE's folder).
    exclude : callable
        Drops files found through globs and folders (e.g. earlier outputs of the batch).

    Returns
    -------
    list of str
        Without duplicates (the first occurrence is kept).

    Raises
    ------
    InputError
        An unreadable list file, a glob matching nothing, a folder without rasters.
    """
    found: list[str] = []
    for item in items:
        if item.startswith("@"):
            list_path = item[1:]
            try:
                with open(list_path, encoding="utf-8") as handle:
                    lines = [line.strip() for line in handle]
            except OSError as exc:
                raise InputError(f"{item}: cannot read the list ({exc.strerror})") from None
            base = os.path.dirname(list_path)
            entries = [line if os.path.isabs(line) or not _is_local(line)
                       else os.path.join(base, line)
                       for line in lines if line and not line.startswith("#")]
            found.extend(expand_inputs(entries, exclude))
        elif any(ch in item for ch in "*?[") and _is_local(item):
            matches = sorted(glob.glob(item))
            if not matches:
                raise InputError(f"{item}: matches no file")
            for match in matches:
                if os.path.isdir(match):
                    found.extend(_folder_rasters(match, exclude))
                elif not exclude(match):
                    found.append(match)
        elif _is_local(item) and os.path.isdir(item):
            rasters = _folder_rasters(item, exclude)
            if not rasters:
                raise InputError(f"{item}: no rasters ({', '.join(RASTER_EXTENSIONS)}) in folder")
            found.extend(rasters)
        else:
            found.append(item)
    seen: set[str] = set()
    unique = []
    for path in found:
        ident = os.path.realpath(path) if _is_local(path) else path
        if ident not in seen:
            seen.add(ident)
            unique.append(path)
    return unique


def _folder_rasters(folder: str, exclude: Callable[[str], bool]) -> list[str]:
    names = sorted(name for name in os.listdir(folder)
                   if name.lower().endswith(RASTER_EXTENSIONS) and not name.startswith("."))
    paths = [os.path.join(folder, name) for name in names]
    return [path for path in paths if os.path.isfile(path) and not exclude(path)]


def ensure_output_folder(folder: str) -> None:
    """Create ``folder`` (and its parents) if missing; refuse a file or an unwritable folder."""
    if os.path.exists(folder) and not os.path.isdir(folder):
        raise OutputError(f"{folder}: is not a folder")
    try:
        os.makedirs(folder, exist_ok=True)
    except OSError as exc:
        raise OutputError(f"{folder}: cannot create the output folder ({exc.strerror})") from None
    if not os.access(folder, os.W_OK):
        raise OutputError(f"{folder}: output folder is not writable")


_VRT_TYPES = {"uint8": "Byte", "float32": "Float32"}


def write_vrt(path: str, grid: DemInfo, outputs: list[tuple[str, Window]], dtype: str) -> None:
    """Write a GDAL VRT mosaicking ``outputs`` on ``grid``, atomically.

    Parameters
    ----------
    path : str
        The VRT; replaced if it exists (it only indexes the outputs).
    grid : DemInfo
        The mosaic's size, transform and CRS.
    outputs : list of (str, Window)
        Each output file and its extent as a window of ``grid``; sources are relative to the
        VRT's folder. Where outputs overlap, the first listed wins.
    dtype : str
        The outputs' dtype (``uint8`` or ``float32``).
    """
    from xml.sax.saxutils import escape, quoteattr  # (it imports urllib: 30 ms at start-up)

    folder = os.path.dirname(os.path.abspath(path))
    t = grid.transform
    nodata = NODATA[dtype]
    sources = []
    for source, window in reversed(outputs):  # later sources are drawn over earlier ones
        rel = os.path.relpath(os.path.abspath(source), folder)
        w, h = int(window.width), int(window.height)
        sources.append(
            "    <SimpleSource>\n"
            f"      <SourceFilename relativeToVRT=\"1\">{escape(rel)}</SourceFilename>\n"
            "      <SourceBand>1</SourceBand>\n"
            f"      <SourceProperties RasterXSize=\"{w}\" RasterYSize=\"{h}\" "
            f"DataType=\"{_VRT_TYPES[dtype]}\" BlockXSize=\"{min(w, 512)}\" "
            f"BlockYSize=\"{min(h, 512)}\"/>\n"
            f"      <SrcRect xOff=\"0\" yOff=\"0\" xSize=\"{w}\" ySize=\"{h}\"/>\n"
            f"      <DstRect xOff=\"{int(window.col_off)}\" yOff=\"{int(window.row_off)}\" "
            f"xSize=\"{w}\" ySize=\"{h}\"/>\n"
            "    </SimpleSource>\n")
    xml = (f"<VRTDataset rasterXSize=\"{grid.width}\" rasterYSize=\"{grid.height}\">\n"
           f"  <SRS dataAxisToSRSAxisMapping=\"1,2\">{escape(grid.crs_wkt)}</SRS>\n"
           f"  <GeoTransform>{t.c!r}, {t.a!r}, {t.b!r}, {t.f!r}, {t.d!r}, {t.e!r}</GeoTransform>\n"
           f"  <VRTRasterBand dataType={quoteattr(_VRT_TYPES[dtype])} band=\"1\">\n"
           f"    <NoDataValue>{nodata!r}</NoDataValue>\n"
           "    <ColorInterp>Gray</ColorInterp>\n"
           "    <Description>obscurance</Description>\n"
           + "".join(sources) +
           "  </VRTRasterBand>\n</VRTDataset>\n")
    temp = os.path.join(folder, f".{os.path.basename(path)}.{uuid.uuid4().hex[:8]}.partial")
    try:
        with open(temp, "w", encoding="utf-8") as handle:
            handle.write(xml)
        os.replace(temp, path)
    except OSError as exc:
        try:
            os.unlink(temp)
        except OSError:
            pass
        raise OutputError(f"{path}: cannot write the VRT ({exc.strerror})") from None
# ---------------------------------------------------------------- web- and QGIS-ready outputs
#: Smallest overview edge built.
OVERVIEW_MIN_SIZE = 256


def overview_factors(width: int, height: int, smallest: int = OVERVIEW_MIN_SIZE) -> list[int]:
    """Factors 2, 4, 8, ... until the overview's longer edge is at most ``smallest``."""
    factors = []
    factor = 2
    while max(width, height) / (factor // 2) > smallest:
        factors.append(factor)
        factor *= 2
    return factors


def build_overviews(path: str) -> None:
    """Build internal overviews of a GeoTIFF with average resampling (nodata excluded)."""
    from rasterio.enums import Resampling

    with rasterio.open(path, "r+") as dst:
        factors = overview_factors(dst.width, dst.height)
        if factors:
            dst.build_overviews(factors, Resampling.average)
            dst.update_tags(ns="rio_overview", resampling="average")


def _cog_options(options: dict[str, str]) -> dict[str, str]:
    """Our GeoTIFF creation options translated for GDAL's COG driver."""
    cog = {"BLOCKSIZE": options.get("BLOCKXSIZE", "512"), "OVERVIEWS": "AUTO",
           "RESAMPLING": "AVERAGE", "BIGTIFF": options.get("BIGTIFF", "IF_SAFER")}
    if "COMPRESS" in options:
        cog["COMPRESS"] = options["COMPRESS"]
    predictor = {"2": "STANDARD", "3": "FLOATING_POINT"}.get(options.get("PREDICTOR", ""), None)
    if predictor and cog.get("COMPRESS", "NONE").upper() in ("DEFLATE", "LZW", "ZSTD"):
        cog["PREDICTOR"] = predictor
    for key in ("ZLEVEL", "LEVEL", "NUM_THREADS"):
        if key in options:
            cog["LEVEL" if key == "ZLEVEL" else key] = options[key]
    return cog


def convert_to_cog(source: str, target: str, options: dict[str, str]) -> None:
    """Copy a completed GeoTIFF to a Cloud-Optimized GeoTIFF (GDAL's COG driver)."""
    from rasterio.shutil import copy as gdal_copy

    try:
        gdal_copy(source, target, driver="COG", **_cog_options(options))
    except RasterioError as exc:
        raise OutputError(f"{target}: COG conversion failed ({exc})") from None


def _elevation_bounds(info: DemInfo, shape: tuple[int, int]) -> tuple[float, float] | None:
    """(min, max) of the valid elevations of ``info``'s band read at ``shape``; None if none."""
    with _open(info.path) as probe:
        block_rows = probe.block_shapes[info.band - 1][0]
        row_bytes = probe.width * min(block_rows, probe.height) * np.dtype(probe.dtypes[0]).itemsize
    # A decimated read visits the blocks row by row: GDAL's block cache must hold a row of
    # blocks, or every output row decodes its blocks again (41 s instead of 0.4 s at 4096²).
    # In bytes (a value this large is bytes however GDAL or rasterio reads it).
    cache_bytes = min(512 * 2 ** 20, max(32 * 2 ** 20, 2 * row_bytes + 8 * 2 ** 20))
    with rasterio.Env(**{**GDAL_ENV, "GDAL_CACHEMAX": cache_bytes}), _open(info.path) as src:
        data = src.read(info.band, out_shape=shape).astype(np.float64)
        ok = np.isfinite(data)
        if info.uses_mask_band:
            ok &= src.read_masks(info.band, out_shape=shape) > 0
        elif info.nodata is not None and not np.isnan(info.nodata):
            ok &= data != info.nodata
    if not ok.any():
        return None
    return float(data[ok].min()), float(data[ok].max())


def elevation_range(source: DemInfo | MosaicInfo, max_size: int = 1024) -> float | None:
    """Range (max - min) of the valid elevations, from a decimated read; None if all nodata.

    For a :class:`MosaicInfo` the range is over all its tiles, in the mosaic's vertical unit,
    each tile read with the decimation the whole mosaic would get (so a mosaic of at most
    ``max_size`` px a side gives exactly what the merged raster gives). Computed once per
    batch, it is the same for every tile.
    """
    info = source.info if isinstance(source, MosaicInfo) else source
    scale = max(1.0, max(info.width, info.height) / max_size)
    if not isinstance(source, MosaicInfo):
        shape = (max(1, round(info.height / scale)), max(1, round(info.width / scale)))
        bounds = _elevation_bounds(info, shape)
        return None if bounds is None else bounds[1] - bounds[0]
    low, high = math.inf, -math.inf
    for tile, factor in zip(source.tiles, source.scales):
        shape = (max(1, round(tile.height / scale)), max(1, round(tile.width / scale)))
        bounds = _elevation_bounds(tile, shape)
        if bounds is None:
            continue
        values = (bounds[0] * factor, bounds[1] * factor)
        low, high = min(low, *values), max(high, *values)
    return None if low > high else float(high - low)


def sidecar_path(output: str, suffix: str) -> str:
    """``output`` with its extension replaced by ``suffix`` (``.qml``)."""
    return os.path.splitext(output)[0] + suffix


def _atomic_write_bytes(path: str, payload: bytes, overwrite: bool) -> None:
    check_output_path(path, overwrite)
    folder, name = os.path.split(os.path.abspath(path))
    temp = os.path.join(folder, f".{name}.{uuid.uuid4().hex[:8]}.partial")
    try:
        with open(temp, "wb") as handle:
            handle.write(payload)
        os.replace(temp, path)
    finally:
        if os.path.exists(temp):
            os.unlink(temp)


#: QGIS's QgsPainting::BlendMode value of "Multiply", as QGIS writes it into a style's
#: <blendMode> (QPainter::CompositionMode_Multiply would be 13; QML stores QGIS's own enum).
QGIS_BLEND_MULTIPLY = 6


def qml_style(minimum: float, maximum: float, blend_mode: int = QGIS_BLEND_MULTIPLY) -> str:
    """A QGIS raster layer style: single-band gray, min/max stretch, multiply blending."""
    return f"""<!DOCTYPE qgis PUBLIC 'http://mrcc.com/qgis.dtd' 'SYSTEM'>
<qgis version="3.28.0" styleCategories="AllStyleCategories">
  <pipe>
    <rasterrenderer type="singlebandgray" grayBand="1" gradient="BlackToWhite" opacity="1" alphaBand="-1" nodataColor="">
      <rasterTransparency/>
      <minMaxOrigin>
        <limits>None</limits>
        <extent>WholeRaster</extent>
        <statAccuracy>Exact</statAccuracy>
        <cumulativeCutLower>0.02</cumulativeCutLower>
        <cumulativeCutUpper>0.98</cumulativeCutUpper>
        <stdDevFactor>2</stdDevFactor>
      </minMaxOrigin>
      <contrastEnhancement>
        <minValue>{minimum:.10g}</minValue>
        <maxValue>{maximum:.10g}</maxValue>
        <algorithm>StretchToMinimumMaximum</algorithm>
      </contrastEnhancement>
    </rasterrenderer>
    <brightnesscontrast brightness="0" contrast="0" gamma="1"/>
    <huesaturation saturation="0" grayscaleMode="0" colorizeOn="0" colorizeRed="255" colorizeGreen="128" colorizeBlue="128" colorizeStrength="100"/>
    <rasterresampler maxOversampling="2"/>
    <resamplingStage>resamplingFilter</resamplingStage>
  </pipe>
  <blendMode>{blend_mode}</blendMode>
</qgis>
"""


def display_range(statistics: dict[str, str]) -> tuple[float, float]:
    """The stretch a viewer should use: the 2–98 % cut of the written values (QGIS's default),
    else their minimum and maximum, else [0, 1]."""
    for low_key, high_key in (("OBSCURANCE_DISPLAY_MIN", "OBSCURANCE_DISPLAY_MAX"),
                              ("STATISTICS_MINIMUM", "STATISTICS_MAXIMUM")):
        if low_key in statistics and high_key in statistics:
            low, high = float(statistics[low_key]), float(statistics[high_key])
            if high > low:
                return low, high
    return 0.0, 1.0


def write_qml(output: str, statistics: dict[str, str], overwrite: bool) -> str:
    """Write the QGIS style ``OUTPUT.qml`` beside ``output`` atomically; returns its path."""
    path = sidecar_path(output, ".qml")
    low, high = display_range(statistics)
    _atomic_write_bytes(path, qml_style(low, high).encode("utf-8"), overwrite)
    return path


def write_preview(raster: str, png: str, overwrite: bool, max_size: int = 1024) -> tuple[int, int]:
    """A downsampled gray PNG quick-look of a written output (nodata transparent).

    Returns
    -------
    (width, height) of the PNG.
    """
    from rasterio.enums import Resampling

    check_output_path(png, overwrite)
    folder, name = os.path.split(os.path.abspath(png))
    temp = os.path.join(folder, f".{name}.{uuid.uuid4().hex[:8]}.partial")
    try:
        with rasterio.Env(**GDAL_ENV), rasterio.open(raster) as src:
            scale = max(1.0, max(src.width, src.height) / max_size)
            shape = (max(1, round(src.height / scale)), max(1, round(src.width / scale)))
            data = src.read(1, out_shape=shape, resampling=Resampling.average, masked=True)
            # The tone a user sees in QGIS: the band's display range (2-98 %) stretched.
            low, high = display_range(src.tags(1))
            v = np.ma.filled(data.astype(np.float64), np.nan)
            t = np.clip((v - low) / (high - low), 0.0, 1.0)
            values = np.where(np.isnan(v), 0, np.rint(np.nan_to_num(t) * 254) + 1)
            values = values.astype(np.uint8)
            profile = {"driver": "PNG", "width": shape[1], "height": shape[0], "count": 1,
                       "dtype": "uint8", "nodata": 0}
            with warnings.catch_warnings():  # a quick-look PNG is not georeferenced
                warnings.simplefilter("ignore", NotGeoreferencedWarning)
                with rasterio.open(temp, "w", **profile) as dst:
                    dst.write(values, 1)
        os.replace(temp, png)
    except RasterioError as exc:
        raise OutputError(f"{png}: cannot write the preview ({exc})") from None
    finally:
        for leftover in (temp, temp + ".aux.xml"):
            if os.path.exists(leftover):
                os.unlink(leftover)
    return shape[1], shape[0]
