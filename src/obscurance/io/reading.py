"""Reading DEMs: the only module that opens input rasters.

* :func:`describe_dem` reads what the rest of the package needs to know about an input.
* :class:`DemReader` reads windows (with halos reaching beyond the raster) as float32 plus a
  validity mask.
* :func:`elevation_bounds` reads the lowest and highest valid heights (every pixel, on
  threads); :func:`statistics_bounds` takes them from the band's exact statistics instead.

The virtual mosaic of a batch's tiles, read through :class:`DemReader`, is in
:mod:`obscurance.io.mosaic`.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Sequence
from concurrent.futures import ThreadPoolExecutor
from typing import Any

import numpy as np
import rasterio
from rasterio.enums import MaskFlags
from rasterio.errors import RasterioError, RasterioIOError
from rasterio.windows import Window

from .blockcache import BlockCache
from .deminfo import DemInfo
from .gdalenv import GDAL_ENV, READER_ENV, WRITER_ENV, gdal_env  # noqa: F401 - re-exported
from .inputchecks import check_crs, damaged_header, gdal_messages, has_tiff_signature
from ..errors import BandError, InputError


def nodata_values(nodata: float | Sequence[float] | None) -> tuple[float, ...]:
    """``--nodata`` as a tuple of values (one number, several, or none)."""
    if nodata is None:
        return ()
    if isinstance(nodata, (int, float)):
        return (float(nodata),)
    return tuple(float(v) for v in nodata)


def _same_value(a: float, b: float) -> bool:
    return a == b or (np.isnan(a) and np.isnan(b))


def is_local(path: str) -> bool:
    return not (path.startswith("/vsi") or "://" in path)


def open_dataset(path: str):
    """Open ``path`` with rasterio; a missing, unreadable or non-raster file is an
    :class:`InputError` naming it."""
    if is_local(path) and not os.path.exists(path):
        raise InputError(f"{path}: no such file")
    if is_local(path) and os.path.isdir(path):
        raise InputError(f"{path}: is a folder, not a raster")
    try:
        return rasterio.open(path)
    except RasterioIOError as exc:
        message = str(exc).splitlines()[0] if str(exc) else "unreadable"
        if is_local(path) and not os.access(path, os.R_OK):
            raise InputError(f"{path}: permission denied") from None
        if is_local(path) and has_tiff_signature(path):
            raise InputError(f"{path}: truncated or unreadable TIFF: not a raster GDAL can "
                             f"read ({message})") from None
        raise InputError(f"{path}: not a raster GDAL can read ({message})") from None
    except RasterioError as exc:  # pragma: no cover - other GDAL failures
        raise InputError(f"{path}: {exc}") from None

def describe_dem(path: str, band: int = 1, nodata: float | Sequence[float] | None = None,
                 crs: str | None = None) -> DemInfo:
    """Open ``path`` and describe one band, checking it can be processed (see
    :func:`describe_unless`, which this is with nothing skipped)."""
    info = describe_unless(path, None, band, nodata, check_crs(crs) if crs is not None else None)
    assert info is not None  # nothing skipped
    return info


def describe_unless(path: str, skip: Callable[[dict[str, str]], bool] | None, band: int = 1,
                    nodata: float | Sequence[float] | None = None,
                    crs_wkt: str | None = None) -> DemInfo | None:
    """Open ``path`` and describe one band, checking it can be processed, unless ``skip``.

    Parameters
    ----------
    path : str
        Any GDAL-readable raster (GeoTIFF, .hgt, VRT, /vsi paths).
    band : int
        1-based band index.
    nodata : float or sequence of float, optional
        Values that are nodata in addition to the band's own nodata (and mask).
    skip : callable, optional
        ``skip(dataset_tags)``: True for a file not to describe (e.g. an output of ours among
        a batch's inputs), for which None is returned; the file is opened once either way.
    crs_wkt : str, optional
        The DEM's CRS as WKT (``--crs``, checked: :func:`~obscurance.io.inputchecks.check_crs`),
        used instead of the file's own, or where it has none (as ``gdal_edit.py -a_srs``,
        without changing the file).

    Returns
    -------
    DemInfo or None

    Raises
    ------
    InputError
        Missing, unreadable or truncated file, no CRS, rotated or sheared geotransform, band
        out of range.
    """
    with gdal_env(GDAL_ENV), gdal_messages() as messages, open_dataset(path) as src:
        dataset_tags = src.tags()
        if skip is not None and skip(dataset_tags):
            return None
        damaged = damaged_header(messages)
        if damaged is not None and (src.crs is None or src.transform.is_identity):
            raise InputError(f"{path}: truncated or unreadable: GDAL cannot read its header "
                             f"({damaged})")
        if not 1 <= band <= src.count:
            raise BandError(f"--band {band}: {path}: band {band} out of range (the file has "
                            f"{src.count})")
        t = src.transform
        if (t.a == 0 or t.e == 0 or t.is_identity) and src.crs is None:
            raise InputError(f"{path}: is not georeferenced: it has no CRS and no "
                             "geotransform (a picture, not a DEM? assign both, e.g. "
                             "gdal_edit.py -a_srs EPSG:... -a_ullr ...)")
        if src.crs is None and crs_wkt is None:
            raise InputError(f"{path}: has no CRS: give it with --crs (e.g. --crs EPSG:26910), "
                             "or assign one with gdal_edit.py -a_srs")
        check_blocks(src, path, band)
        if t.b != 0 or t.d != 0:
            raise InputError(f"{path}: rotated or sheared geotransforms are not supported "
                             "(warp it north-up first, e.g. gdalwarp)")
        if t.a == 0 or t.e == 0 or t.is_identity:
            raise InputError(f"{path}: has no geotransform")
        if np.dtype(src.dtypes[band - 1]).kind == "c":
            raise InputError(f"{path}: complex-valued bands are not elevations")
        if crs_wkt is None:
            crs_wkt = src.crs.to_wkt()
        flags = src.mask_flag_enums[band - 1]
        own_nodata = src.nodatavals[band - 1]
        given = nodata_values(nodata)
        values = ([] if own_nodata is None else [float(own_nodata)])
        for value in given:
            if not any(_same_value(value, v) for v in values):
                values.append(value)
        effective = values[0] if values else None
        uses_mask = (own_nodata is None
                     and MaskFlags.all_valid not in flags
                     and (MaskFlags.per_dataset in flags or MaskFlags.alpha in flags))
        unit = src.units[band - 1] if src.units else None
        return DemInfo(
            path=path, band=band, width=src.width, height=src.height,
            dtype=src.dtypes[band - 1], crs_wkt=crs_wkt, transform=t,
            nodata=None if effective is None else float(effective), uses_mask_band=uses_mask,
            z_unit_from_file=unit or None, area_or_point=dataset_tags.get("AREA_OR_POINT"),
            tags=dict(dataset_tags), scale=float(src.scales[band - 1] or 1.0),
            offset=float(src.offsets[band - 1] or 0.0),
            block_shape=(int(src.block_shapes[band - 1][0]), int(src.block_shapes[band - 1][1])),
            extra_nodata=tuple(values[1:]), band_tags=dict(src.tags(band)),
        )


#: Blocks whose extent in the file is checked against its size (see :func:`check_blocks`);
#: beyond, the last rows of blocks (where a truncated download ends) are checked.
MAX_CHECKED_BLOCKS = 65536


def check_blocks(src: Any, path: str, band: int) -> None:
    """Refuse a GeoTIFF whose blocks lie past the end of its file (a truncated download: the
    header is intact, the blocks are not), naming the first such block and its offset.

    Other formats, remote files and sparse blocks are not checked here (a read error names
    the file when it happens).

    Raises
    ------
    InputError
    """
    if src.driver != "GTiff" or not is_local(path) or not os.path.isfile(path):
        return
    size = os.path.getsize(path)
    rows, cols = (int(n) for n in src.block_shapes[band - 1])
    nrows, ncols = -(-src.height // max(rows, 1)), -(-src.width // max(cols, 1))
    first_row = max(0, nrows - MAX_CHECKED_BLOCKS // max(ncols, 1))
    for row in range(first_row, nrows):
        for col in range(ncols):
            offset = src.get_tag_item(f"BLOCK_OFFSET_{col}_{row}", "TIFF", bidx=band)
            length = src.get_tag_item(f"BLOCK_SIZE_{col}_{row}", "TIFF", bidx=band)
            if not offset or not length:
                continue
            if int(offset) + int(length) > size:
                raise InputError(
                    f"{path}: truncated or damaged: block (row {row}, column {col}) at byte "
                    f"offset {int(offset)} (+{int(length)} bytes) lies past the end of the "
                    f"file ({size} bytes)")


def gdal_message(exc: BaseException) -> str:
    """GDAL's own first line for ``exc`` (rasterio's "Read failed. See previous exception"
    hides it in the cause)."""
    text = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
    cause = exc.__cause__ or exc.__context__
    if cause is not None and str(cause) and ("previous exception" in text or not text):
        text = str(cause).splitlines()[0]
    return text


class DemReader:
    """Reads windows of one DEM band as float32 with a validity mask.

    Opened once per worker; windows may extend beyond the raster (halos), where the result is
    NaN / invalid. Worker threads of one process may share a :class:`BlockCache` so that the
    blocks under overlapping halos are decoded once.
    """

    def __init__(self, info: DemInfo, cache: BlockCache | None = None, cache_key: Any = 0,
                 lazy: bool = False):
        self.info = info
        self._cache = cache
        self._cache_key = cache_key
        self._src: Any = None
        if not lazy:  # lazy: opened at the first block not in the cache
            self._open()

    def _open(self) -> Any:
        # The GDAL environment is entered around each call, not held: a MosaicReader keeps
        # many readers and closes them in any order, and rasterio environments must nest.
        if self._src is None:
            with gdal_env(READER_ENV):
                self._src = open_dataset(self.info.path)
        return self._src

    def close(self) -> None:
        """Close the dataset."""
        if self._src is not None:
            with gdal_env(READER_ENV):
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
            return no_data_window(rows, cols)
        if self._cache is not None:
            values, ok = self._cache.read(self._cache_key, inner, self._decode)
        else:
            values, ok = self._decode(inner)
        if inner == window:  # inside the raster: no copy into a padded array
            return values, ok
        dem, valid = no_data_window(rows, cols)
        r0 = int(inner.row_off - window.row_off)
        c0 = int(inner.col_off - window.col_off)
        target = (slice(r0, r0 + values.shape[0]), slice(c0, c0 + values.shape[1]))
        dem[target] = values
        valid[target] = ok
        return dem, valid

    def _decode(self, inner: Window) -> tuple[np.ndarray, np.ndarray]:
        """Read ``inner`` (inside the raster): float32 heights, NaN where not valid."""
        info = self.info
        src = self._open()
        try:
            with gdal_env(READER_ENV):
                data = src.read(info.band, window=inner)
                masks = (src.read_masks(info.band, window=inner)
                         if info.uses_mask_band else None)
        except RasterioError as exc:
            r0, c0 = int(inner.row_off), int(inner.col_off)
            raise InputError(f"{info.path}: cannot read rows {r0}..{r0 + int(inner.height) - 1}"
                             f", columns {c0}..{c0 + int(inner.width) - 1} "
                             f"({gdal_message(exc)})") from None
        if (data.dtype == np.float32 and masks is None and info.scale == 1.0
                and info.offset == 0.0 and data.flags.c_contiguous and not info.extra_nodata):
            from ._nodata_kernels import mask_nodata

            ok = np.empty(data.shape, dtype=bool)
            has_nodata = (info.nodata is not None and not np.isnan(info.nodata)
                          and abs(info.nodata) <= float(np.finfo(np.float32).max))
            mask_nodata(data, has_nodata, np.float32(info.nodata if has_nodata else 0.0), ok)
            return data, ok
        ok = _valid_values(data, masks, info.nodata_values)
        if info.scale != 1.0 or info.offset != 0.0:
            values = (data * np.float64(info.scale) + np.float64(info.offset)).astype(np.float32)
        else:
            values = data if data.dtype == np.float32 else data.astype(np.float32)
        np.copyto(values, np.float32(np.nan), where=~ok)
        return values, ok


def no_data_window(rows: int, cols: int) -> tuple[np.ndarray, np.ndarray]:
    """A window with no data: NaN heights, all invalid."""
    return np.full((rows, cols), np.nan, dtype=np.float32), np.zeros((rows, cols), dtype=bool)


def _not_value(data: np.ndarray, nodata: float) -> np.ndarray | None:
    """Where ``data`` is not ``nodata`` (None: everywhere)."""
    if np.isnan(nodata):
        return None
    if data.dtype.kind in "iu":
        limits = np.iinfo(data.dtype)
        inside = limits.min <= nodata <= limits.max and float(nodata).is_integer()
        return data != int(nodata) if inside else None
    with np.errstate(over="ignore"):  # beyond float32: inf, which finite excludes anyway
        return data != np.asarray(nodata).astype(data.dtype)


def _valid_values(data: np.ndarray, masks: np.ndarray | None,
                  nodata: float | Sequence[float] | None) -> np.ndarray:
    """Where ``data`` holds elevations: the mask band (if any), not any nodata value, and
    finite."""
    ok = masks > 0 if masks is not None else None
    for value in nodata_values(nodata):
        other = _not_value(data, value)
        if other is not None:
            ok = other if ok is None else np.logical_and(ok, other, out=ok)
    if data.dtype.kind == "f":
        finite = np.isfinite(data)
        ok = finite if ok is None else np.logical_and(ok, finite, out=ok)
    return np.ones(data.shape, dtype=bool) if ok is None else ok


#: Pixels per read of :func:`elevation_bounds` (whole rows of blocks, about this many).
BOUNDS_CHUNK_PIXELS = 2 ** 20


def elevation_bounds(info: DemInfo, workers: int | None = None) -> tuple[float, float] | None:
    """(min, max) of the valid elevations of ``info``'s band, its scale and offset applied (as
    the reader does); None if none.

    Every pixel is read (the bounds are exact: a decimated read could miss the highest peak),
    in chunks of whole rows of blocks so that each block is decoded once, spread over
    ``workers`` threads (default: the cores; GDAL decodes without the GIL), each with its own
    dataset.
    """
    block_rows = max(1, min(info.block_shape[0] or 1, info.height))
    per_chunk = max(1, BOUNDS_CHUNK_PIXELS // max(1, info.width * block_rows)) * block_rows
    starts = list(range(0, info.height, per_chunk))
    if not starts:
        return None
    if workers is None:
        try:
            workers = len(os.sched_getaffinity(0))
        except AttributeError:  # pragma: no cover - not Linux
            workers = os.cpu_count() or 1
    workers = max(1, min(int(workers), len(starts)))

    def part(first: int) -> tuple[float, float] | None:
        low, high = np.inf, -np.inf
        with rasterio.Env(**READER_ENV), open_dataset(info.path) as src:
            for row in starts[first::workers]:
                window = Window(0, row, info.width, min(per_chunk, info.height - row))
                data = src.read(info.band, window=window)
                masks = src.read_masks(info.band, window=window) if info.uses_mask_band else None
                ok = _valid_values(data, masks, info.nodata_values)
                values = data if ok.all() else data[ok]
                if values.size:
                    low = min(low, float(values.min()))
                    high = max(high, float(values.max()))
        return (low, high) if low <= high else None

    try:
        if workers == 1:
            parts = [part(0)]
        else:
            with ThreadPoolExecutor(max_workers=workers, thread_name_prefix="bounds") as pool:
                parts = list(pool.map(part, range(workers)))
    except RasterioError as exc:
        raise InputError(f"{info.path}: cannot read ({gdal_message(exc)})") from None
    found = [p for p in parts if p is not None]
    if not found:
        return None
    low, high = min(p[0] for p in found), max(p[1] for p in found)
    ends = (low * info.scale + info.offset, high * info.scale + info.offset)
    return min(ends), max(ends)


def statistics_bounds(info: DemInfo) -> tuple[float, float] | None:
    """(min, max) of the band's heights from its statistics, when the file has exact ones
    (``STATISTICS_MINIMUM`` and ``STATISTICS_MAXIMUM`` in its metadata or its ``.aux.xml``, not
    marked ``STATISTICS_APPROXIMATE``) and they count the pixels we count (the file's own
    nodata); its scale and offset applied. None otherwise.

    Nothing is decoded, but statistics can be stale: the caller must check what it reads
    against them (see :func:`obscurance.methods.height_limits.check_heights`).
    """
    if (info.band_tags is not None and "STATISTICS_MINIMUM" not in info.band_tags
            and is_local(info.path) and not any(os.path.exists(side) for side in (
                info.path + ".aux.xml", info.path + ".aux",
                os.path.splitext(info.path)[0] + ".aux"))):
        return None  # no statistics inside, none beside it: nothing to open (a batch's tiles)
    env = {**GDAL_ENV, "GDAL_PAM_ENABLED": "YES"}  # the .aux.xml is read, never written
    try:
        with rasterio.Env(**env), open_dataset(info.path) as src:
            tags = src.tags(info.band)
            own = src.nodatavals[info.band - 1]
    except (RasterioError, InputError):
        return None
    if tags.get("STATISTICS_APPROXIMATE", "NO").upper() in ("YES", "TRUE", "1"):
        return None
    same = (own is None and info.nodata is None) or (
        own is not None and info.nodata is not None
        and (float(own) == info.nodata or (np.isnan(float(own)) and np.isnan(info.nodata))))
    if not same or info.extra_nodata:
        return None  # --nodata changes which pixels count
    try:
        low = float(tags["STATISTICS_MINIMUM"])
        high = float(tags["STATISTICS_MAXIMUM"])
    except (KeyError, ValueError):
        return None
    if not (np.isfinite(low) and np.isfinite(high) and low <= high):
        return None
    ends = (low * info.scale + info.offset, high * info.scale + info.offset)
    return min(ends), max(ends)
