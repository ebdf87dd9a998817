"""``obscurance calibrate``: the heuristics scored against the horizon integral."""

from __future__ import annotations

import os

import click

from .options import click_error, echo
from .types import MAX_DIRECTIONS, LengthParam, RateParam
from ..errors import ObscuranceError
from ..params import MethodOptions
from ..resolvers.horizon import HORIZON
from ..units import HORIZONTAL_UNITS


@click.command(name="calibrate")
@click.argument("dems", metavar="DEM...", nargs=-1, required=True)
@click.option("--samples", type=click.IntRange(min=1), default=4, show_default=True,
              help="Sample windows per DEM.")
@click.option("--window", "window_px", type=click.IntRange(min=32), default=384,
              show_default=True, help="Sample window edge in pixels.")
@click.option("--directions", type=click.IntRange(1, MAX_DIRECTIONS),
              help="Horizon reference: azimuths.")
@click.option("--radius", type=LengthParam(HORIZONTAL_UNITS), metavar="LENGTH",
              help="Horizon reference: search radius; a bare number is pixels.")
@click.option("--decay", type=RateParam(), metavar="RATE",
              help="Horizon reference: k per metre (or per z unit).")
@click.option("--horizon-algorithm", type=click.Choice(["exact", "pyramid"]), default="exact",
              show_default=True,
              help="Horizon reference: the exact march (one sample per pixel) or the pyramid.")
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
                      horizon_algorithm: str, z_unit: str | None, band: int, leave_out: str, as_json: bool) -> None:
    """Score the multiscale and spline heuristics against the horizon integral, out of sample.

    On sample windows of each DEM: the horizon method's W (the reference), and for each DEM
    the multiscale weights and the spline method's piece size, C and k fitted on the *other*
    DEMs and scored on it (leave one out: Pearson r, mean absolute error); then the current
    defaults' scores, and the fits on all DEMs (relative to the ground scale S and the piece).
    """
    import importlib.util

    if importlib.util.find_spec("scipy") is None:  # the fits' least squares
        raise click.ClickException("obscurance calibrate needs scipy: "
                                   "pip install 'obscurance[calibrate]'")
    from ..calibrate import HEURISTICS, CalibrationOptions, calibrate

    horizon = MethodOptions(method=HORIZON.name, directions=directions, radius=radius,
                            decay=decay, z_unit=z_unit,
                            horizon_algorithm=horizon_algorithm)
    options = CalibrationOptions(samples=samples, window=window_px, horizon=horizon, band=band,
                                 leave_out=leave_out)
    try:
        report = calibrate(list(dems), options)
    except ObscuranceError as exc:
        raise click_error(exc) from None
    if as_json:
        import json

        click.echo(json.dumps({**report.to_dict(), "summary": report.summary()}, indent=2))
        return
    methods = HEURISTICS
    echo("r against the horizon integral; out of sample: fitted on the other DEMs"
          + (" (folders)" if leave_out == "folder" else ""))
    echo(f"{'DEM':40s} {'S (m)':>8s} " + " ".join(f"{m + ' out':>15s} {m + ' dflt':>16s}"
                                                 for m in methods))
    for i, path in enumerate(report.dems):
        cells = " ".join(f"{report.out_of_sample[m][i].pearson_r:15.3f} "
                         f"{report.defaults[m][i].pearson_r:16.3f}" for m in methods)
        echo(f"{os.path.basename(path)[:40]:40s} {report.scale_m[i]:8.4g} {cells}")
    summary = report.summary()
    for kind in ("out_of_sample", "defaults"):
        echo(f"{kind.replace('_', ' ')}: " + "; ".join(
            f"{m} median r {summary[f'{kind}:{m}']['median_r']:.3f}, "
            f"min {summary[f'{kind}:{m}']['min_r']:.3f}" for m in methods))
    fit = report.spline_fit
    echo(f"spline fitted on all: piece {fit['piece_per_scale']:g} S, C = "
          f"{fit['offset_per_piece']:.4g} x piece, k = {fit['decay_times_piece']:.4g} / piece")
    echo("multiscale weights fitted on all (near steps, then levels, nearest first): "
         + ", ".join(f"{w:.4g}" for w in report.multiscale_weights))
