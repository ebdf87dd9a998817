"""The command line: ``obscurance run`` (also ``rio obscurance``), ``relief``, ``batch`` and
``calibrate`` (``qgis-plugin`` is registered from :mod:`obscurance.cli_qgis`). Parse,
validate, call.

Errors a user can cause are :class:`~obscurance.errors.ObscuranceError`; they are shown as
one line (``Error: ...``): a bad option value (:class:`~obscurance.errors.ParameterError`) is
a usage error, exit status 2, as click's own; other failures exit with 1. SIGINT and SIGTERM
stop any command at once, leaving no output or temporary file, with exit status 130 / 143.
"""

from __future__ import annotations

import atexit
import functools
import gc
import importlib
import logging
import os
import re
import sys

import click

from . import __version__
from .api import WriteOptions, default_jobs, plan_file, run_planned
from .batch import BatchOptions, plan_batch, run_batch
from .errors import ObscuranceError, ParameterError
from .clitypes import LengthParam, RateParam, WeightParam
from .params import PIECE_UNITS, VERTICAL_UNITS, MethodOptions, ReliefOptions
from .pipeline import MIN_MEMORY_LIMIT
from .signals import exit_status, terminate_as_interrupt

_SIZE_RE = re.compile(r"^\s*(\d+(?:\.\d*)?(?:e\+?\d+)?)\s*([kmgt]?i?b?)?\s*$", re.I)
_SIZE_FACTORS = {"": 2 ** 20, "k": 2 ** 10, "m": 2 ** 20, "g": 2 ** 30, "t": 2 ** 40}
#: Largest --memory-limit taken literally (1 PiB: beyond, nothing changes).
MAX_MEMORY_LIMIT = 2 ** 50
#: Most --directions (beyond, the horizon method's cost grows for no visible gain).
MAX_DIRECTIONS = 1024


class MemoryParam(click.ParamType):
    """A memory size: ``512MB``, ``2G``; a bare number is MiB. At least
    :data:`~obscurance.pipeline.MIN_MEMORY_LIMIT`."""

    name = "SIZE"

    def convert(self, value, param, ctx):  # noqa: ANN001 - click's signature
        if isinstance(value, int):
            return value
        match = _SIZE_RE.match(str(value))
        if not match:
            self.fail(f"{value!r} is not a memory size (try 512MB or 2GB)", param, ctx)
        unit = (match.group(2) or "").lower()[:1]
        size = float(match.group(1)) * _SIZE_FACTORS[unit]
        if not size >= MIN_MEMORY_LIMIT:
            self.fail(f"{value!r} is too little to work in (at least "
                      f"{MIN_MEMORY_LIMIT // 2 ** 20}MB)", param, ctx)
        return int(min(size, MAX_MEMORY_LIMIT))


class CreationOption(click.ParamType):
    """A GDAL creation option ``NAME=VALUE``."""

    name = "NAME=VALUE"

    def convert(self, value, param, ctx):  # noqa: ANN001
        if isinstance(value, tuple):
            return value
        name, sep, val = str(value).partition("=")
        if not sep or not name.strip():
            self.fail(f"{value!r} is not NAME=VALUE", param, ctx)
        return name.strip().upper(), val.strip()


class NodataParam(click.ParamType):
    """A nodata value: a number, ``nan`` or ``-3.4e38``."""

    name = "VALUE"

    def convert(self, value, param, ctx):  # noqa: ANN001
        try:
            return float(value)
        except (TypeError, ValueError):
            self.fail(f"{value!r} is not a number", param, ctx)


def _collect(function, names: tuple[str, ...], into: str, factory):
    """Wrap a click callback so that the options ``names`` arrive as one ``factory`` object."""

    @functools.wraps(function)
    def wrapper(*args, **kwargs):
        kwargs[into] = factory(**{name: kwargs.pop(name) for name in names if name in kwargs})
        return function(*args, **kwargs)

    return wrapper


_METHOD_FIELDS = ("method", "piece_size", "offset", "decay", "z_unit", "directions", "radius",
                  "horizon_algorithm")
_RELIEF_FIELDS = ("lights", "multidirectional", "ambient", "diffuse", "shadows", "shadow_length")
_WRITE_FIELDS = ("dtype", "creation_options", "overwrite", "block_size", "jobs", "engine",
                 "memory_limit",
                 "band", "nodata", "cog", "overviews", "qml", "preview")


def _retired_engine_note(ctx: click.Context, param: click.Parameter, value: str) -> str:
    """Say once that a retired engine runs threads (scripts that name it keep working)."""
    if value == "processes":
        click.echo("obscurance: --engine processes is retired: worker threads run instead "
                   "(as fast or faster, half the memory)", err=True)
    return value


def _write_options(creation_options: tuple = (), jobs: int | None = None, **kwargs) -> WriteOptions:
    return WriteOptions(creation_options=dict(creation_options), jobs=jobs or default_jobs(),
                        **kwargs)


def method_options(function):
    """The method's options (shared by the commands that compute W); they reach the command
    as one ``method_opts`` (:class:`~obscurance.params.MethodOptions`)."""
    function = _collect(function, _METHOD_FIELDS, "method_opts", MethodOptions)
    options = [
        click.option("--method", type=click.Choice(["multiscale", "spline", "horizon"]),
                     default="multiscale", show_default=True,
                     help="multiscale: the paper's spline surfaces at pieces S/8 .. 2S, "
                          "depth and tilt terms, calibrated to the integral; spline: the "
                          "paper's O(N) heuristic, one piece size; horizon: the obscurance "
                          "integral itself, by horizon marching."),
        click.option("--piece-size", type=LengthParam(PIECE_UNITS), metavar="LENGTH",
                     help="The ground scale S (spline: the piece edge): 32px, 500m, 1600ft, "
                          "0.01deg; a bare number is pixels. [default: S = 32 px of ground; "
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
        click.option("--radius", type=LengthParam(("px", "m", "km", "ft", "us-ft")),
                     metavar="LENGTH",
                     help="horizon: search radius, e.g. 100m; a bare number is pixels; "
                          "beyond the raster's diagonal it is the diagonal. "
                          "[default: 3 x piece size]"),
        click.option("--horizon-algorithm", type=click.Choice(["pyramid", "exact"]),
                     help="horizon: pyramid = exact near each pixel, a maximum-height pyramid "
                          "beyond (cost logarithmic in the radius); exact = one sample per "
                          "pixel of radius (the reference). [default: pyramid]"),
        click.option("--z-unit", type=click.Choice(["m", "ft", "us-ft"]),
                     help="Vertical unit of the DEM, overriding the file's. [default: the "
                          "band's unit or the CRS's vertical axis, else m]"),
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
        click.option("--nodata", type=NodataParam(), help="Override the input's nodata value."),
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
        click.option("--engine", type=click.Choice(["threads", "processes"]), default="threads",
                     show_default=True, callback=_retired_engine_note,
                     help="Workers are threads of one process (the kernels release the GIL); "
                          "'processes' is retired and runs threads."),
        click.option("--co", "creation_options", type=CreationOption(), multiple=True,
                     help="GDAL creation option over our defaults (TILED=YES, 512x512 blocks, "
                          "COMPRESS=DEFLATE, ZLEVEL=1, PREDICTOR, BIGTIFF=IF_SAFER, "
                          "NUM_THREADS=--jobs); e.g. ZLEVEL=6 for 8 % smaller, slower "
                          "writing. Repeatable."),
        click.option("--overwrite", is_flag=True, help="Replace an existing OUTPUT."),
        click.option("--quiet", "-q", is_flag=True, help="No report and no progress bar."),
        click.option("--progress-format", type=click.Choice(["bar", "lines"]), default="bar",
                     show_default=True, expose_value=False, callback=_remember_progress_format,
                     help="bar: a progress bar when stderr is a terminal; lines: one "
                          "'PROGRESS <done> <total>' line per window on stderr (for programs, "
                          "e.g. the QGIS plugin; also with --quiet)."),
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


class LightParam(click.ParamType):
    """A light ``AZIMUTH,ALTITUDE[,INTENSITY]`` in degrees (checked when resolved)."""

    name = "AZ,ALT[,I]"

    def convert(self, value, param, ctx):  # noqa: ANN001
        return str(value)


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
                     type=LengthParam(("px", "m", "km", "ft", "us-ft", "deg")),
                     metavar="LENGTH",
                     help="How far to look for blocking terrain: 2km, 500m, 100px; a bare "
                          "number is map units; beyond the raster's diagonal it is the "
                          "diagonal. [default: relief / tan(altitude), at most 1024 px]"),
    ]
    for option in reversed(options):
        function = option(function)
    return function


def _click_error(exc: ObscuranceError) -> click.ClickException:
    """A bad option value is a usage error (exit status 2); anything else fails (1)."""
    if isinstance(exc, ParameterError):
        return click.UsageError(str(exc), click.get_current_context(silent=True))
    return click.ClickException(str(exc))


def _echo(message: str) -> None:
    click.echo(message, err=True)


def _remember_progress_format(ctx: click.Context, param: click.Parameter, value: str) -> None:
    ctx.meta["obscurance.progress_format"] = value


def _progress_lines(done: int, total: int) -> None:
    """``--progress-format lines``: one machine-readable line per window."""
    sys.stderr.write(f"PROGRESS {done} {total}\n")
    sys.stderr.flush()


def _progress_bar(quiet: bool, label: str):
    """The progress callback: ``PROGRESS`` lines with ``--progress-format lines``, else one
    advancing a click progress bar on stderr (None unless stderr is a terminal and not
    ``quiet``)."""
    context = click.get_current_context(silent=True)
    if context is not None and context.meta.get("obscurance.progress_format") == "lines":
        return _progress_lines
    if quiet or not sys.stderr.isatty():
        return None
    state = {"bar": None, "done": 0}

    def advance(done: int, total: int) -> None:
        if state["bar"] is None:
            state["bar"] = click.progressbar(length=total, label=label, file=sys.stderr,
                                             show_eta=True, show_percent=True)
            state["bar"].__enter__()
        state["bar"].update(done - state["done"])
        state["done"] = done
        if done == total:
            state["bar"].__exit__(None, None, None)

    return advance


@click.command(name="run")
@click.argument("input_path", metavar="INPUT", type=str)
@click.argument("output_path", metavar="OUTPUT", type=click.Path(dir_okay=False))
@method_options
@io_options
@publish_options
def run_command(input_path: str, output_path: str, method_opts: MethodOptions,
                write: WriteOptions, quiet: bool) -> None:
    """Compute the obscurance of the DEM INPUT and write it to the GeoTIFF OUTPUT.

    OUTPUT has INPUT's grid, CRS and geotransform; it appears only when complete.
    """
    _run_file(input_path, output_path, method_opts, write, None, quiet, "obscurance")


def _run_file(input_path: str, output_path: str, method_opts: MethodOptions,
              write: WriteOptions, relief: ReliefOptions | None, quiet: bool,
              label: str) -> None:
    """Plan, report, run with a progress bar, write the side outputs, report."""
    _numba_without_the_blas_probe()
    try:
        plan, resolution = plan_file(input_path, output_path, method_opts, write, relief)
        if not quiet:
            product = " relief" if relief is not None else ""
            _echo(f"obscurance {__version__}{product}: {input_path} -> {output_path}")
            _echo(f"  raster: {plan.dem.width} x {plan.dem.height} px, {plan.dem.dtype}")
            for line in resolution.report:
                _echo(f"  {line}")
            _echo(f"  windows of {plan.resolved_block_size()} px, {plan.effective_jobs()} "
                  f"job(s), output {write.dtype}")
        summary, extras = run_planned(plan, write, _progress_bar(quiet, label))
    except ObscuranceError as exc:
        raise _click_error(exc) from None
    if not quiet:
        stats = summary.statistics
        extra = (f"; values {stats['STATISTICS_MINIMUM']}..{stats['STATISTICS_MAXIMUM']}, "
                 f"mean {float(stats['STATISTICS_MEAN']):.4g}") if stats else "; all nodata"
        _echo(f"  wrote {summary.output} in {summary.seconds:.2f} s{extra}")
        for path in extras:
            _echo(f"  wrote {path}")


@click.command(name="relief")
@click.argument("input_path", metavar="INPUT", type=str)
@click.argument("output_path", metavar="OUTPUT", type=click.Path(dir_okay=False))
@method_options
@relief_options
@io_options
@publish_options
def relief_command(input_path: str, output_path: str, method_opts: MethodOptions,
                   relief: ReliefOptions, write: WriteOptions, quiet: bool) -> None:
    """Relief shading of the DEM INPUT: I = ambient * W + diffuse * direct light.

    W is the obscurance of --method (as `obscurance run` computes it); the direct light is
    Lambertian (Horn's gradient in ground units, like gdaldem hillshade) from --light sources,
    optionally with cast --shadows. OUTPUT (byte 1..255, 0 = nodata, or float32 in [0, 1])
    has INPUT's grid and appears only when complete.
    """
    _run_file(input_path, output_path, method_opts, write, relief, quiet, "relief")


@click.command(name="batch")
@click.argument("inputs", metavar="INPUTS...", nargs=-1, required=True)
@click.option("--out-dir", "-o", required=True, type=click.Path(file_okay=False),
              help="Folder for the outputs (created if missing).")
@click.option("--product", type=click.Choice(["obscurance", "relief"]), default="obscurance",
              show_default=True,
              help="obscurance: W, as `obscurance run`; relief: relief shading, as "
                   "`obscurance relief` (with the lighting options).")
@click.option("--suffix",
              help="Output name: NAME + SUFFIX + .tif for an input NAME.ext. "
                   "[default: _obscurance; _relief for --product relief]")
@click.option("--vrt", "vrt_path", type=click.Path(dir_okay=False),
              help="Also write a GDAL VRT of all outputs (one layer in QGIS); replaced if it "
                   "exists.")
@click.option("--scheduler", metavar="ADDRESS",
              help="Compute on this dask.distributed scheduler (e.g. tcp://host:8786) instead "
                   "of local workers (--jobs); its workers must see the same input paths.")
@method_options
@relief_options
@io_options
@batch_publish_options
def batch_command(inputs: tuple[str, ...], out_dir: str, product: str, suffix: str | None,
                  vrt_path: str | None, scheduler: str | None, method_opts: MethodOptions,
                  relief: ReliefOptions, write: WriteOptions, quiet: bool) -> None:
    """Shade many adjacent DEM tiles without seams: one output per tile in --out-dir.

    INPUTS are files, globs, folders (their rasters: .tif .tiff .hgt .vrt .asc .img ...)
    or @LIST files (one path per line). The tiles are read as one virtual mosaic, so each
    output (on its tile's own grid) uses its neighbours' pixels at the edges, and mosaicking
    the outputs equals `obscurance run` on the mosaic. Existing outputs are skipped unless
    --overwrite; a failing tile is reported and the others go on (exit status 1).

    --product relief writes relief shading instead (the lighting options of `obscurance
    relief`), resolved for the whole mosaic: mosaicking the outputs equals `obscurance relief`
    on the mosaic. --cog, --overviews and --qml apply to each output.
    """
    if product != "relief" and relief != ReliefOptions():
        raise click.UsageError("the lighting options (--light, --multidirectional, --ambient, "
                               "--diffuse, --shadows, --shadow-length) need --product relief")
    _numba_without_the_blas_probe()
    options = BatchOptions(out_dir=out_dir, suffix=suffix, vrt=vrt_path, scheduler=scheduler)
    try:
        plan, resolution = plan_batch(list(inputs), method_opts, write, options,
                                      relief if product == "relief" else None)
        m = plan.mosaic.info
        if not quiet:
            what = " relief" if product == "relief" else ""
            _echo(f"obscurance {__version__}{what}: batch of {len(plan.inputs)} input(s) -> "
                  f"{out_dir}")
            _echo(f"  mosaic: {len(plan.mosaic.tiles)} tiles, {m.width} x {m.height} px")
            for line in resolution.report:
                _echo(f"  {line}")
            where = f"dask scheduler {scheduler}" if scheduler else f"{plan.jobs} job(s)"
            _echo(f"  {len(plan.todo)} to compute, windows of {plan.block_size} px, {where}, "
                  f"output {write.dtype}")
        progress = _progress_bar(quiet, product)
        summary = run_batch(plan, progress)
    except ObscuranceError as exc:
        raise _click_error(exc) from None
    failed = summary.failed
    if not quiet:
        for tile in summary.tiles:
            if tile.status != "written":
                _echo(f"  {tile.status}: {tile.input}"
                      + (f" ({tile.message})" if tile.message else ""))
        counts = ", ".join(f"{summary.counts.get(k, 0)} {k}"
                           for k in ("written", "skipped", "failed"))
        _echo(f"  {counts} in {summary.seconds:.2f} s")
        if summary.vrt:
            _echo(f"  wrote {summary.vrt}")
    if failed:
        names = ", ".join(os.path.basename(t.input) for t in failed[:5])
        more = f" and {len(failed) - 5} more" if len(failed) > 5 else ""
        raise click.ClickException(f"{len(failed)} of {len(summary.tiles)} tiles failed: "
                                   f"{names}{more}")


def _settle_garbage_collector() -> None:
    """The command's process: what is imported stays for its life.

    Frozen, the objects of the modules (numba's alone are hundreds of thousands) are no longer
    traversed by each full collection during the run, nor collected one by one at exit, which
    took about 0.17 s after the output was complete.
    """
    gc.freeze()
    atexit.unregister(gc.freeze)  # once, however often main() runs in one process (tests)
    atexit.register(gc.freeze)


def _numba_without_the_blas_probe() -> None:
    """Load numba's numpy support without its probe for scipy's BLAS (this process only).

    When numba first loads a kernel it imports ``numba.np.arraymath``, which imports
    ``scipy.linalg`` (about 0.25 s of CPU, a fifth of a small command's start-up) only to
    learn whether a few helpers (``np.correlate``, ``np.convolve``) may call BLAS. No kernel
    of this package uses BLAS; numba is told there is none, and the probe costs nothing.
    ``np.dot`` or ``np.linalg`` in compiled code would still find scipy (numba looks again
    when compiling them). Without effect if numba's layout differs or scipy is loaded.
    """
    blocked = "scipy.linalg.cython_blas"
    if "numba.np.arraymath" in sys.modules or blocked in sys.modules:
        return
    sys.modules[blocked] = None  # type: ignore[assignment]  # an import of it fails at once
    try:
        importlib.import_module("numba.np.arraymath")
    except ImportError:  # pragma: no cover - another numba
        pass
    finally:
        if blocked in sys.modules and sys.modules[blocked] is None:
            del sys.modules[blocked]


class _Commands(click.Group):
    """The command group; SIGINT and SIGTERM end any command at once (see :meth:`invoke`)."""

    def invoke(self, ctx: click.Context):  # noqa: ANN201 - click's signature
        with terminate_as_interrupt():
            try:
                return super().invoke(ctx)
            except KeyboardInterrupt as exc:  # Interrupted: cleanup has run on the way here
                status = exit_status(exc)
        name = "SIGTERM" if status == 143 else "SIGINT" if status == 130 else "a signal"
        click.echo(f"Interrupted ({name}): no partial output left", err=True)
        for stream in (sys.stdout, sys.stderr):
            try:
                stream.flush()
            except (OSError, ValueError):
                pass
        # Worker threads may still be inside a long compiled kernel; their results are not
        # wanted, and waiting for them would hold the exit back: end the process now.
        os._exit(status)


@click.group(cls=_Commands, context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(__version__, prog_name="obscurance")
def main() -> None:
    """Obscurance relief shading for DEMs (A. V. Smal, "Illumination model for landscapes")."""
    _settle_garbage_collector()
    # GDAL's messages reach Python's logging; unhandled, they would be printed beside our
    # one-line error (e.g. "_tiffWriteProc: No space left on device." for a full disk).
    logging.getLogger("rasterio").addHandler(logging.NullHandler())


main.add_command(run_command)
main.add_command(batch_command)
main.add_command(relief_command)

@click.command(name="calibrate")
@click.argument("dems", metavar="DEM...", nargs=-1, required=True)
@click.option("--samples", type=click.IntRange(min=1), default=4, show_default=True,
              help="Sample windows per DEM.")
@click.option("--window", "window_px", type=click.IntRange(min=32), default=384,
              show_default=True, help="Sample window edge in pixels.")
@click.option("--directions", type=click.IntRange(1, MAX_DIRECTIONS),
              help="Horizon reference: azimuths.")
@click.option("--radius", type=LengthParam(("px", "m", "km", "ft", "us-ft")), metavar="LENGTH",
              help="Horizon reference: search radius.")
@click.option("--decay", type=RateParam(), metavar="RATE",
              help="Horizon reference: k per metre (or per z unit).")
@click.option("--z-unit", type=click.Choice(["m", "ft", "us-ft"]),
              help="Vertical unit of the DEMs, overriding the files'.")
@click.option("--band", type=click.IntRange(min=1), default=1, show_default=True)
@click.option("--leave-out", type=click.Choice(["file", "folder"]), default="file",
              show_default=True,
              help="Out-of-sample scores leave one DEM out at a time, or every DEM of one "
                   "folder (adjacent tiles of one survey).")
@click.option("--json", "as_json", is_flag=True, help="Print the results as JSON.")
def calibrate_command(dems: tuple[str, ...], samples: int, window_px: int,
                      directions: int | None, radius: str | None, decay: str | None,
                      z_unit: str | None, band: int, leave_out: str, as_json: bool) -> None:
    """Score the multiscale and spline heuristics against the horizon integral, out of sample.

    On sample windows of each DEM: the horizon method's W (the reference), and for each DEM
    the multiscale weights and the spline method's piece size, C and k fitted on the *other*
    DEMs and scored on it (leave one out: Pearson r, mean absolute error); then the current
    defaults' scores, and the fits on all DEMs (relative to the ground scale S and the piece).
    """
    from .calibrate import CalibrationOptions, calibrate

    horizon = MethodOptions(method="horizon", directions=directions, radius=radius,
                            decay=decay, z_unit=z_unit)
    options = CalibrationOptions(samples=samples, window=window_px, horizon=horizon, band=band,
                                 leave_out=leave_out)
    try:
        report = calibrate(list(dems), options)
    except ObscuranceError as exc:
        raise _click_error(exc) from None
    if as_json:
        import json

        click.echo(json.dumps({**report.to_dict(), "summary": report.summary()}, indent=2))
        return
    methods = ("multiscale", "spline")
    _echo("r against the horizon integral; out of sample: fitted on the other DEMs"
          + (" (folders)" if leave_out == "folder" else ""))
    _echo(f"{'DEM':40s} {'S (m)':>8s} " + " ".join(f"{m + ' out':>15s} {m + ' dflt':>16s}"
                                                 for m in methods))
    for i, path in enumerate(report.dems):
        cells = " ".join(f"{report.out_of_sample[m][i].pearson_r:15.3f} "
                         f"{report.defaults[m][i].pearson_r:16.3f}" for m in methods)
        _echo(f"{os.path.basename(path)[:40]:40s} {report.scale_m[i]:8.4g} {cells}")
    summary = report.summary()
    for kind in ("out_of_sample", "defaults"):
        _echo(f"{kind.replace('_', ' ')}: " + "; ".join(
            f"{m} median r {summary[f'{kind}:{m}']['median_r']:.3f}, "
            f"min {summary[f'{kind}:{m}']['min_r']:.3f}" for m in methods))
    fit = report.spline_fit
    _echo(f"spline fitted on all: piece {fit['piece_per_scale']:g} S, C = "
          f"{fit['offset_per_piece']:.4g} x piece, k = {fit['decay_times_piece']:.4g} / piece")
    _echo("multiscale weights fitted on all (per level: depth, depth sine², tilt below, "
          "tilt above): " + "; ".join(", ".join(f"{w:.4g}" for w in level)
                                      for level in report.multiscale_weights))


main.add_command(calibrate_command)

#: ``rio obscurance``: the same command as ``obscurance run``, as a rasterio CLI plugin.
rio_obscurance = click.Command(
    name="obscurance", callback=run_command.callback, params=run_command.params,
    help=run_command.help, short_help="Obscurance relief shading of a DEM.")

from .cli_qgis import qgis_plugin_command  # noqa: E402 - the command lives in its own module

main.add_command(qgis_plugin_command)
