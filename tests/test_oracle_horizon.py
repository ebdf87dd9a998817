"""The horizon method against oracles that share nothing with its kernels.

* closed forms: an (effectively) infinite wall beside a plane tilted along it, whose W does
  not depend on the tilt; a cylindrical bowl seen from its centre;
* brute-force quadrature of the paper's definition (:mod:`oracles.quadrature`: cosine-
  weighted directions about the normal, rays marched through the bilinear terrain) at
  *tilted* points with obstructions: a step, a wall beside a slope, a tilted V-valley, crops
  of real DEMs.

Every P here but the bowl's is tilted and sees an obstruction, so the projected-solid-angle
normaliser of a tilted tangent plane (the ``s atan(s)`` term) is exercised: halving it moves
W by 0.012-0.037 at the wall and valley points, four to ten times the tolerances.

Tolerance budget of the quadrature comparisons (|W_code - W_reference|):

* the reference's own error at 48 x 192 directions, quarter-pixel steps:
  ``reference_error_estimate`` (the change to 96 x 384, eighth-pixel steps) is <= 7e-4 at
  these points;
* the code's azimuth rule, 128 azimuths: < 5e-4 (the change from 128 to 256 at these points);
* the exact march's sampling: one sample per pixel along the ray's major axis and straight
  terrain between samples, so a kink of the bilinear terrain (a wall's foot, a valley's
  floor) that falls between two samples moves a hit by less than one step (sqrt 2 px): a
  first-order error (it halves when the terrain is refined by bilinear upsampling),
  <= 2.1e-3 at these points.

So ``TOL_EXACT = 0.004``. The pyramid algorithm adds its far-field approximation (a far
peak up to a cell beside the ray counts as on it, and a far hit is placed to within a cell:
``methods/horizon.py``): ``TOL_PYRAMID = 0.008`` (the largest measured pyramid error here is
5.6e-3; a pyramid closer to the exact march only shrinks it).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import rasterio
from oracles.quadrature import reference_obscurance
from scipy.integrate import quad

from conftest import REPO
from obscurance.methods.horizon import horizon_obscurance

TOL_EXACT = 0.004
TOL_PYRAMID = 0.008
TOL = {"exact": TOL_EXACT, "pyramid": TOL_PYRAMID}
#: the reference's direction grid and march step (see the module docstring)
REF = dict(n_u=48, n_v=192, step_px=0.25)
AZIMUTHS = 128


def horizon(dem, dx, dy, radius_m, decay, algorithm, points, directions=AZIMUTHS):
    """``--method horizon``'s W at ``points`` (only their bounding box is computed)."""
    dem = np.asarray(dem, dtype=np.float64)
    rows, cols = zip(*points)
    r0, c0 = min(rows), min(cols)
    crop = (slice(r0, max(rows) + 1), slice(c0, max(cols) + 1))
    w = horizon_obscurance(dem, np.isfinite(dem), np.full(dem.shape[0], float(dx)), float(dy),
                           1.0, radius_m, directions, decay, crop=crop, algorithm=algorithm)
    return np.array([w[r - r0, c - c0] for r, c in points], dtype=np.float64)


# ----------------------------------------------------------------------------- closed forms
def wall_closed_form(distance: float, decay: float) -> float:
    """W beside an infinitely high, infinitely long vertical wall at horizontal distance
    ``distance`` from P, on a plane tilted *along* the wall (any tilt).

    The wall is parallel to a tangent direction of the plane, so it hides exactly the half of
    P's hemisphere facing it, at L = distance / u, u the direction's component towards the
    wall. Cosine-weighted directions project to points uniform on the unit disk of the
    tangent plane (u is one coordinate of that point, density (2/pi) sqrt(1 - u^2)), so
    W = 1 - (2/pi) int_0^1 sqrt(1 - u^2) exp(-k distance / u) du, whatever the tilt.
    """
    return 1.0 - 2.0 / math.pi * quad(lambda u: math.sqrt(1.0 - u * u) * math.exp(
        -decay * distance / u), 0.0, 1.0)[0]


def bowl_closed_form(radius: float, decay: float) -> float:
    """W at the centre of the flat floor of an infinitely deep cylindrical bowl: every ray
    above the floor hits the wall, at L = radius / cos(elevation);
    W = 1 - 2 int_0^{pi/2} exp(-k radius / cos a) sin a cos a da."""
    return 1.0 - 2.0 * quad(lambda a: math.exp(-decay * radius / math.cos(a)) * math.sin(a)
                            * math.cos(a), 0.0, math.pi / 2)[0]


def test_reference_is_one_on_tilted_planes():
    y, x = np.mgrid[0:31, 0:31].astype(float)
    w = reference_obscurance(0.7 * x - 0.4 * y, 1.0, 1.0, [(15, 15)], 12.0, 0.1, **REF)
    assert w[0] == pytest.approx(1.0, abs=1e-12)


def test_reference_matches_the_wall_closed_form():
    """The oracle itself against the closed form: an 8-pixel foot distance, a wall 1e4 px
    high, rows far enough that rays escaping past the raster's ends (at L >= 60 px) change
    W by < e^-6 of their share."""
    y, x = np.mgrid[0:121, 0:25].astype(float)
    dem = 1.0 * (121 - y) + np.where(x >= 21, 1e4, 0.0)  # bilinear foot at column 20
    w = reference_obscurance(dem, 1.0, 1.0, [(60, 12)], 1000.0, 0.1, **REF)
    assert w[0] == pytest.approx(wall_closed_form(8.0, 0.1), abs=1e-3)


@pytest.mark.parametrize("algorithm", ["exact", "pyramid"])
def test_wall_beside_tilted_plane(algorithm):
    """W beside a wall does not depend on the tilt of the plane along it, and lies between
    the closed forms for the wall's foot and one pixel nearer.

    The exact march can place the foot (a kink between two samples, for azimuths whose major
    axis runs along the wall) up to one row step early: one pixel nearer across. The
    tilt leaves that geometry unchanged, so W(tilt) - W(flat) is only the band pieces'
    middle-angle distances (< 1e-3 here at tilts up to 2). Halving the tangent plane's
    ``s atan(s)`` term makes W(tilt 1) - W(flat) about -0.02.
    """
    rows, cols, foot = 121, 41, 27
    y, x = np.mgrid[0:rows, 0:cols].astype(float)
    decay, p = 0.1, (60, 20)
    distance = foot - p[1]
    values = {}
    for tilt in (0.0, 0.5, 1.0, 2.0):
        dem = tilt * (rows - y) + np.where(x > foot, 1e4, 0.0)
        values[tilt] = float(horizon(dem, 1, 1, 1000.0, decay, algorithm, [p], 256)[0])
    far = {"exact": 0.0, "pyramid": 1e-3}[algorithm]  # the pyramid: far cells, see TOL
    for tilt, w in values.items():
        assert abs(w - values[0.0]) <= 1e-3 + far, (
            f"W beside a wall changed with the plane's tilt along it: {values}")
    assert wall_closed_form(distance - 1, decay) - 1e-3 <= values[0.0] \
        <= wall_closed_form(distance, decay) + 1e-3, values


def test_cylindrical_bowl():
    """The centre of a cylindrical bowl (wall 1e5 px high at radius a = 40 px).

    The bilinear wall's foot lies within a/- 0.71 px of a in every azimuth (a stencil of four
    pixels spans a pixel diagonal); the exact march may take it up to one step (sqrt 2 px)
    early. So cf(a - 2.13) <= W_exact <= cf(a + 0.71). The pyramid places a far hit to within
    a cell, up to a quarter of the distance (methods/horizon.py): cf(0.75 (a - 2.13)) <=
    W_pyramid <= cf(a + 0.71). Decay 0 with a finite wall H is the sky-view form
    1 / (1 + (H / d)^2), d the distance of the horizon's top edge: a -/+ 0.71 px, plus one
    step for the samples."""
    n, a = 101, 40.0
    yy, xx = np.mgrid[0:n, 0:n].astype(float)
    r = np.hypot(yy - 50, xx - 50)
    deep = np.where(r >= a, 1e5, 0.0)
    for decay in (0.01, 0.03):
        lo, hi = bowl_closed_form(a - 0.71 - math.sqrt(2), decay), bowl_closed_form(a + 0.71, decay)
        w = horizon(deep, 1, 1, 1000.0, decay, "exact", [(50, 50)], 256)[0]
        assert lo - 1e-3 <= w <= hi + 1e-3, (w, lo, hi)
        lo = bowl_closed_form(0.75 * (a - 0.71 - math.sqrt(2)), decay)
        w = horizon(deep, 1, 1, 1000.0, decay, "pyramid", [(50, 50)], 256)[0]
        assert lo - 1e-3 <= w <= hi + 1e-3, (w, lo, hi)
    height = 40.0
    for algorithm in ("exact", "pyramid"):
        w = horizon(np.where(r >= a, height, 0.0), 1, 1, 1000.0, 0.0, algorithm, [(50, 50)],
                    256)[0]
        lo, hi = (1 / (1 + (height / d) ** 2) for d in (a - 0.71, a + 0.71 + math.sqrt(2)))
        assert lo - 1e-3 <= w <= hi + 1e-3, (algorithm, w, lo, hi)


# ------------------------------------------------------------------ the quadrature oracle
def _grid(n=48):
    y, x = np.mgrid[0:n, 0:n].astype(float)
    return y, x


def _step():
    y, x = _grid()
    return 0.6 * x - 0.4 * y + np.where(x >= 30, 12.0, 0.0), 2.0, 2.0


def _wall():
    y, x = _grid()
    return 1.0 * (48 - y) + np.where(x >= 30, 60.0, 0.0), 1.0, 1.0


def _valley():
    y, x = _grid()
    return 0.8 * np.abs(x - 24.0) + 0.3 * y, 1.0, 1.0


def _jacksboro():
    with rasterio.open(REPO / "sample_dems" / "jacksboro.tif") as f:
        crop = f.read(1).astype(np.float64)[150:200, 200:250]
    # 3" at 33 N: 77.6 m x 92.6 m; a constant width is what the reference takes
    return crop, 77.6, 92.6


CASES = {
    # name: (terrain, points (tilted P facing the obstruction), radius m, decay per m)
    "step": (_step, [(24, 24), (20, 27), (30, 22)], 200.0, 0.05),
    "wall_beside_slope": (_wall, [(24, 22), (20, 26)], 200.0, 0.1),
    "tilted_v_valley": (_valley, [(24, 20), (24, 27), (20, 23)], 200.0, 0.1),
    "jacksboro_crop": (_jacksboro, [(25, 25), (15, 30), (33, 18)], 96 * 77.6, 1 / (32 * 77.6)),
}


@pytest.mark.parametrize("case", sorted(CASES))
def test_horizon_matches_quadrature(case):
    make, points, radius, decay = CASES[case]
    dem, dx, dy = make()
    ref = reference_obscurance(dem, dx, dy, points, radius, decay, **REF)
    for algorithm in ("exact", "pyramid"):
        got = horizon(dem, dx, dy, radius, decay, algorithm, points)
        assert np.all(np.abs(got - ref) <= TOL[algorithm]), (
            f"{case}, {algorithm}: horizon {np.round(got, 5)} against the quadrature of the "
            f"definition {np.round(ref, 5)} (tolerance {TOL[algorithm]})")


def _untwisted_points(z: np.ndarray, count: int = 3) -> list[tuple[int, int]]:
    """The ``count`` pixels of the central square whose horizon rises highest within 10 px
    (max (z - z_P) / distance, from the DEM alone) among those whose four cells have a
    bilinear twist |z00 - z01 - z10 + z11| < 0.05 m.

    Inside a twisted cell the bilinear terrain is not straight between the march's samples:
    at a pixel of 1 m lidar in a cell twisted by 1 m the exact march differs from the
    quadrature by 0.03 (a first-order discretisation error: 0.036, 0.018, 0.008 on the
    terrain refined 1x, 2x, 4x by bilinear upsampling; docs/testing.md). The tolerance above
    does not budget for it, so the points are those where the march's model holds.
    """
    twist = np.abs(z[1:, 1:] - z[1:, :-1] - z[:-1, 1:] + z[:-1, :-1])
    yy, xx = np.mgrid[-10:11, -10:11]
    dist = np.hypot(yy, xx)
    dist[10, 10] = np.inf
    rows, cols = z.shape
    ranked = []
    for r in range(rows // 4, rows - rows // 4):
        for c in range(cols // 4, cols - cols // 4):
            if twist[r - 1:r + 1, c - 1:c + 1].max() < 0.05:
                ranked.append((np.max((z[r - 10:r + 11, c - 10:c + 11] - z[r, c]) / dist), r, c))
    ranked.sort(reverse=True)
    return [(r, c) for _, r, c in ranked[:count]]


def test_horizon_matches_quadrature_on_lidar(shared_dems):
    """A 60 x 60 crop of the 1 m lidar DEM (houses, trees): steep, tilted P."""
    path = shared_dems / "slo_ptuj_lidar1m_1000.tif"
    if not path.exists():
        pytest.skip(f"{path} is not present")
    with rasterio.open(path) as f:
        dem = f.read(1, window=((0, 60), (780, 840))).astype(np.float64)
    points = _untwisted_points(dem)
    radius, decay = 30.0, 1 / 10.0
    ref = reference_obscurance(dem, 1.0, 1.0, points, radius, decay, **REF)
    assert ref.min() < 0.95  # the points see obstructions
    for algorithm in ("exact", "pyramid"):
        got = horizon(dem, 1.0, 1.0, radius, decay, algorithm, points)
        assert np.all(np.abs(got - ref) <= TOL[algorithm]), (algorithm, points, got, ref)
