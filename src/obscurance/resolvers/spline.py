"""``--method spline``: the paper's O(N) heuristic, resolved and registered.

Its defaults come from its own calibration against the horizon integral (the best pooled fit,
scored leave-one-DEM-out): pieces of ``SPLINE_PIECE_PER_SCALE`` × S, C =
``SPLINE_OFFSET_PER_PIECE`` × piece, k = ``SPLINE_DECAY_PIECES`` / piece (on the ground).
"""

from __future__ import annotations

from ..methods.spline import SplineMethod, SplineParams
from ..units import METRES_PER_UNIT, length_to_unit, parse_length
from .common import VERTICAL_UNITS, fmt, metres_and_unit, parse_decay
from .registry import MethodEntry, MethodOptions, MethodScale, register

SPLINE_PIECE_PER_SCALE = 0.5
SPLINE_OFFSET_PER_PIECE = -0.00503
SPLINE_DECAY_PIECES = 0.887


def resolve_spline(options: MethodOptions, scale: MethodScale) -> tuple[SplineMethod, list[str]]:
    """The paper's method: pieces of ``scale``'s size, C and k in the DEM's vertical unit."""
    cell, z_unit, nx, ny, piece_m = (scale.cell, scale.z_unit, scale.piece_x, scale.piece_y,
                                     scale.piece_m)
    z_m = METRES_PER_UNIT[z_unit]
    if options.offset is None:
        offset = SPLINE_OFFSET_PER_PIECE * piece_m / z_m
    else:
        q = parse_length(options.offset, VERTICAL_UNITS)
        offset = q.value if q.unit is None else length_to_unit(q, z_unit)
    decay = SPLINE_DECAY_PIECES / piece_m * z_m if options.decay is None else parse_decay(
        options.decay, z_unit)
    params = SplineParams(piece_x=nx, piece_y=ny, offset=offset, decay=decay)
    lines = [
        f"method: spline; piece {nx} x {ny} px = {fmt(nx * cell.dx_m)} m x "
        f"{fmt(ny * cell.dy_m)} m",
        metres_and_unit("offset C", offset * z_m, offset, z_unit),
        metres_and_unit("decay k", decay / z_m, decay, z_unit, per=True),
    ]
    return SplineMethod(params=params), lines


SPLINE = register(MethodEntry(
    name=SplineMethod.name, summary="the paper's O(N) heuristic, one piece size",
    adapter=SplineMethod, resolve=resolve_spline, piece_per_scale=SPLINE_PIECE_PER_SCALE,
    options=("--offset", "--decay"), kernels=("obscurance.methods._spline_kernels",)))
