"""The description of one band of an input DEM (:class:`DemInfo`): what
:mod:`obscurance.io.reading` finds when it opens a file, and what the checks of
:mod:`obscurance.io.inputchecks` and every later layer read (a module of its own so that both
import it one way)."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any


@dataclass(frozen=True)
class DemInfo:
    """What we know about one band of an input DEM.

    Attributes
    ----------
    path : str
    band : int
    width, height : int
    dtype : str
    crs_wkt : str
    transform : affine.Affine
    nodata : float or None
        The band's own nodata value (or, when it has none, the first ``--nodata`` value).
    uses_mask_band : bool
        True when validity comes from a mask band / alpha rather than a value.
    extra_nodata : tuple of float
        Further values that are nodata (``--nodata``, in addition to the band's own nodata
        and mask).
    z_unit_from_file : str or None
        The band's unit string as stored (``ft``, ``metre``, ...), or None.
    area_or_point : str or None
    tags : dict
    scale, offset : float
        The band's scale and offset: heights are ``raw * scale + offset`` (GDAL's convention).
    block_shape : (int, int)
        The band's (rows, cols) block: GDAL decodes whole blocks.
    """

    path: str
    band: int
    width: int
    height: int
    dtype: str
    crs_wkt: str
    transform: Any
    nodata: float | None
    uses_mask_band: bool
    z_unit_from_file: str | None
    area_or_point: str | None
    tags: dict[str, str] = field(default_factory=dict)
    scale: float = 1.0
    offset: float = 0.0
    block_shape: tuple[int, int] = (0, 0)
    extra_nodata: tuple[float, ...] = ()
    #: The band's own metadata as described (without side-car files); None: not read.
    band_tags: dict[str, str] | None = None

    @property
    def nodata_values(self) -> tuple[float, ...]:
        """Every value that is nodata: the band's (or the first given) and the further ones."""
        return (() if self.nodata is None else (self.nodata,)) + self.extra_nodata
