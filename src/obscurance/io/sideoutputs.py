"""Side outputs of a written raster: overviews, Cloud-Optimized GeoTIFF, QGIS style, preview.

Each is written atomically beside its final name (:mod:`obscurance.tempfiles`).
"""

from __future__ import annotations

import os
import warnings

import numpy as np
import rasterio
from rasterio._err import CPLE_BaseError  # what a PNG's close raises (not a RasterioError)
from rasterio.errors import NotGeoreferencedWarning, RasterioError

from ..errors import OutputError
from .reading import GDAL_ENV
from .outputpaths import check_output_path, remove_quietly, temporary_path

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



def sidecar_path(output: str, suffix: str) -> str:
    """``output`` with its extension replaced by ``suffix`` (``.qml``)."""
    return os.path.splitext(output)[0] + suffix


def _atomic_write_bytes(path: str, payload: bytes, overwrite: bool) -> None:
    check_output_path(path, overwrite)
    temp = temporary_path(path)
    try:
        with open(temp, "wb") as handle:
            handle.write(payload)
        os.replace(temp, path)
    except OSError as exc:  # a full disk, an immutable or read-only file
        raise OutputError(f"{path}: cannot write ({exc.strerror or exc})") from None
    finally:
        remove_quietly(temp)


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
    """The stretch a viewer should use: the band's display range (``OBSCURANCE_DISPLAY_MIN``
    and ``_MAX``: the 2–98 % cut of the terrain's values, flat water and constant areas left
    out, see :meth:`~obscurance.encoding.BandStatistics.display_range`), else the minimum
    and maximum, else [0, 1]."""
    for low_key, high_key in (("OBSCURANCE_DISPLAY_MIN", "OBSCURANCE_DISPLAY_MAX"),
                              ("STATISTICS_MINIMUM", "STATISTICS_MAXIMUM")):
        if low_key in statistics and high_key in statistics:
            low, high = float(statistics[low_key]), float(statistics[high_key])
            if high > low:
                return low, high
    return 0.0, 1.0


def write_qml(output: str, statistics: dict[str, str], overwrite: bool,
              shown: tuple[float, float] | None = None) -> str:
    """Write the QGIS style ``OUTPUT.qml`` beside ``output`` atomically; returns its path.

    Its stretch is ``shown`` (a batch's one range for all its tiles), else the band's
    :func:`display_range`."""
    path = sidecar_path(output, ".qml")
    low, high = shown if shown is not None and shown[1] > shown[0] else display_range(
        statistics)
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
    temp = temporary_path(png)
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
                # GDAL may report a failed write (a full disk) only on its stderr
                with rasterio.open(temp) as written:
                    written.read(1)
        os.replace(temp, png)
    except (RasterioError, CPLE_BaseError, OSError) as exc:
        why = getattr(exc, "strerror", None) or (str(exc).splitlines() or [repr(exc)])[0]
        raise OutputError(f"{png}: cannot write the preview ({why})") from None
    finally:
        remove_quietly(temp, temp + ".aux.xml")
    return shape[1], shape[0]
