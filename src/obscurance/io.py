"""Raster input and output, by job (this module keeps the names importable from one place):

* :mod:`obscurance.reading`: :class:`DemInfo`, :func:`describe_dem`, :class:`DemReader`.
* :mod:`obscurance.mosaic`: :class:`MosaicInfo`, :class:`MosaicReader`, :func:`open_reader`,
  :func:`elevation_limits`, :func:`elevation_range`.
* :mod:`obscurance.geotiff`: :class:`AtomicGeoTIFF`, :class:`OutputSpec`,
  :func:`creation_options`.
* :mod:`obscurance.outputpaths`: :func:`check_output_path` and the temporary names beside an
  output.
* :mod:`obscurance.vrt`: :func:`write_vrt`.
* :mod:`obscurance.sideoutputs`: overviews, COG, QGIS style, preview PNG.
* :mod:`obscurance.batch_inputs`: :func:`expand_inputs`, :func:`ensure_output_folder`.
"""

from __future__ import annotations

from .batch_inputs import RASTER_EXTENSIONS, ensure_output_folder, expand_inputs
from .geotiff import (DEFAULT_CREATION_OPTIONS, DEFAULT_DEFLATE_LEVEL, AtomicGeoTIFF,
                      OutputSpec, creation_options, output_block_shape)
from .outputpaths import check_output_path, temporary_path
from .mosaic import (ElevationLimits, MosaicInfo, MosaicReader, elevation_limits,
                     elevation_range, open_reader)
from .reading import GDAL_ENV, READER_ENV, DemInfo, DemReader, describe_dem
from .sideoutputs import (OVERVIEW_MIN_SIZE, QGIS_BLEND_MULTIPLY, build_overviews,
                          convert_to_cog, display_range, overview_factors, qml_style,
                          sidecar_path, write_preview, write_qml)
from .vrt import write_vrt

__all__ = [
    "AtomicGeoTIFF", "DEFAULT_CREATION_OPTIONS", "DEFAULT_DEFLATE_LEVEL", "DemInfo", "DemReader",
    "ElevationLimits", "GDAL_ENV", "MosaicInfo", "MosaicReader", "OVERVIEW_MIN_SIZE", "OutputSpec",
    "QGIS_BLEND_MULTIPLY", "RASTER_EXTENSIONS", "READER_ENV", "build_overviews",
    "check_output_path", "convert_to_cog", "creation_options", "describe_dem", "display_range",
    "elevation_limits", "elevation_range", "ensure_output_folder", "expand_inputs", "open_reader",
    "output_block_shape", "overview_factors", "qml_style", "sidecar_path", "temporary_path",
    "write_preview", "write_qml", "write_vrt",
]
