"""The options the commands share, and what every command does alike.

* Option groups as decorators: :func:`method_options` (one ``method_opts``:
  :class:`~obscurance.params.MethodOptions`), :func:`relief_options` (``relief``:
  :class:`~obscurance.params.ReliefOptions`), :func:`io_options` with :func:`publish_options`
  or :func:`batch_publish_options` (``write``: :class:`~obscurance.api.WriteOptions`).
* :func:`click_error` (an :class:`~obscurance.errors.ObscuranceError` as click's error),
  :func:`echo` (a report line on stderr), :func:`progress_callback` (a progress bar or
  ``PROGRESS`` lines).
"""

from __future__ import annotations

import functools
import os
import sys
from typing import Any

import click

from ..api import WriteOptions
from .types import (MAX_DIRECTIONS, CreationOption, LengthParam, LightParam, MemoryParam,
                    NodataParam, RateParam, WeightParam, ZFactorParam,
                    CrsParam)
from ..errors import ObscuranceError, ParameterError
from ..kernel_cache import configure_notice
from ..params import VERTICAL_UNITS, MethodOptions, ReliefOptions
from ..resolvers import DEFAULT_METHOD, method_entries, method_names
from ..units import HORIZONTAL_UNITS


#: ``ctx.meta`` key: the command runs as this process's command line (``obscurance ...``:
#: :meth:`obscurance.cli.main._Commands.main` called without arguments), not inside a
#: program that called it (tests, ``rio obscurance``).
COMMAND_LINE = "obscurance.command_line"


def _collect(function, names: tuple[str, ...], into: str, factory):
    """Wrap a click callback so that the options ``names`` arrive as one ``factory`` object."""

    @functools.wraps(function)
    def wrapper(*args, **kwargs):
        kwargs[into] = factory(**{name: kwargs.pop(name) for name in names if name in kwargs})
        return function(*args, **kwargs)

    return wrapper


_METHOD_FIELDS = ("method", "piece_size", "offset", "decay", "z_unit", "directions", "radius",
                  "horizon_algorithm", "z_factor")
_RELIEF_FIELDS = ("lights", "multidirectional", "ambient", "diffuse", "shadows", "shadow_length",
                  "sky", "sun_size")
_WRITE_FIELDS = ("dtype", "creation_options", "overwrite", "block_size", "jobs", "memory_limit",
                 "band", "nodata", "cog", "overviews", "qml", "preview", "crs")



def _write_options(creation_options: tuple = (), nodata: tuple = (), **kwargs) -> WriteOptions:
    """The I/O options as :class:`WriteOptions` (``--jobs`` unset: the plan's default)."""
    values = tuple(value for group in nodata or () for value in group)
    return WriteOptions(creation_options=dict(creation_options), nodata=values or None,
                        **kwargs)


def method_options(function):
    """The method's options (shared by the commands that compute W); they reach the command
    as one ``method_opts`` (:class:`~obscurance.params.MethodOptions`)."""
    function = _collect(function, _METHOD_FIELDS, "method_opts", MethodOptions)
    options = [
        click.option("--method", type=click.Choice(method_names()), default=DEFAULT_METHOD,
                     show_default=True,
                     help="; ".join(f"{m.name}: {m.summary}" for m in method_entries()) + "."),
        click.option("--piece-size", type=LengthParam(HORIZONTAL_UNITS), metavar="LENGTH",
                     help="The ground scale S (spline: the piece edge): 32px, 500m, 1600ft, "
                          "0.01deg; a bare number is pixels (as for every length). "
                          "[default: S = 32 px of ground; "
                          "spline pieces S/2]"),
        click.option("--offset", type=LengthParam(VERTICAL_UNITS, positive=False),
                     metavar="LENGTH",
                     help="spline: the paper's C, e.g. -2m; a bare number is in the DEM's "
                          "vertical unit. [default: -0.00503 x piece]"),
        click.option("--decay", type=RateParam(), metavar="RATE",
                     help="spline and horizon: the paper's k, e.g. 0.05/m or 0.015/ft; a bare "
                          "number is per DEM vertical unit. [default: spline 0.887 / piece; "
                          "horizon 1 / S]"),
        click.option("--directions", type=click.IntRange(1, MAX_DIRECTIONS), metavar="N",
                     help="horizon: azimuths. [default: 16]"),
        click.option("--radius", type=LengthParam(HORIZONTAL_UNITS),
                     metavar="LENGTH",
                     help="horizon: search radius, e.g. 100m, 64px, 0.01deg; a bare number "
                          "is pixels; "
                          "beyond the raster's diagonal it is the diagonal. "
                          "[default: 3 x piece size]"),
        click.option("--horizon-algorithm", type=click.Choice(["pyramid", "exact"]),
                     help="horizon: pyramid = exact near each pixel, beyond it the highest "
                          "pixel of windows (levels of a pyramid) centred on the ray (cost "
                          "logarithmic in the radius); exact = one sample per "
                          "pixel of radius (the reference). [default: pyramid]"),
        click.option("--z-unit", type=click.Choice(["m", "ft", "us-ft"]),
                     help="Vertical unit of the DEM, overriding the file's. [default: the "
                          "band's unit or the CRS's vertical axis, else m]"),
        click.option("--z-factor", "-z", type=ZFactorParam(), metavar="FACTOR",
                     help="Vertical exaggeration (as gdaldem -z, QGIS's Z factor): heights "
                          "are multiplied by it before anything is computed. [default: 1]"),
    ]
    for option in reversed(options):
        function = option(function)
    return function


def io_options(function):
    """Options about reading, processing and writing; with :func:`publish_options` they reach
    the command as one ``write`` (:class:`~obscurance.api.WriteOptions`)."""
    function = _collect(function, _WRITE_FIELDS, "write", _write_options)
    options = [
        click.option("--band", type=click.IntRange(min=1), default=1, show_default=True,
                     help="Input band."),
        click.option("--nodata", type=NodataParam(), multiple=True,
                     help="Heights that are nodata in addition to the input's own nodata "
                          "(and mask), e.g. 0 to mask a sea at 0; several: --nodata 0 "
                          "--nodata -32767, or --nodata 0,-32767."),
        click.option("--crs", type=CrsParam(), metavar="CRS",
                     help="The input's CRS, for a DEM that has none (photogrammetry, local "
                          "grids) or instead of its own, as gdal_edit.py -a_srs (the input "
                          "is not changed; the output carries it): EPSG:26910, WKT, PROJ."),
        click.option("--dtype", type=click.Choice(["byte", "float32"]), default="byte",
                     show_default=True,
                     help="byte: 1..255 for W 0..1, 0 = nodata (like gdaldem hillshade); "
                          "float32: W in [0, 1], nodata -9999."),
        click.option("--block-size", type=click.IntRange(min=16), metavar="N",
                     help="Processing window edge in pixels. [default: from --memory-limit]"),
        click.option("--memory-limit", type=MemoryParam(), default="128MB", show_default=True,
                     help="Working memory for the windows in flight and the cache of decoded "
                          "input blocks (a quarter of it, at most 32 MB)."),
        click.option("--jobs", "-j", type=click.IntRange(min=1),
                     help="Workers, and GDAL compression threads; 1 uses one core. "
                          "[default: all cores]"),
        click.option("--co", "creation_options", type=CreationOption(), multiple=True,
                     help="GDAL creation option over our defaults (TILED=YES, 512x512 blocks, "
                          "COMPRESS=DEFLATE, ZLEVEL=1, PREDICTOR, BIGTIFF=IF_SAFER, "
                          "NUM_THREADS=--jobs); e.g. ZLEVEL=6 for 8 % smaller, slower "
                          "writing. Repeatable."),
        click.option("--overwrite", is_flag=True, help="Replace an existing OUTPUT."),
        click.option("--quiet", "-q", is_flag=True, callback=_remember_quiet,
                     help="No report and no progress bar."),
        click.option("--progress-format", type=click.Choice(["bar", "lines"]), default="bar",
                     show_default=True, expose_value=False, callback=_remember_progress_format,
                     help="bar: a progress bar when stderr is a terminal; lines: one "
                          "'PROGRESS <done> <total>' line per window on stderr (for programs, "
                          "e.g. the QGIS plugin; also with --quiet), and 'NOTICE <text>' "
                          "when the kernels compile."),
    ]
    for option in reversed(options):
        function = option(function)
    return function


def _publish_option_list(preview: bool) -> list:
    options = [
        click.option("--cog", is_flag=True,
                     help="Write a Cloud-Optimized GeoTIFF (GDAL's COG driver; with overviews)."),
        click.option("--overviews", is_flag=True,
                     help="Build internal overviews (average resampling, nodata excluded)."),
        click.option("--qml", is_flag=True,
                     help="Also write a QGIS style OUTPUT.qml: gray, min/max stretch from the "
                          "statistics, multiply blending."),
    ]
    if preview:
        options.append(click.option(
            "--preview", type=click.Path(dir_okay=False), metavar="FILE.png",
            help="Also write a downsampled PNG quick-look (at most 1024 px)."))
    return options


def publish_options(function):
    """Options for QGIS- and web-ready outputs (every command that writes a raster)."""
    for option in reversed(_publish_option_list(preview=True)):
        function = option(function)
    return function


def batch_publish_options(function):
    """:func:`publish_options` for one output per tile: without ``--preview``."""
    for option in reversed(_publish_option_list(preview=False)):
        function = option(function)
    return function


def relief_options(function):
    """The lighting options of ``obscurance relief``; they reach the command as one ``relief``
    (:class:`~obscurance.params.ReliefOptions`)."""
    function = _collect(function, _RELIEF_FIELDS, "relief", ReliefOptions)
    options = [
        click.option("--light", "lights", type=LightParam(), multiple=True,
                     help="A light: azimuth clockwise from north, altitude above the horizon "
                          "(degrees, as gdaldem) and optional intensity. Repeatable. "
                          "[default: 315,45]"),
        click.option("--multidirectional", is_flag=True,
                     help="gdaldem's -multidirectional: azimuths 225, 270, 315, 360 weighted "
                          "per pixel by aspect (altitude/intensity from --light)."),
        click.option("--ambient", type=WeightParam(), metavar="WEIGHT",
                     help="Weight of the obscurance W, the paper's (I_A + I'_S) k_A. "
                          "[default: 0.45]"),
        click.option("--diffuse", type=WeightParam(), metavar="WEIGHT",
                     help="Weight of the direct light, the paper's k_D. [default: 0.55]"),
        click.option("--shadows", is_flag=True,
                     help="Cast shadows: a light counts only where no terrain blocks it."),
        click.option("--shadow-length",
                     type=LengthParam(HORIZONTAL_UNITS),
                     metavar="LENGTH",
                     help="How far to look for blocking terrain: 2km, 500m, 100px, 0.05deg; "
                          "a bare number is pixels; beyond the raster's diagonal it is the "
                          "diagonal. [default: relief / tan(altitude), at most 1024 px]"),
        click.option("--sun-size", type=click.FloatRange(0.0, 30.0), metavar="DEG",
                     help="Soft shadows: each light is a disc of this angular diameter, lit "
                          "by the fraction of it above the horizon (0: hard shadows; the real "
                          "sun is 0.53). [default: 0]"),
        click.option("--sky", type=click.Choice(["uniform", "overcast", "clear"]),
                     help="Light the ambient term by this sky (`obscurance sky`, its horizon "
                          "from --directions and --radius): W * S / S_uniform; clear: the "
                          "sun of the first --light. [default: uniform, W alone]"),
    ]
    for option in reversed(options):
        function = option(function)
    return function


def click_error(exc: ObscuranceError) -> click.ClickException:
    """A bad option value is a usage error (exit status 2); anything else fails (1)."""
    if isinstance(exc, ParameterError):
        return click.UsageError(str(exc), click.get_current_context(silent=True))
    return click.ClickException(str(exc))


def nodata_note(info) -> str:  # noqa: ANN001 - a DemInfo
    """``, nodata -32767, 0`` (every value that counts as nodata, and the mask) for the
    report's raster line."""
    values = [f"{value:g}" for value in info.nodata_values]
    if info.uses_mask_band:
        values.append("the mask band")
    return f", nodata {', '.join(values)}" if values else ""


def compile_kernels_first(method_opts: MethodOptions, relief: ReliefOptions | None,
                          dtype: str) -> None:
    """Before a run whose kernels are not compiled yet: compile them in child processes (see
    :mod:`obscurance.precompile`), with the one compile notice
    (:func:`~obscurance.kernel_cache.notify_compiling`: unless ``-q``, in the progress format
    asked for). A command started from the command line (``obscurance ...``) is replaced by
    the children's coordinator and started again once they are done, so that its own
    libraries do not wait beside them; called before anything is reported or written. Where
    no cache folder can be written the run compiles in its own process (a child's work would
    be lost)."""
    from ..kernel_cache import cache_location, notify_compiling
    from ..planning import check_dtype
    from ..precompile import (NO_PRECOMPILE, compile_first, kernels_cached,
                              restart_compiling_first)

    numpy_dtype = check_dtype(dtype)
    if os.environ.get(NO_PRECOMPILE) or cache_location().folder is None or kernels_cached(
            method_opts.method, relief is not None, numpy_dtype,
            method_opts.horizon_algorithm):
        return
    notify_compiling()
    context = click.get_current_context(silent=True)
    if context is not None and context.meta.get(COMMAND_LINE):
        restart_compiling_first(method_opts, relief, numpy_dtype)  # returns if it cannot
    compile_first(method_opts, relief, numpy_dtype)


def mark_kernels_ready(method_opts: MethodOptions, relief: ReliefOptions | None,
                       dtype: str) -> None:
    """After a run that ended well: every kernel it needed is in the cache now (loaded, or
    compiled and saved); mark that kind of run so that the next one does not compile first
    (:func:`~obscurance.precompile.ready_marker`; the compiling chain marks it too, but a run
    may have compiled in its own process)."""
    from ..planning import check_dtype
    from ..precompile import mark_ready, ready_marker

    marker = ready_marker(method_opts.method, relief is not None, check_dtype(dtype),
                          method_opts.horizon_algorithm)
    if marker and not os.path.exists(marker):
        mark_ready(marker)


def echo(message: str) -> None:
    click.echo(message, err=True)


def _remember_progress_format(ctx: click.Context, param: click.Parameter, value: str) -> None:
    ctx.meta["obscurance.progress_format"] = value
    configure_notice(lines=value == "lines")


def _remember_quiet(ctx: click.Context, param: click.Parameter, value: bool) -> bool:
    configure_notice(quiet=value)
    return value


def _progress_lines(done: int, total: int) -> None:
    """``--progress-format lines``: one machine-readable line per window."""
    sys.stderr.write(f"PROGRESS {done} {total}\n")
    sys.stderr.flush()


def progress_callback(quiet: bool, label: str):
    """The progress callback: ``PROGRESS`` lines with ``--progress-format lines``, else one
    advancing a click progress bar on stderr (None unless stderr is a terminal and not
    ``quiet``)."""
    context = click.get_current_context(silent=True)
    if context is not None and context.meta.get("obscurance.progress_format") == "lines":
        return _progress_lines
    if quiet or not sys.stderr.isatty():
        return None
    state: dict[str, Any] = {"bar": None, "done": 0}

    def advance(done: int, total: int) -> None:
        if state["bar"] is None:
            bar = click.progressbar(length=total, label=label, file=sys.stderr,
                                    show_eta=True, show_percent=True)
            bar.__enter__()
            state["bar"] = bar
        state["bar"].update(done - state["done"])
        state["done"] = done
        if done == total:
            state["bar"].__exit__(None, None, None)

    return advance
