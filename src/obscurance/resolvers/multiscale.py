"""``--method multiscale`` (the default), resolved and registered.

Pieces ``DEFAULT_BASE_PER_SCALE`` × S × 1, 2 (S, 2S), near-field steps
``DEFAULT_NEAR_PER_SCALE`` × S (S/16, S/8, S/4) and its fitted weights
(:mod:`obscurance.methods.multiscale`).
"""

from __future__ import annotations

from ..methods.multiscale import (DEFAULT_BASE_PER_SCALE, DEFAULT_LEVELS, MultiscaleMethod,
                                  MultiscaleParams, left_out_terms, near_steps)
from ..units import METRES_PER_UNIT
from .common import fmt
from .registry import MethodEntry, MethodOptions, MethodScale, register


def resolve_multiscale(options: MethodOptions, scale: MethodScale
                       ) -> tuple[MultiscaleMethod, list[str]]:
    """The multiscale method; ``scale``'s piece is the ground scale S (the default piece)."""
    cell, nx, ny = scale.cell, scale.piece_x, scale.piece_y
    z_m = METRES_PER_UNIT[scale.z_unit]
    base_x = max(2, round(nx * DEFAULT_BASE_PER_SCALE))
    base_y = max(2, round(ny * DEFAULT_BASE_PER_SCALE))
    near_x, near_y = near_steps(nx, ny)
    params = MultiscaleParams(base_x=base_x, base_y=base_y, levels=DEFAULT_LEVELS,
                              pixel_x=cell.dx_m / z_m, pixel_y=cell.dy_m / z_m,
                              near_x=near_x, near_y=near_y)
    pieces = params.pieces()
    lines = [f"method: multiscale; pieces {', '.join(f'{p.piece_x}x{p.piece_y}' for p in pieces)}"
             f" px ({fmt(pieces[0].piece_x * cell.dx_m)} .. "
             f"{fmt(pieces[-1].piece_x * cell.dx_m)} m)",
             f"near field at {', '.join(str(x) for x in near_x)} px; "
             f"{params.terms() - len(left_out_terms(params))} fitted weights "
             "(the hemisphere each distance newly hides, 8 directions)"]
    return MultiscaleMethod(params=params), lines


MULTISCALE = register(MethodEntry(
    name=MultiscaleMethod.name,
    summary="the share of the hemisphere hidden by the terrain near P and by the paper's "
            "spline surfaces (pieces S, 2S) further out, calibrated to the integral",
    adapter=MultiscaleMethod, resolve=resolve_multiscale,
    kernels=("obscurance.methods._spline_kernels", "obscurance.methods._tapered_kernels",
             "obscurance.methods._patch_kernels", "obscurance.methods._exp_kernels",
             "obscurance.methods._phi_kernels",
             "obscurance.methods._multiscale_kernels")))
