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

from .horizon import HorizonMethod, HorizonParams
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
