"""Writing GeoTIFF outputs atomically.

:class:`AtomicGeoTIFF` writes an output beside its final name (:mod:`obscurance.tempfiles`)
and renames it into place only when complete, so that an interrupted run never leaves a
partial or clobbered OUTPUT. :func:`creation_options` gives our GDAL creation options under
the user's.
"""

from __future__ import annotations

import os
from dataclasses import dataclass

import numpy as np
import rasterio
from rasterio.enums import ColorInterp
from rasterio.errors import RasterioError
from rasterio.windows import Window

from .encoding import NODATA, BandStatistics
from .errors import OutputError
from .reading import GDAL_ENV, DemInfo
from .sideoutputs import build_overviews, convert_to_cog
from .outputpaths import check_output_path, temporary_path

#: Our GeoTIFF creation options, under the user's ``--co``.
DEFAULT_CREATION_OPTIONS: dict[str, str] = {
    "TILED": "YES", "BLOCKXSIZE": "512", "BLOCKYSIZE": "512",
    "COMPRESS": "DEFLATE", "BIGTIFF": "IF_SAFER",
}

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
        self.temp_path = temporary_path(spec.path)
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
