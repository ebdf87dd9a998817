"""``obscurance sky``: the sky light S of a DEM, one GeoTIFF out."""

from __future__ import annotations

import click

from ..api import WriteOptions
from .options import io_options, publish_options
from .run import run_file
from .types import MAX_DIRECTIONS, LengthParam
from ..params import MethodOptions
from ..params_sky import DEFAULT_MODEL, SkyOptions
from ..resolvers.horizon import HORIZON
from ..methods.sky import MODELS


def horizon_options(function):
    """The horizon's options, as ``--method horizon``'s: they reach the command as one
    ``method_opts`` (:class:`~obscurance.params.MethodOptions`)."""
    options = [
        click.option("--directions", type=click.IntRange(1, MAX_DIRECTIONS), metavar="N",
                     help="Azimuths of the horizon, as --method horizon. [default: 16]"),
        click.option("--radius", type=LengthParam(("px", "m", "km", "ft", "us-ft")),
                     metavar="LENGTH",
                     help="How far the horizon is searched, as --method horizon: e.g. 100m; a "
                          "bare number is pixels; beyond the raster's diagonal it is the "
                          "diagonal. [default: 3 x 32 px of ground]"),
        click.option("--horizon-algorithm", type=click.Choice(["pyramid", "exact"]),
                     help="pyramid: exact near each pixel, a maximum-height pyramid beyond "
                          "(cost logarithmic in the radius); exact: one sample per pixel of "
                          "radius (the reference). [default: pyramid]"),
        click.option("--z-unit", type=click.Choice(["m", "ft", "us-ft"]),
                     help="Vertical unit of the DEM, overriding the file's. [default: the "
                          "band's unit or the CRS's vertical axis, else m]"),
    ]
    for option in reversed(options):
        function = option(function)
    return function


@click.command(name="sky")
@click.argument("input_path", metavar="INPUT", type=str)
@click.argument("output_path", metavar="OUTPUT", type=click.Path(dir_okay=False))
@click.option("--model", type=click.Choice(list(MODELS)), default=DEFAULT_MODEL,
              show_default=True,
              help="The sky: uniform (L = 1), overcast (CIE standard overcast, L ~ 1 + 2 sin "
                   "e) or clear (CIE clear sky around --sun).")
@click.option("--sun", metavar="AZ,ALT",
              help="The clear sky's sun: azimuth clockwise from north and altitude, degrees "
                   "(as --light). [default: 315,45]")
@horizon_options
@io_options
@publish_options
def sky_command(input_path: str, output_path: str, model: str, sun: str | None,
                directions: int | None, radius: str | None, horizon_algorithm: str | None,
                z_unit: str | None, write: WriteOptions, quiet: bool) -> None:
    """Sky light S of the DEM INPUT: the sky each pixel sees above its horizon and its
    tangent plane, weighted by the sky's radiance and the cosine to the normal, relative to
    a flat open plain under the same sky (flat open ground is 1; a sun-facing slope under a
    clear sky can exceed 1).

    OUTPUT (byte: the sky tone, logarithmic in -ln S on both sides of S = 1 at DN 128,
    recorded in the band's metadata, 0 = nodata; or float32: S) has INPUT's grid and
    appears only when complete.
    """
    method = MethodOptions(method=HORIZON.name, directions=directions, radius=radius,
                           horizon_algorithm=horizon_algorithm, z_unit=z_unit)
    run_file(input_path, output_path, method, write, None, quiet, "sky",
             SkyOptions(model=model, sun=sun))
