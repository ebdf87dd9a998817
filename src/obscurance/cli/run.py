"""``obscurance run`` and ``obscurance relief``: one DEM in, one GeoTIFF out."""

from __future__ import annotations

import click

from .. import __version__
from ..api import WriteOptions, plan_file, run_planned
from .options import (click_error, compile_kernels_first, echo, io_options,
                      mark_kernels_ready, method_options, nodata_note, progress_callback,
                      publish_options, relief_options)
from ..errors import ObscuranceError
from ..params import MethodOptions, ReliefOptions
from ..params_sky import SkyOptions


#: Above this share of pixels clipped to white, relief shading warns (its weights saturate).
MAX_CLIPPED_SHARE = 0.05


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
    run_file(input_path, output_path, method_opts, write, None, quiet, "obscurance")


def run_file(input_path: str, output_path: str, method_opts: MethodOptions,
             write: WriteOptions, relief: ReliefOptions | None, quiet: bool,
             label: str, sky: SkyOptions | None = None) -> None:
    """Plan, report, run with a progress bar, write the side outputs, report."""
    try:
        plan, resolution = plan_file(input_path, output_path, method_opts, write, relief, sky)
        compile_kernels_first(method_opts, relief, write.dtype)  # before any report line
        if not quiet:
            product = " relief" if relief is not None else " sky" if sky is not None else ""
            echo(f"obscurance {__version__}{product}: {input_path} -> {output_path}")
            echo(f"  raster: {plan.dem.width} x {plan.dem.height} px, {plan.dem.dtype}"
                 f"{nodata_note(plan.dem)}")
            if write.crs:
                echo(f"  CRS: {write.crs} (--crs; the input is not changed)")
            for line in resolution.report:
                echo(f"  {line}")
            echo(f"  windows of {plan.block_size} px, {plan.jobs} job(s), output {write.dtype}")
        summary, extras = run_planned(plan, write, progress_callback(quiet, label))
        mark_kernels_ready(method_opts, relief, write.dtype)
    except ObscuranceError as exc:
        raise click_error(exc) from None
    clipped = summary.band_statistics.clipped_share() if summary.band_statistics else 0.0
    if relief is not None and clipped > MAX_CLIPPED_SHARE:  # also with --quiet
        echo(f"Warning: {100 * clipped:.3g} % of the pixels are clipped to white (I >= 1): "
             "ambient * W + diffuse * direct light exceeds 1 (lower --ambient or --diffuse)")
    if not summary.statistics:  # also with --quiet: an all-nodata output is rarely wanted
        echo(f"Warning: {input_path}: every pixel is nodata{nodata_note(plan.dem)}: "
             f"{summary.output} holds nodata only")
    if not quiet:
        stats = summary.statistics
        extra = (f"; values {stats['STATISTICS_MINIMUM']}..{stats['STATISTICS_MAXIMUM']}, "
                 f"mean {float(stats['STATISTICS_MEAN']):.4g}") if stats else "; all nodata"
        echo(f"  wrote {summary.output} in {summary.seconds:.2f} s{extra}")
        for path in extras:
            echo(f"  wrote {path}")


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
    run_file(input_path, output_path, method_opts, write, relief, quiet, "relief")
