"""Ground distances on projected CRSs whose scale is not 1 (Web Mercator, equirectangular).

A projected raster's pixel is ``dx`` x ``dy`` map units, but a map unit is a ground metre only
where the projection's scale is 1. Web Mercator (EPSG:3857) at 46° N has scale 1.445: its
nominal 14.46 m pixels are 10.0 m of ground. :func:`projection_scales` takes the scale from
pyproj's ``Proj.get_factors``: the parallel scale ``h`` (east-west, along the grid's x axis)
and the meridional scale ``k`` (north-south, along y), exact for normal-aspect cylindrical
projections and for every conformal projection (whose scale is the same in all directions).

* Where every scale over the raster is within :data:`SCALE_TOLERANCE` of 1 (UTM near its
  central meridian: 0.9996), nothing changes: the nominal pixel size is used, as before.
* Otherwise the ground pixel is the nominal one divided by the scales at the raster's centre,
  and the east-west size is taken per row (at the raster's central column), as for a
  geographic raster: :class:`ProjectionScales`.

UTM and other Transverse Mercator grids are judged without pyproj (its import costs 0.1-0.2 s
of start-up) from the closed form ``k = k0 (1 + (E - E0)^2 / (2 k0^2 R^2))``, accurate to well
under 1e-5 within a zone; rasters whose scale that form puts past the tolerance go to pyproj.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

#: Scales within this of 1 are taken as 1: below what a shading shows (a 0.1 % steeper slope).
SCALE_TOLERANCE = 1e-3
#: Rows at which the per-row scale is computed (linear interpolation between them).
MAX_SCALE_SAMPLES = 4097
#: The Earth's mean radius (m), for the Transverse Mercator closed form.
_EARTH_RADIUS = 6371000.0


@dataclass(frozen=True)
class ProjectionScales:
    """The scale factors of a projected raster (see the module docstring).

    Attributes
    ----------
    parallel, meridional : float
        ``h`` and ``k`` at the raster's centre.
    along_rows : float
        The largest relative difference of ``h`` along the centre row from its centre value
        (the scale is taken at the central column; this says how much it varies across).
    rows, row_parallel : ndarray
        Rows (pixel centres at ``row + 0.5``) and ``h`` there, at the central column.
    """

    parallel: float
    meridional: float
    along_rows: float
    rows: np.ndarray = field(compare=False, repr=False)
    row_parallel: np.ndarray = field(compare=False, repr=False)

    def parallel_at(self, rows: np.ndarray) -> np.ndarray:
        """``h`` at raster rows ``rows`` (interpolated; beyond the raster, the edge's)."""
        return np.interp(np.asarray(rows, dtype=np.float64), self.rows, self.row_parallel)


def _transverse_mercator_within_tolerance(crs_wkt: str, transform, width: int) -> bool:
    """Whether a UTM or Transverse Mercator raster's scale is within tolerance everywhere,
    by the closed form (no pyproj); False when the CRS is not one, or its scale is not."""
    from rasterio.crs import CRS
    from rasterio.errors import CRSError

    try:
        params = CRS.from_wkt(crs_wkt).to_dict()
        metres = CRS.from_wkt(crs_wkt).linear_units_factor[1]
    except (CRSError, ValueError):
        return False
    if params.get("proj") == "utm":
        k0, false_easting = 0.9996, 500000.0
    elif params.get("proj") == "tmerc":
        k0 = float(params.get("k_0", params.get("k", 1.0)))
        false_easting = float(params.get("x_0", 0.0))
    else:
        return False
    eastings = [transform.c, transform.c + transform.a * width]
    worst = 0.0
    for easting in eastings:
        offset = (easting * metres - false_easting)
        k = k0 * (1.0 + offset * offset / (2.0 * k0 * k0 * _EARTH_RADIUS ** 2))
        worst = max(worst, abs(k - 1.0), abs(k0 - 1.0))
    return worst <= 0.9 * SCALE_TOLERANCE


def projection_scales(crs_wkt: str, transform, width: int, height: int
                      ) -> ProjectionScales | None:
    """The scales of a projected raster, or None where they are all within
    :data:`SCALE_TOLERANCE` of 1 (or cannot be computed: the nominal size is used then)."""
    if _transverse_mercator_within_tolerance(crs_wkt, transform, width):
        return None
    from pyproj import CRS, Proj
    from pyproj.exceptions import CRSError, ProjError

    try:
        crs = CRS.from_wkt(crs_wkt)
        horizontal = crs.sub_crs_list[0] if crs.is_compound else crs
        proj = Proj(horizontal)
        count = min(MAX_SCALE_SAMPLES, max(height + 2, 2))
        rows = np.linspace(-1.0, float(height), count)
        centre_x = transform.c + transform.a * width / 2.0
        ys = transform.f + transform.e * (rows + 0.5)
        xs = np.full(rows.shape, centre_x)
        across = np.array([transform.c + transform.a * 0.5, centre_x,
                           transform.c + transform.a * (width - 0.5)])
        centre_y = np.full(3, transform.f + transform.e * height / 2.0)
        lon, lat = proj(np.concatenate([xs, across]), np.concatenate([ys, centre_y]),
                        inverse=True)
        factors = proj.get_factors(lon, lat)
        h = np.asarray(factors.parallel_scale, dtype=np.float64)
        k = np.asarray(factors.meridional_scale, dtype=np.float64)
    except (CRSError, ProjError, ValueError, TypeError):
        return None
    if not (np.all(np.isfinite(h)) and np.all(np.isfinite(k)) and np.all(h > 0)
            and np.all(k > 0)):
        return None
    if np.max(np.abs(h - 1.0)) <= SCALE_TOLERANCE and np.max(np.abs(k - 1.0)) <= SCALE_TOLERANCE:
        return None
    row_h, centre = h[:count], h[count:]
    return ProjectionScales(parallel=float(centre[1]), meridional=float(k[count + 1]),
                            along_rows=float(np.max(np.abs(centre / centre[1] - 1.0))),
                            rows=rows, row_parallel=row_h)


def scale_report(scales: ProjectionScales) -> str:
    """The report's words for the scales."""
    varies = (f"; it varies along rows by up to {100 * scales.along_rows:.2g} %, taken at the "
              "central column" if scales.along_rows > SCALE_TOLERANCE else "")
    return (f"projection scale {scales.parallel:.4g} (east-west) x {scales.meridional:.4g} "
            f"(north-south) at the centre, from pyproj's get_factors: ground pixel = map pixel "
            f"/ scale, east-west per row{varies}")
