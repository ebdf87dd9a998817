"""Resolving ``obscurance sky``'s options (and ``relief --sky``'s horizon) for a raster.

The horizon is resolved exactly as ``--method horizon`` resolves it (:func:`~.params.resolve`
with the horizon method): ``--directions``, ``--radius`` (pixels or a length, default
3 x the ground scale S, clamped to one pixel past the raster's diagonal),
``--horizon-algorithm`` and the vertical unit mean the same, with the same defaults; the halo
is that of the sky's rays (:func:`.methods.sky.sky_halo_px`).
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from .errors import ParameterError
from .io.reading import DemInfo
from .methods.horizon import HorizonMethod
from .methods.sky import MODELS, SkyMethod, SkyParams, sky_halo_px
from .methods.relief import ReliefMethod
from .params import MethodOptions, ReliefOptions, Resolution, parse_light, resolve
from .resolvers.horizon import HORIZON

#: The sky of ``obscurance sky`` when ``--model`` is not given.
DEFAULT_MODEL = "overcast"
#: The clear sky's sun when ``--sun`` is not given (as ``--light``'s default light).
DEFAULT_SUN = (315.0, 45.0)


@dataclass(frozen=True)
class SkyOptions:
    """``obscurance sky``'s own options as the user wrote them.

    Attributes
    ----------
    model : str
        ``uniform``, ``overcast`` or ``clear``.
    sun : str, optional
        ``AZIMUTH,ALTITUDE`` in degrees (as ``--light``), for the clear sky.
    """

    model: str = DEFAULT_MODEL
    sun: str | None = None


def parse_sun(text: str | None) -> tuple[float, float]:
    """``AZIMUTH,ALTITUDE`` (degrees, as ``--light``) as a pair; the default sun for None."""
    if text is None:
        return DEFAULT_SUN
    if len(str(text).split(",")) != 2:
        raise ParameterError(f"--sun {text}: use AZIMUTH,ALTITUDE in degrees, e.g. 315,45")
    try:
        light = parse_light(text)
    except ParameterError as exc:
        raise ParameterError(str(exc).replace("--light", "--sun", 1)) from None
    return light.azimuth, light.altitude


def resolve_horizon(method: MethodOptions, info: DemInfo) -> tuple[HorizonMethod, Resolution]:
    """The horizon's directions, radius, algorithm and halo, as ``--method horizon``'s: the
    method and its resolution (for the report).

    Raises
    ------
    ParameterError
        For options the horizon does not take (``--offset``, ``--decay``, ``--method``
        other than the default or horizon, ``--piece-size`` is taken as the ground scale).
    """
    if method.offset is not None or method.decay is not None:
        raise ParameterError("--offset and --decay are the obscurance's; the sky light has "
                             "neither")
    resolution = resolve(replace(method, method=HORIZON.name), info)
    if not isinstance(resolution.method, HorizonMethod):  # pragma: no cover - resolve's
        raise ParameterError("the sky's horizon could not be resolved")
    return resolution.method, resolution


def resolve_sky(options: SkyOptions, method: MethodOptions, info: DemInfo) -> Resolution:
    """The :class:`~obscurance.methods.sky.SkyMethod` for the raster ``info`` describes.

    Raises
    ------
    ParameterError
    """
    if options.model not in MODELS:
        raise ParameterError(f"--model {options.model}: use one of {', '.join(MODELS)}")
    sun = parse_sun(options.sun)
    if options.sun is not None and options.model != "clear":
        raise ParameterError("--sun is the clear sky's (--model clear)")
    horizon_method, horizon = resolve_horizon(method, info)
    hp = horizon_method.params
    params = SkyParams(model=options.model, directions=hp.directions, radius_m=hp.radius_m,
                       z_to_m=hp.z_to_m, sun=sun, algorithm=hp.algorithm)
    # the sky's rays' context (sky_halo_px: the horizon method's sampler at the sky's
    # schedule), clamped to the raster as the horizon method's is
    rows = horizon_method.rows
    dx_min = float(np.min(rows.dx_at(np.array([0, max(info.height - 1, 0)]))))
    hx, hy = sky_halo_px(hp.radius_m, dx_min, rows.dy_m, hp.algorithm)
    halo = (min(hx, max(info.width, 1)), min(hy, max(info.height, 1)))
    sky = SkyMethod(params=params, rows=rows, halo_px=halo)
    was = horizon_method.halo_px
    first = horizon.details[0].replace("method: horizon", "horizon").replace(
        f"(halo {was[0]} x {was[1]} px)", f"(halo {halo[0]} x {halo[1]} px)")
    model = options.model + (f" (sun {sun[0]:g},{sun[1]:g})" if options.model == "clear"
                             else "")
    details = (f"sky: {model}; S = sky seen above the horizon and the tangent plane, "
               "relative to a flat open plain", first)
    return replace(horizon, method=sky, details=details)


def resolve_relief_sky(resolution: Resolution, options: ReliefOptions, method: MethodOptions,
                       info: DemInfo) -> Resolution:
    """``relief --sky MODEL``: the relief's ambient term lit by the sky (see
    :mod:`obscurance.methods.sky_relief`), its horizon as ``--method horizon``'s (its
    ``--directions``, ``--radius``); the clear sky's sun is the first light. Without
    ``--sky``, ``resolution`` unchanged.

    Raises
    ------
    ParameterError
    """
    relief = resolution.method
    if options.sky is None or not isinstance(relief, ReliefMethod):
        return resolution
    if options.sky not in MODELS:
        raise ParameterError(f"--sky {options.sky}: use one of {', '.join(MODELS)}")
    if relief.params.multidirectional:
        raise ParameterError("--sky takes its clear sky's sun from --light; it does not go "
                             "with --multidirectional")
    horizon_method = replace(method, method=HORIZON.name, decay=None, offset=None,
                             piece_size=method.piece_size)
    horizon_resolved, horizon = resolve_horizon(horizon_method, info)
    hp = horizon_resolved.params
    params = replace(relief.params, sky=options.sky, sky_directions=hp.directions,
                     sky_radius_m=hp.radius_m, sky_algorithm=hp.algorithm)
    method_out = replace(relief, params=params)
    light = params.effective_lights()[0]
    sun = f" (sun: the first light, {light.azimuth:g},{light.altitude:g})" \
        if options.sky == "clear" else ""
    hx, hy = method_out.halo()
    details = tuple(resolution.details) + (
        f"sky: ambient term lit by the {options.sky} sky{sun}: I = ambient * W * "
        "S / S_uniform + diffuse * direct light",
        horizon.details[0].replace("method: horizon", "sky horizon")
        .split(" (halo")[0] + f" (halo {hx} x {hy} px)")
    return replace(resolution, method=method_out, details=details)
