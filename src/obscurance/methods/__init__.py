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

from .spline import SplineParams, spline_halo, spline_lattice, spline_obscurance

__all__ = ["Method", "SplineMethod", "SplineParams", "spline_obscurance"]


class Method(Protocol):
    """What the tiler needs of an obscurance method."""

    name: str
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
    bytes_per_pixel: float = 96.0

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
