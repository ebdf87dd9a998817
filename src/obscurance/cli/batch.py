"""``obscurance batch``: many adjacent tiles in, one output per tile, without seams."""

from __future__ import annotations

import os

import click

from .. import __version__
from ..api import WriteOptions
from ..batch import BatchOptions, plan_batch, run_batch
from .options import (batch_publish_options, click_error, compile_kernels_first, echo,
                      io_options, mark_kernels_ready, method_options, progress_callback,
                      relief_options)
from ..errors import ObscuranceError
from ..methods.sky import MODELS
from ..params import MethodOptions, ReliefOptions
from ..params_sky import DEFAULT_MODEL, SkyOptions
from ..resolvers import DEFAULT_METHOD


@click.command(name="batch")
@click.argument("inputs", metavar="INPUTS...", nargs=-1, required=True)
@click.option("--out-dir", "-o", required=True, type=click.Path(file_okay=False),
              help="Folder for the outputs (created if missing).")
@click.option("--product", type=click.Choice(["obscurance", "relief", "sky"]),
              default="obscurance", show_default=True,
              help="obscurance: W, as `obscurance run`; relief: relief shading, as "
                   "`obscurance relief` (with the lighting options); sky: the sky light S, "
                   "as `obscurance sky` (--model, --sun, --directions, --radius).")
@click.option("--model", type=click.Choice(list(MODELS)),
              help=f"--product sky: the sky model. [default: {DEFAULT_MODEL}]")
@click.option("--sun", metavar="AZ,ALT",
              help="--product sky, --model clear: the sun (degrees). [default: 315,45]")
@click.option("--suffix",
              help="Output name: NAME + SUFFIX + .tif for an input NAME.ext. "
                   "[default: _obscurance; _relief, _sky for --product relief, sky]")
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
def batch_command(inputs: tuple[str, ...], out_dir: str, product: str, model: str | None,
                  sun: str | None, suffix: str | None,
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
    on the mosaic. --product sky writes the sky light S (`obscurance sky`), likewise.
    --cog, --overviews and --qml apply to each output.
    """
    if product != "relief" and relief != ReliefOptions():
        raise click.UsageError("the lighting options (--light, --multidirectional, --ambient, "
                               "--diffuse, --shadows, --shadow-length, --sun-size, --sky) need "
                               "--product relief")
    if product != "sky" and (model is not None or sun is not None):
        raise click.UsageError("--model and --sun need --product sky")
    sky = SkyOptions(model=model or DEFAULT_MODEL, sun=sun) if product == "sky" else None
    if sky is not None and method_opts.method != DEFAULT_METHOD:
        raise click.UsageError("--product sky takes the horizon's options (--directions, "
                               "--radius, --horizon-algorithm), not --method")
    options = BatchOptions(out_dir=out_dir, suffix=suffix, vrt=vrt_path, scheduler=scheduler)
    try:
        plan, resolution = plan_batch(list(inputs), method_opts, write, options,
                                      relief if product == "relief" else None, sky)
        m = plan.mosaic.info
        if plan.todo and not scheduler:  # before any report line
            compile_kernels_first(method_opts, relief if product == "relief" else None,
                                  write.dtype)
        if not quiet:
            what = f" {product}" if product != "obscurance" else ""
            echo(f"obscurance {__version__}{what}: batch of {len(plan.inputs)} input(s) -> "
                  f"{out_dir}")
            echo(f"  mosaic: {len(plan.mosaic.tiles)} tiles, {m.width} x {m.height} px")
            if plan.our_outputs:
                names = ", ".join(os.path.basename(p) for p in plan.our_outputs[:3])
                more = f" and {len(plan.our_outputs) - 3} more" if len(plan.our_outputs) > 3 else ""
                echo(f"  skipped {len(plan.our_outputs)} obscurance output(s) among the inputs "
                     f"(their metadata says so; not DEMs): {names}{more}")
            for line in resolution.report:
                echo(f"  {line}")
            where = f"dask scheduler {scheduler}" if scheduler else f"{plan.jobs} job(s)"
            echo(f"  {len(plan.todo)} to compute, windows of {plan.block_size} px, {where}, "
                  f"output {write.dtype}")
        progress = progress_callback(quiet, product)
        summary = run_batch(plan, progress)
        if plan.todo and not scheduler:
            mark_kernels_ready(method_opts, relief if product == "relief" else None,
                               write.dtype)
    except ObscuranceError as exc:
        raise click_error(exc) from None
    failed = summary.failed
    for tile in summary.tiles:  # also with --quiet
        if tile.status == "written" and tile.all_nodata:
            echo(f"Warning: {tile.input}: every pixel is nodata: {tile.output} holds nodata "
                 "only")
    if not quiet:
        for tile in summary.tiles:
            if tile.status != "written":
                echo(f"  {tile.status}: {tile.input}"
                      + (f" ({tile.message})" if tile.message else ""))
        counts = ", ".join(f"{summary.counts.get(k, 0)} {k}"
                           for k in ("written", "skipped", "failed"))
        echo(f"  {counts} in {summary.seconds:.2f} s")
        if summary.vrt:
            echo(f"  wrote {summary.vrt}")
    if failed:
        names = ", ".join(os.path.basename(t.input) for t in failed[:5])
        more = f" and {len(failed) - 5} more" if len(failed) > 5 else ""
        raise click.ClickException(f"{len(failed)} of {len(summary.tiles)} tiles failed: "
                                   f"{names}{more}")
