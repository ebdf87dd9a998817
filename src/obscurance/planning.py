"""What ``run`` and ``batch`` plan alike: the product's method and how every output is written.

* :class:`WriteOptions`: how to process and write, as the user gave it (the API's and the
  command line's; :mod:`obscurance.api` hands it on).
* :func:`resolve_product` resolves the W method for a raster (one DEM, or a batch's mosaic)
  and, for relief shading, wraps it in the relief method (the default shadow length from the
  heights of that DEM or of the whole mosaic).
* :func:`plan_outputs` checks the output encoding and the GDAL creation options and fills in
  the job default, once for all outputs; its :class:`OutputPlan` makes each output's
  :class:`~obscurance.io.geotiff.OutputSpec` (:meth:`OutputPlan.spec`).
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field, replace

from . import __version__
from .encoding import byte_encoding_tags
from .engine.pipeline import DEFAULT_MEMORY_LIMIT
from .errors import ParameterError
from .io.geotiff import OutputSpec, check_creation_options, creation_options
from .params import MethodOptions, ReliefOptions, Resolution, resolve, resolve_relief
from .params_sky import SkyOptions, resolve_relief_sky, resolve_sky
from .resolvers.horizon import HORIZON
from .io.mosaic import MosaicInfo, elevation_limits
from .io.reading import DemInfo

#: ``--dtype`` names and the numpy dtype of the output.
DTYPES = {"byte": "uint8", "uint8": "uint8", "float32": "float32"}


@dataclass(frozen=True)
class WriteOptions:
    """How to process and write (none of it changes the values computed).

    Attributes
    ----------
    dtype : str
        ``byte`` (1..255, 0 = nodata, like gdaldem hillshade) or ``float32`` (W in [0, 1],
        nodata -9999).
    creation_options : dict
        GDAL creation options over our defaults.
    overwrite : bool
        Replace an existing output.
    block_size : int, optional
        Processing window edge in pixels; default from ``memory_limit``.
    jobs : int, optional
        Worker threads (and GDAL compression threads); default all cores. 1 runs on one core.
    memory_limit : int
        Bytes for the working arrays of all windows in flight.
    band : int
        Input band (1-based).
    nodata : float or tuple of float, optional
        Values that are nodata in addition to the input's own nodata (and mask).
    cog : bool
        Write a Cloud-Optimized GeoTIFF (implies overviews).
    overviews : bool
        Internal overviews (average resampling, nodata excluded).
    qml : bool
        Also write a QGIS style ``OUTPUT.qml`` (gray, min/max stretch, multiply blending).
    preview : str, optional
        Also write a downsampled PNG quick-look here.
    crs : str, optional
        The input's CRS (``EPSG:26910``, WKT, PROJ) instead of the file's own, or where it has
        none (as ``gdal_edit.py -a_srs``; the input is not changed); the outputs carry it.
    """

    dtype: str = "byte"
    creation_options: dict[str, str] = field(default_factory=dict)
    overwrite: bool = False
    block_size: int | None = None
    jobs: int | None = None
    memory_limit: int = DEFAULT_MEMORY_LIMIT
    band: int = 1
    nodata: float | tuple[float, ...] | None = None
    cog: bool = False
    overviews: bool = False
    qml: bool = False
    preview: str | None = None
    crs: str | None = None


def default_jobs() -> int:
    """All the cores this process may use."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # pragma: no cover - not Linux
        return os.cpu_count() or 1


def check_dtype(dtype: str) -> str:
    """The numpy dtype of an output ``dtype`` (``byte``, ``uint8`` or ``float32``).

    Raises
    ------
    ParameterError
    """
    if dtype not in DTYPES:
        raise ParameterError(f"--dtype {dtype!r}: use one of byte, float32")
    return DTYPES[dtype]


def resolve_product(method: MethodOptions, relief: ReliefOptions | None, info: DemInfo,
                    heights: DemInfo | MosaicInfo | None = None,
                    sky: SkyOptions | None = None) -> Resolution:
    """W's method resolved for the raster ``info`` describes; with ``relief``, the relief
    method wrapping it.

    Parameters
    ----------
    method : MethodOptions
    relief : ReliefOptions, optional
    info : DemInfo
        The grid the method works on: the DEM, or a batch's mosaic.
    heights : DemInfo or MosaicInfo, optional
        Whose elevation range gives the default shadow length (default ``info``; a batch
        gives its mosaic, so that every tile gets the same method): from the bands' exact
        statistics when they have them (then every window checks its heights against them,
        see :func:`~obscurance.methods.height_limits.check_heights`), else read whole.
    sky : SkyOptions, optional
        The product is the sky light S (``obscurance sky``) instead (``relief`` is None).

    Raises
    ------
    ParameterError
    """
    if sky is not None:
        return resolve_sky(sky, method, info)
    shading = method
    if relief is not None and relief.sky is not None and method.method != HORIZON.name:
        # --directions, --radius and --horizon-algorithm are the sky's horizon's here
        shading = replace(method, directions=None, radius=None, horizon_algorithm=None)
    resolution = resolve(shading, info)
    if relief is None:
        return resolution
    limits = None
    if relief.shadows and relief.shadow_length is None:
        limits = elevation_limits(heights if heights is not None else info)
    if limits is None:
        shaded = resolve_relief(relief, resolution, info)
    elif limits.from_statistics:  # checked against every height read (they may be stale)
        shaded = resolve_relief(relief, resolution, info, stated_limits=(limits.low, limits.high))
    else:
        shaded = resolve_relief(relief, resolution, info, limits.range)
    return resolve_relief_sky(shaded, relief, method, info)


@dataclass(frozen=True)
class OutputPlan:
    """How every output of a run or a batch is written (see :func:`plan_outputs`).

    Attributes
    ----------
    dtype : str
        ``uint8`` or ``float32``.
    creation_options : dict
        The final GDAL creation options (checked against GDAL).
    jobs : int
        Workers asked for (``--jobs``, default all cores); also GDAL's compression threads.
    overwrite, overviews, cog : bool
        As in :class:`~obscurance.api.WriteOptions`.
    """

    dtype: str
    creation_options: dict[str, str]
    jobs: int
    overwrite: bool = False
    overviews: bool = False
    cog: bool = False

    def spec(self, path: str, resolution: Resolution, input_path: str,
             tags: dict[str, str] | None = None) -> OutputSpec:
        """The :class:`OutputSpec` of the output ``path`` computed from ``input_path``: the
        method's metadata, the input's name, ``tags``, how bytes encode the value, the
        version."""
        product = resolution.method.product
        return OutputSpec(
            path=path, dtype=self.dtype, creation_options=self.creation_options,
            overwrite=self.overwrite, description=product,
            tags={**resolution.metadata(), "OBSCURANCE_INPUT": os.path.basename(input_path),
                  **(tags or {}),
                  **(byte_encoding_tags(product) if self.dtype == "uint8" else {}),
                  "OBSCURANCE_VERSION": __version__},
            overviews=self.overviews, cog=self.cog)


def plan_outputs(write: WriteOptions) -> OutputPlan:
    """Check ``write``'s encoding and creation options; fill in the job default.

    Raises
    ------
    ParameterError
        An unknown ``dtype``, creation options GDAL rejects.
    """
    dtype = check_dtype(write.dtype)
    jobs = write.jobs or default_jobs()
    options = creation_options(write.creation_options, dtype, jobs)
    if write.creation_options:  # (ours alone are known good: no trial write, ~20-50 ms)
        check_creation_options(options, dtype)
    return OutputPlan(dtype=dtype, creation_options=options, jobs=jobs,
                      overwrite=write.overwrite, overviews=write.overviews, cog=write.cog)
