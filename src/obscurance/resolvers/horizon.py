"""``--method horizon``: the obscurance integral itself, resolved and registered.

Radius ``DEFAULT_RADIUS_PIECES`` × S (clamped to one pixel past the raster's diagonal),
k = ``DEFAULT_HORIZON_DECAY_PIECES`` / S per metre of 3-D distance, ``DEFAULT_DIRECTIONS``
directions. The sky light's horizon (:mod:`obscurance.params_sky`) is resolved by this too.
"""

from __future__ import annotations

import numpy as np

from ..errors import ParameterError
from ..methods.horizon import HorizonMethod, HorizonParams, horizon_halo_px
from ..units import METRES_PER_UNIT, ground_length, ground_rows
from .common import fmt, metres_and_unit, parse_decay, raster_reach_m
from .registry import MethodEntry, MethodOptions, MethodScale, register

DEFAULT_RADIUS_PIECES = 3.0
DEFAULT_HORIZON_DECAY_PIECES = 1.0
DEFAULT_DIRECTIONS = 16
#: ``--horizon-algorithm``'s choices; the first is the default.
HORIZON_ALGORITHMS = ("pyramid", "exact")


def resolve_horizon(options: MethodOptions, scale: MethodScale
                    ) -> tuple[HorizonMethod, list[str]]:
    """The horizon method; ``scale``'s piece is the ground scale S (the default piece size)."""
    info, cell, z_unit, scale_m = scale.info, scale.cell, scale.z_unit, scale.piece_m
    z_m = METRES_PER_UNIT[z_unit]
    directions = DEFAULT_DIRECTIONS if options.directions is None else int(options.directions)
    if directions < 1:
        raise ParameterError(f"--directions {directions}: must be at least 1")
    if options.radius is None:
        radius_m = DEFAULT_RADIUS_PIECES * scale_m
    else:
        radius_m = ground_length(options.radius, "--radius", cell).metres
    reach_m = raster_reach_m(info, cell)
    clamped = radius_m > reach_m
    radius_m = min(radius_m, reach_m)
    if options.decay is None:
        decay_m = DEFAULT_HORIZON_DECAY_PIECES / scale_m
    else:
        decay_m = parse_decay(options.decay, z_unit) / z_m
    algorithm = options.horizon_algorithm or HORIZON_ALGORITHMS[0]
    if algorithm not in HORIZON_ALGORITHMS:
        raise ParameterError(f"--horizon-algorithm {algorithm}: use pyramid or exact")
    rows = ground_rows(info.crs_wkt, info.transform, cell)
    dx_min = float(np.min(rows.dx_at(np.array([0, max(info.height - 1, 0)]))))
    # No window reads beyond the raster: a halo wider than it is the raster (the report and
    # the memory planning say what is read)
    hx, hy = horizon_halo_px(radius_m, dx_min, cell.dy_m, algorithm)
    halo = (min(hx, max(info.width, 1)), min(hy, max(info.height, 1)))
    params = HorizonParams(directions=directions, radius_m=radius_m, decay_per_m=decay_m,
                           z_to_m=z_m, algorithm=algorithm)
    lines = [f"method: horizon ({algorithm}); {directions} directions, radius "
             f"{fmt(radius_m)} m (halo {halo[0]} x {halo[1]} px)"
             + (" (clamped: one pixel past the raster's diagonal)" if clamped else ""),
             metres_and_unit("decay k", decay_m, decay_m * z_m, z_unit, per=True)]
    return HorizonMethod(params=params, rows=rows, halo_px=halo), lines


HORIZON = register(MethodEntry(
    name=HorizonMethod.name,
    summary="the obscurance integral itself, by horizon marching",
    adapter=HorizonMethod, resolve=resolve_horizon,
    options=("--decay", "--directions", "--radius", "--horizon-algorithm"),
    kernels=("obscurance.methods._horizon_kernels",)))
