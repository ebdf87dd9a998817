"""Writing GeoTIFF outputs atomically.

:class:`AtomicGeoTIFF` writes an output beside its final name (:mod:`obscurance.tempfiles`)
and renames it into place only when complete, so that an interrupted run never leaves a
partial or clobbered OUTPUT. :func:`creation_options` gives our GDAL creation options under
the user's.
"""

from __future__ import annotations

import functools
import logging
import os
import shutil
import uuid
from dataclasses import dataclass

import numpy as np
import rasterio
import rasterio.shutil
import rasterio.transform
from rasterio.enums import ColorInterp
from rasterio.errors import RasterioError
from rasterio.windows import Window

from ..encoding import NODATA, BandStatistics
from ..errors import OutputError, ParameterError
from .reading import GDAL_ENV, WRITER_ENV, DemInfo, gdal_env
from .sideoutputs import build_overviews, convert_to_cog
from .tiffcheck import TiffError, missing_block
from .outputpaths import OVERWRITE_HINT, check_output_path, remove_quietly, temporary_path

#: Our GeoTIFF creation options, under the user's ``--co``.
DEFAULT_CREATION_OPTIONS: dict[str, str] = {
    "TILED": "YES", "BLOCKXSIZE": "512", "BLOCKYSIZE": "512",
    "COMPRESS": "DEFLATE", "BIGTIFF": "IF_SAFER",
}

#: DEFLATE level unless the user gives one. With the predictor, level 1 (libdeflate) writes
#: byte shading 4x faster than level 6 and smaller than gdaldem's default (level 6, no
#: predictor); see the README's Performance section.
DEFAULT_DEFLATE_LEVEL = "1"
#: Free space below which a failed write is reported as a full disk.
LOW_DISK_BYTES = 16 * 1024 * 1024
#: Most compression threads asked of GDAL, whatever ``--jobs`` says.
MAX_GDAL_THREADS = 256


def creation_options(user: dict[str, str], dtype: str, threads: int | None = None
                     ) -> dict[str, str]:
    """Our defaults (tiled 512×512, DEFLATE level 1, a predictor for the dtype, ``threads``
    compression threads or all cores) under the user's."""
    options = dict(DEFAULT_CREATION_OPTIONS)
    options["PREDICTOR"] = "3" if dtype == "float32" else "2"
    options["NUM_THREADS"] = str(min(threads, MAX_GDAL_THREADS)) if threads else "ALL_CPUS"
    options.update({k.upper(): str(v) for k, v in user.items()})
    if options.get("COMPRESS", "").upper() == "DEFLATE" and "ZLEVEL" not in options:
        options["ZLEVEL"] = DEFAULT_DEFLATE_LEVEL
    return options


class _GdalWarnings(logging.Handler):
    """Collects the warnings GDAL reports (through rasterio's logger) while installed."""

    def __init__(self) -> None:
        super().__init__(logging.WARNING)
        self.messages: list[str] = []

    def emit(self, record: logging.LogRecord) -> None:
        self.messages.append(record.getMessage())


def check_creation_options(options: dict[str, str], dtype: str) -> None:
    """Refuse creation options GDAL's GTiff driver rejects or warns about (it would otherwise
    ignore them, e.g. ``COMPRESS=FOO`` silently writes an uncompressed file).

    A 16 × 16 dataset is written in memory with ``options``; any warning or error is an error.

    Raises
    ------
    ParameterError
        Naming ``--co`` and GDAL's message.
    """
    logger = logging.getLogger("rasterio._env")
    handler = _GdalWarnings()
    logger.addHandler(handler)
    path = f"/vsimem/obscurance-co-check-{uuid.uuid4().hex}.tif"
    profile = {**options, "driver": "GTiff", "count": 1, "dtype": dtype, "width": 16,
               "height": 16, "crs": "EPSG:3857",
               "transform": rasterio.transform.from_origin(0, 16, 1, 1)}
    failure = None
    try:
        with rasterio.Env(**GDAL_ENV):
            with rasterio.open(path, "w", **profile) as dst:
                dst.write(np.zeros((16, 16), dtype=dtype), 1)
    except Exception as exc:  # noqa: BLE001 - whatever GDAL raises is the user's option
        failure = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
    finally:
        logger.removeHandler(handler)
        try:
            with rasterio.Env():
                rasterio.shutil.delete(path)
        except Exception:  # noqa: BLE001 - nothing was created
            pass
    messages = ([failure] if failure else []) + handler.messages
    if messages:
        name = os.path.basename(path)
        text = "; ".join(dict.fromkeys(
            m.replace(f"{name}: ", "").replace("CPLE_", "").strip().rstrip(".")
            for m in messages))
        raise ParameterError(f"--co: GDAL's GTiff driver does not accept these creation "
                             f"options: {text}")


def output_block_shape(options: dict[str, str]) -> tuple[int, int]:
    """Block (rows, cols) the output will have with these creation options."""
    if options.get("TILED", "NO").upper() in ("YES", "TRUE", "1"):
        return int(options.get("BLOCKYSIZE", 256)), int(options.get("BLOCKXSIZE", 256))
    return int(options.get("BLOCKYSIZE", 1)), 0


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


@functools.lru_cache(maxsize=16)
def crs_of(wkt: str) -> rasterio.crs.CRS:
    """The CRS of ``wkt``, built once for all the outputs of a batch that share it."""
    return rasterio.crs.CRS.from_wkt(wkt)


class AtomicGeoTIFF:
    """A GeoTIFF written to a hidden temporary file beside its path and renamed when complete.

    Use as a context manager; leaving it with an exception (Ctrl-C included) deletes the
    temporary file and leaves any existing output untouched. ``temp_path`` (default: a new
    :func:`temporary_path`) lets the caller know the name before the file exists, so that an
    interruption while it is being created can still remove it.
    """

    def __init__(self, spec: OutputSpec, like: DemInfo, temp_path: str | None = None):
        check_output_path(spec.path, spec.overwrite)
        self.spec = spec
        self.temp_path = temp_path or temporary_path(spec.path)
        self.statistics = BandStatistics()
        #: The STATISTICS_* tags written (set when the output is finished).
        self.statistics_tags: dict[str, str] = {}
        profile = {
            "driver": "GTiff", "count": 1, "dtype": spec.dtype,
            "width": like.width, "height": like.height,
            "crs": crs_of(like.crs_wkt), "transform": like.transform,
            "nodata": spec.nodata, **spec.creation_options,
        }
        # The GDAL environment is entered around each call, not held: several outputs may be
        # open at once (batch) and rasterio environments must nest.
        try:
            with gdal_env(WRITER_ENV):
                self._dst = rasterio.open(self.temp_path, "w", **profile)
        except RasterioError as exc:
            self._discard()
            raise OutputError(f"{spec.path}: cannot create ({exc})") from None
        except BaseException:  # interrupted while GDAL created the file
            self._discard()
            raise
        self._like = like

    def write(self, window: Window, values: np.ndarray,
              statistics: BandStatistics | None = None) -> None:
        """Write one window of encoded values (with their statistics, if already known)."""
        if self._dst.closed:
            self.resume()
        try:
            with gdal_env(WRITER_ENV):
                self._dst.write(values, 1, window=window)
        except (RasterioError, OSError) as exc:
            raise OutputError(f"{self.spec.path}: cannot write ({self._why(exc)})") from None
        if statistics is None:
            self.statistics.add(values, self.spec.nodata)
        else:
            self.statistics.merge(statistics)

    def suspend(self) -> None:
        """Close the temporary file for now, incomplete (to bound the files open at once);
        :meth:`resume` (or the next :meth:`write`) reopens it."""
        if self._dst.closed:
            return
        try:
            with gdal_env(WRITER_ENV):
                self._dst.close()
        except (RasterioError, OSError) as exc:
            raise OutputError(f"{self.spec.path}: cannot write ({self._why(exc)})") from None

    def resume(self) -> None:
        """Reopen the temporary file closed by :meth:`suspend` (for update)."""
        if not self._dst.closed:
            return
        try:
            with gdal_env(WRITER_ENV):
                self._dst = rasterio.open(self.temp_path, "r+")
        except (RasterioError, OSError) as exc:
            raise OutputError(f"{self.spec.path}: cannot reopen ({self._why(exc)})") from None

    def _finish_metadata(self) -> None:
        dst = self._dst
        dst.set_band_description(1, self.spec.description)
        dst.units = (self.spec.unit or ("1" if self.spec.dtype == "float32" else "DN"),)
        dst.colorinterp = [ColorInterp.gray]
        tags = dict(self.spec.tags)
        if self._like.area_or_point:
            tags["AREA_OR_POINT"] = self._like.area_or_point
        dst.update_tags(**tags)
        self.statistics_tags = self.statistics.tags()
        dst.update_tags(1, **self.statistics_tags)

    def __enter__(self) -> AtomicGeoTIFF:
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        try:
            with gdal_env(WRITER_ENV):
                if exc_type is None:
                    self.resume()
                    self._finish_metadata()
                if not self._dst.closed:
                    self._dst.close()
                if exc_type is None:
                    self._check_complete()
                    self._publish()
                    if self.spec.overviews or self.spec.cog:
                        self._check_complete()
        except (RasterioError, OSError) as error:
            self._discard()
            if exc_type is not None:  # already failing: that error is the one to report
                return
            raise OutputError(f"{self.spec.path}: cannot write ({self._why(error)})") from None
        except BaseException:
            self._discard()
            raise
        finally:
            if exc_type is not None:
                self._discard()
        if exc_type is None:
            self._commit()

    def _check_complete(self) -> None:
        """Refuse a closed temporary file that is not whole.

        GDAL's compression threads and its flush on closing report a failed write (a full
        disk) only on its own stderr, and closing succeeds: the file may then be empty, or
        have blocks that were never written or lie past its end. Its first directory is read
        straight from the file (:func:`~obscurance.io.tiffcheck.missing_block`).

        Raises
        ------
        OSError
            Naming the first missing block.
        """
        sparse = self.spec.creation_options.get("SPARSE_OK", "").upper() in (
            "YES", "TRUE", "ON", "1")  # blocks of nodata alone may be left out
        try:
            why = missing_block(self.temp_path, self._like.width, self._like.height, sparse)
        except TiffError:
            raise OSError("the written file cannot be read back") from None
        if why is not None:
            raise OSError(why)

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
                remove_quietly(cog_path)

    def _why(self, exc: BaseException) -> str:
        """GDAL's reason, and whether the disk is full (libtiff only says "write error")."""
        text = _gdal_message(exc)
        try:
            free = shutil.disk_usage(os.path.dirname(self.temp_path)).free
        except OSError:
            return text
        if free < LOW_DISK_BYTES and not text.startswith("disk full"):
            return f"disk full: {free // 1024} KB free; {text}"
        return text

    def _discard(self) -> None:
        remove_quietly(self.temp_path, self.temp_path + ".aux.xml")

    def _commit(self) -> None:
        try:
            self._rename_into_place()
        except OSError as exc:  # e.g. an immutable or read-only output, a full disk
            self._discard()
            raise OutputError(f"{self.spec.path}: cannot replace it ({exc.strerror or exc}); "
                              "nothing was written") from None

    def _rename_into_place(self) -> None:
        path = self.spec.path
        if self.spec.overwrite:
            os.replace(self.temp_path, path)
            return
        try:  # link() refuses to replace: a file that appeared meanwhile is never clobbered
            os.link(self.temp_path, path)
        except FileExistsError:
            self._discard()
            raise OutputError(f"{path}: appeared while running; result discarded "
                              f"({OVERWRITE_HINT})") from None
        except OSError:  # file systems without hard links
            if os.path.exists(path):
                self._discard()
                raise OutputError(f"{path}: exists ({OVERWRITE_HINT})") from None
            os.replace(self.temp_path, path)
            return
        self._discard()


def _gdal_message(exc: BaseException) -> str:
    """GDAL's first line for ``exc``, with the cause a bare rasterio error hides."""
    text = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
    cause = exc.__cause__ or exc.__context__
    if cause is not None and "See previous exception" in text and str(cause):
        text = str(cause).splitlines()[0]
    if isinstance(exc, OSError) and exc.strerror:
        text = exc.strerror
    if "No space left" in text or "disk full" in text.lower():
        return "disk full: " + text
    return text
