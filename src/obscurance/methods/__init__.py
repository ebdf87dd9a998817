"""Obscurance methods: pure array algorithms plus a small adapter each for the tiler.

A *method* (see :class:`Method`) states the context it needs around a window (``halo``), the
period read windows must be aligned to (``lattice``), how many bytes of working memory a read
pixel costs, and computes W for a window of the DEM. The pipeline asks; it never guesses.
"""

from __future__ import annotations

from typing import Protocol

import numpy as np
from rasterio.windows import Window

from .horizon import HorizonMethod, HorizonParams
from .multiscale import MultiscaleMethod, MultiscaleParams, multiscale_obscurance
from .spline import SplineMethod, SplineParams, spline_obscurance

__all__ = ["HorizonMethod", "HorizonParams", "Method", "MultiscaleMethod", "MultiscaleParams",
           "SplineMethod", "SplineParams", "multiscale_obscurance", "spline_obscurance"]


class Method(Protocol):
    """What the tiler needs of an obscurance method."""

    # read-only members (properties), which frozen dataclasses and class attributes satisfy

    @property
    def name(self) -> str:
        """The method's name (``--method``)."""

    @property
    def product(self) -> str:
        """What the values are: ``obscurance`` (W) or ``relief`` (I); chooses the byte
        encoding."""

    @property
    def bytes_per_pixel(self) -> float:
        """Peak working memory per read pixel, for choosing window sizes."""

    def halo(self) -> tuple[int, int]:
        """Context (x, y) in pixels needed on each side of a window."""

    def lattice(self) -> tuple[int, int]:
        """Period (x, y) in global pixel indices to which read windows are aligned."""

    def compute(self, dem: np.ndarray, valid: np.ndarray, window: Window,
                lattice_origin: tuple[int, int],
                crop: tuple[slice, slice] | None = None) -> np.ndarray:
        """W (float32, NaN where invalid) for ``dem[crop]``, ``dem`` read at ``window``.

        ``window`` is in raster pixels; ``lattice_origin`` is the global (row, column) index
        of ``dem[0, 0]`` (:func:`obscurance.engine.tiling.global_origin` plus the window offset);
        ``crop`` selects the part of ``dem`` whose W is wanted (default: all of it).
        """

    def metadata(self) -> dict[str, str]:
        """Method and resolved parameters, for the output's metadata."""
