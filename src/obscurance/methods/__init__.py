"""Obscurance methods: pure array algorithms plus a small adapter each for the tiler.

A *method* (see :class:`Method`) states the context it needs around a window (``halo``), the
period read windows must be aligned to (``lattice``), how many bytes of working memory a read
pixel costs, and computes W for a window of the DEM. The pipeline asks; it never guesses.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np
from rasterio.windows import Window

from ..units import GroundRows
from .multiscale import (MultiscaleParams, multiscale_halo, multiscale_lattice,
                         multiscale_obscurance)
from .spline import SplineParams, spline_halo, spline_lattice, spline_obscurance

__all__ = ["HorizonMethod", "HorizonParams", "Method", "MultiscaleMethod", "MultiscaleParams",
           "SplineMethod", "SplineParams", "multiscale_obscurance", "spline_obscurance"]


class Method(Protocol):
    """What the tiler needs of an obscurance method."""

    name: str
    #: What the values are: ``obscurance`` (W) or ``relief`` (I); chooses the byte encoding.
    product: str
    #: Peak working memory per read pixel, for choosing window sizes.
    bytes_per_pixel: float

    def halo(self) -> tuple[int, int]:
        """Context (x, y) in pixels needed on each side of a window."""

    def lattice(self) -> tuple[int, int]:
        """Period (x, y) in global pixel indices to which read windows are aligned."""

    def compute(self, dem: np.ndarray, valid: np.ndarray, window: Window,
                lattice_origin: tuple[int, int],
                crop: tuple[slice, slice] | None = None) -> np.ndarray:
        """W (float32, NaN where invalid) for ``dem[crop]``, ``dem`` read at ``window``.

        ``window`` is in raster pixels; ``lattice_origin`` is the global (row, column) index
        of ``dem[0, 0]`` (:func:`obscurance.tiling.global_origin` plus the window offset);
        ``crop`` selects the part of ``dem`` whose W is wanted (default: all of it).
        """

    def metadata(self) -> dict[str, str]:
        """Method and resolved parameters, for the output's metadata."""


@dataclass(frozen=True)
class SplineMethod:
    """The paper's spline heuristic, for the tiler."""

    params: SplineParams
    name: str = "spline"
    product: str = "obscurance"
    bytes_per_pixel: float = 24.0

    def halo(self) -> tuple[int, int]:
        return spline_halo(self.params)

    def lattice(self) -> tuple[int, int]:
        return spline_lattice(self.params)

    def compute(self, dem: np.ndarray, valid: np.ndarray, window: Window,
                lattice_origin: tuple[int, int],
                crop: tuple[slice, slice] | None = None) -> np.ndarray:
        return spline_obscurance(dem, self.params, valid=valid, lattice_origin=lattice_origin,
                                 crop=crop)

    def metadata(self) -> dict[str, str]:
        p = self.params
        return {"OBSCURANCE_METHOD": "spline",
                "OBSCURANCE_PIECE_PX": f"{p.piece_x}x{p.piece_y}",
                "OBSCURANCE_OFFSET_Z": f"{p.offset:.10g}",
                "OBSCURANCE_DECAY_PER_Z": f"{p.decay:.10g}"}


@dataclass(frozen=True)
class MultiscaleMethod:
    """Several spline surfaces, depth and tilt terms combined (:mod:`.multiscale`)."""

    params: MultiscaleParams
    name: str = "multiscale"
    product: str = "obscurance"
    #: dem (float32) and mask 5 B, the second level's moment sums (9 float64 per 8 x 8 px;
    #: the smallest pieces' are summed a row at a time), every level's pivots and coverage,
    #: the output (4 B per kept pixel): at most 20 B per read pixel with 4 px pieces
    #: (19.5 B measured on a 1408² window while the smallest pieces' sums were all held).
    bytes_per_pixel: float = 20.0

    def halo(self) -> tuple[int, int]:
        return multiscale_halo(self.params)

    def lattice(self) -> tuple[int, int]:
        return multiscale_lattice(self.params)

    def compute(self, dem: np.ndarray, valid: np.ndarray, window: Window,
                lattice_origin: tuple[int, int],
                crop: tuple[slice, slice] | None = None) -> np.ndarray:
        return multiscale_obscurance(dem, self.params, valid=valid,
                                     lattice_origin=lattice_origin, crop=crop)

    def metadata(self) -> dict[str, str]:
        p = self.params
        return {"OBSCURANCE_METHOD": "multiscale",
                "OBSCURANCE_PIECE_PX": ",".join(f"{q.piece_x}x{q.piece_y}" for q in p.pieces()),
                "OBSCURANCE_PIXEL_Z": f"{p.pixel_x:.10g}x{p.pixel_y:.10g}",
                "OBSCURANCE_WEIGHTS": ";".join(",".join(f"{w:.6g}" for w in level)
                                               for level in p.weights)}


@dataclass(frozen=True)
class HorizonParams:
    """Parameters of the horizon method, in metres.

    Attributes
    ----------
    directions : int
        Azimuths (>= 1).
    radius_m : float
        Search radius on the ground.
    decay_per_m : float
        k of ρ(L) = 1 − exp(−k L), L the 3-D distance to the terrain, per metre.
    z_to_m : float
        Metres per DEM vertical unit.
    algorithm : str
        ``pyramid`` (exact near each pixel, a maximum-height pyramid far away; the default)
        or ``exact`` (one sample per pixel of radius: the reference), see
        :mod:`obscurance.methods.horizon`.
    """

    directions: int
    radius_m: float
    decay_per_m: float
    z_to_m: float
    algorithm: str = "pyramid"

    def __post_init__(self) -> None:
        if self.directions < 1:
            raise ValueError("at least one direction")
        if not (self.radius_m > 0 and np.isfinite(self.radius_m)):
            raise ValueError("the radius must be positive")
        if not (self.decay_per_m >= 0 and np.isfinite(self.decay_per_m)):
            raise ValueError("decay must be a finite number >= 0")
        if self.algorithm not in ("pyramid", "exact"):
            raise ValueError("the horizon algorithm is pyramid or exact")


@dataclass(frozen=True)
class HorizonMethod:
    """The obscurance integral by horizon marching (:mod:`obscurance.methods.horizon`).

    ``rows`` gives each raster row's ground pixel width (geographic rasters narrow towards the
    poles); ``halo_px`` covers the radius (and the pyramid's farthest cells) for the narrowest
    pixel of the raster. Only the kept pixels (``crop``) are computed.
    """

    params: HorizonParams
    rows: GroundRows
    halo_px: tuple[int, int]
    name: str = "horizon"
    product: str = "obscurance"
    #: the DEM as read (float32) and its mask (5 B), the float64 copy (8 B), the pyramid
    #: (a third of a pixel's cells of 40 B: 13 B), the float32 result and the temporaries:
    #: 36.5 B per read pixel measured (tracemalloc, 1000² window, radius 100 px).
    bytes_per_pixel: float = 37.0
    #: one window's rows are spread over threads (see :func:`.horizon.horizon_obscurance`)
    threaded: bool = True

    def halo(self) -> tuple[int, int]:
        return self.halo_px

    def lattice(self) -> tuple[int, int]:
        return 1, 1

    def compute(self, dem: np.ndarray, valid: np.ndarray, window: Window,
                lattice_origin: tuple[int, int],
                crop: tuple[slice, slice] | None = None) -> np.ndarray:
        from .horizon import horizon_obscurance

        p = self.params
        dx = self.rows.dx_at(int(window.row_off) + np.arange(dem.shape[0]))
        return horizon_obscurance(dem, valid, dx, self.rows.dy_m, p.z_to_m, p.radius_m,
                                  p.directions, p.decay_per_m, crop=crop,
                                  origin=lattice_origin, algorithm=p.algorithm)

    def metadata(self) -> dict[str, str]:
        p = self.params
        return {"OBSCURANCE_METHOD": "horizon",
                "OBSCURANCE_DIRECTIONS": str(p.directions),
                "OBSCURANCE_RADIUS_M": f"{p.radius_m:.10g}",
                "OBSCURANCE_DECAY_PER_M": f"{p.decay_per_m:.10g}",
                "OBSCURANCE_HORIZON_ALGORITHM": p.algorithm}
