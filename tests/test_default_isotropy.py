"""The default method (multiscale) is isotropic: round landforms give round rings, and a
rotated DEM gives the rotated shading.

The byte output (the obscurance tone, logarithmic near W = 1) and QGIS's 2-98 % stretch
magnify any structure along the grid's axes. Both checks compare the default with the
obscurance integral itself, the horizon method's exact march (``--horizon-algorithm exact``,
its defaults: 16 directions, radius 3 S, k = 1/S): the integral's own grid effects (16
directions) are the allowance, nothing is compared with the code under test.
"""

from __future__ import annotations

import numpy as np
import pytest
import rasterio
from rasterio.transform import from_origin
from scipy import ndimage

from obscurance import MethodOptions, WriteOptions, obscurance_file

from conftest import REPO, write_dem
from landforms import cone, crater, gaussian_hill

#: A ring's spread (p98 − p2 of its bytes) may exceed the exact march's by this many DN, and
#: is always allowed this many (the issue's targets).
SPREAD_OVER_EXACT = 3.0
SPREAD_ALWAYS = 6.0
#: Rings from this many pixels out; up to this far from the raster's edge (the integral's
#: default radius is 3 S = 96 px).
RING_FROM = 12
EDGE_MARGIN = 100


def _bytes(tmp_path, dem: np.ndarray, method: MethodOptions, name: str,
           pixel_m: float = 10.0) -> np.ndarray:
    src = write_dem(tmp_path / f"{name}.tif", dem.astype(np.float32),
                    transform=from_origin(500000.0, 5200000.0, pixel_m, pixel_m))
    out = tmp_path / f"{name}_{method.method}_{method.horizon_algorithm or ''}.tif"
    obscurance_file(str(src), str(out), method, WriteOptions(dtype="uint8", overwrite=True))
    with rasterio.open(out) as f:
        return f.read(1).astype(np.float64)


def ring_spread(dn: np.ndarray) -> np.ndarray:
    """p98 − p2 of the bytes (whole DN: the nearest ranks) on each ring of pixels around the
    centre pixel (n // 2, n // 2),
    for rings at RING_FROM … n / 2 − EDGE_MARGIN pixels (rounded distance)."""
    n = dn.shape[0]
    offsets = np.arange(n) - n // 2
    ring = np.rint(np.hypot(offsets[:, None], offsets[None, :])).astype(int)
    return np.array([np.ptp(np.percentile(dn[ring == r], [2, 98], method="nearest"))
                     for r in range(RING_FROM, n // 2 - EDGE_MARGIN + 1)])


EXACT = MethodOptions(method="horizon", horizon_algorithm="exact")

LANDFORMS = {
    # 200, 60 px across (4 σ)
    "hill 200 px": lambda: gaussian_hill(512, 50.0, 300.0),
    "hill 60 px": lambda: gaussian_hill(512, 15.0, 90.0),
    # rims of 200, 80 px across
    "crater 200 px": lambda: crater(512, 100.0, 150.0, 20.0),
    "crater 80 px": lambda: crater(512, 40.0, 60.0, 8.0),
    # bases of 200, 80 px across
    "cone 200 px": lambda: cone(512, 100.0, 300.0),
    "cone 80 px": lambda: cone(512, 40.0, 120.0),
}


@pytest.mark.parametrize("name", list(LANDFORMS))
def test_rings_of_round_landforms_are_even(tmp_path, name):
    """Around a round landform's centre, the default's most uneven ring spreads its bytes by at
    most 6 DN, or by the exact integral's most uneven ring + 3 DN where that is larger.

    Catches: a direction count too low to be isotropic (the near field or the far levels
    along the 4 axes only draw 8-fold lobes: 16–36 DN on these rings), pieces' planes fitted
    to the piece alone (a box filter sampled on the lattice: the surface Ψ, and with it the
    depth and tilt terms, changes with where the relief lies on the lattice), diagonal
    neighbours √2 farther than the axial ones.
    """
    dem = LANDFORMS[name]()
    default = ring_spread(_bytes(tmp_path, dem, MethodOptions(), "landform"))
    exact = ring_spread(_bytes(tmp_path, dem, EXACT, "landform"))
    allowed = max(SPREAD_ALWAYS, exact.max() + SPREAD_OVER_EXACT)
    worst = int(np.argmax(default))
    assert default[worst] <= allowed, (
        f"ring {RING_FROM + worst} px: {default[worst]:.0f} DN, allowed {allowed:.0f}")


#: Landforms whose every ring does not yet meet the issue's ring-by-ring target (see
#: docs/method-default.md: the 2 S level's term above Ψ inside the craters' crests, the near
#: field's 4 and 8 px steps at the cones' kinked base).
RING_BY_RING_OPEN = {"crater 200 px", "crater 80 px", "cone 200 px", "cone 80 px"}


@pytest.mark.parametrize("name", [
    pytest.param(n, marks=pytest.mark.xfail(strict=True, reason="target not met yet"))
    if n in RING_BY_RING_OPEN else n for n in LANDFORMS])
def test_every_ring_within_the_integrals_own_spread(tmp_path, name):
    """Ring by ring: the default's spread is at most 6 DN, or that ring's spread of the exact
    integral + 3 DN where that is larger (the issue's target; strict xfail where it is not
    met yet, so that meeting it shows)."""
    dem = LANDFORMS[name]()
    default = ring_spread(_bytes(tmp_path, dem, MethodOptions(), "landform"))
    exact = ring_spread(_bytes(tmp_path, dem, EXACT, "landform"))
    allowed = np.maximum(SPREAD_ALWAYS, exact + SPREAD_OVER_EXACT)
    worst = int(np.argmax(default - allowed))
    assert np.all(default <= allowed), (
        f"ring {RING_FROM + worst} px: {default[worst]:.0f} DN, allowed {allowed[worst]:.0f}")


#: Where the ring-by-ring target is not met yet, how far a crater's rings may exceed it.
CRATER_EXCESS = 3.0


def test_crater_crest_is_not_darkened_steeply(tmp_path):
    """The crater 80 px across: every ring within the ring-by-ring allowance + 3 DN (now
    +1 DN at most).

    Catches: where P lies above the 2 S surface, a term that darkens it by its tilt against
    Ψ alone (|∇Ψ − ∇Φ|², which on a convex crest high above Ψ grows steeply across the crest:
    +8 DN at the rim's crest), instead of the share Ψ's tangent plane hides seen a piece away
    (L / r + ∇L · e: a crest high above Ψ sees over it, as the integral does).
    """
    dem = LANDFORMS["crater 80 px"]()
    default = ring_spread(_bytes(tmp_path, dem, MethodOptions(), "landform"))
    exact = ring_spread(_bytes(tmp_path, dem, EXACT, "landform"))
    allowed = np.maximum(SPREAD_ALWAYS, exact + SPREAD_OVER_EXACT) + CRATER_EXCESS
    worst = int(np.argmax(default - allowed))
    assert np.all(default <= allowed), (
        f"ring {RING_FROM + worst} px: {default[worst]:.0f} DN, allowed {allowed[worst]:.0f}")


def _angular_residual(dn: np.ndarray) -> float:
    """The worst ring spread (:func:`ring_spread`) of the bytes minus their radial profile
    (the mean over bins of 0.05 px of radius about the centre pixel): what is not round."""
    n = dn.shape[0]
    offsets = np.arange(n) - n // 2
    bins = np.floor(np.hypot(offsets[:, None], offsets[None, :]) / 0.05).astype(np.int64)
    sums = np.bincount(bins.ravel(), dn.ravel())
    profile = (sums / np.maximum(np.bincount(bins.ravel()), 1))[bins]
    return float(ring_spread(dn - profile).max())


def test_large_hill_flank_has_no_blotches(tmp_path):
    """On the large Gaussian hill (200 px across, about three of the default's 2 S scale) the
    part of the bytes that is not round (the angular residual: each ring minus the radial
    profile) is at most the exact integral's + 3 DN.

    Catches: a far level whose surface is bound to its pieces' lattice (the Hermite patch
    through 64 px pieces drew blotches on the flank: 6.2 DN against the integral's 1.4).
    """
    dem = LANDFORMS["hill 200 px"]()
    default = _angular_residual(_bytes(tmp_path, dem, MethodOptions(), "landform"))
    exact = _angular_residual(_bytes(tmp_path, dem, EXACT, "landform"))
    assert default <= exact + SPREAD_OVER_EXACT, f"{default:.1f} DN, exact {exact:.1f} DN"


def _rotation_r(run, dem: np.ndarray, angle: float) -> float:
    """Pearson r between the shading of the rotated DEM and the rotated shading (bicubic
    resampling both ways), inside the circle that stays clear of the corners and of the
    integral's radius at the edge."""
    n = dem.shape[0]
    turned = ndimage.rotate(dem, angle, reshape=False, order=3, mode="nearest")
    a = ndimage.rotate(run(dem, "a"), angle, reshape=False, order=3, mode="nearest")
    b = run(turned, "b")
    offsets = np.arange(n) - (n - 1) / 2.0
    inside = np.hypot(offsets[:, None], offsets[None, :]) < n / 2.0 - EDGE_MARGIN
    return float(np.corrcoef(a[inside], b[inside])[0, 1])


def _real_crops(shared: bool):
    """(name, heights in metres, square pixel size in metres): Jacksboro (3", about 80 m,
    taken as square) and a 1 m lidar crop of slo_ptuj when ../shared/dems is present."""
    jacksboro = REPO / "sample_dems" / "jacksboro.tif"
    with rasterio.open(jacksboro) as f:
        yield "jacksboro", f.read(1).astype(np.float64)[:344, 30:374], 80.0
    if shared:
        from conftest import SHARED_DEMS

        path = SHARED_DEMS / "slo_ptuj_lidar1m_1000.tif"
        if path.exists():
            with rasterio.open(path) as f:
                yield ("slo_ptuj", f.read(1, window=((200, 712), (200, 712))).astype(np.float64),
                       1.0)


def _rotation_scores(tmp_path, angle: float):
    from conftest import SHARED_DEMS

    for name, dem, pixel in _real_crops(SHARED_DEMS.is_dir()):
        def run(array, tag, method=None):
            return _bytes(tmp_path, array, method or MethodOptions(), f"{name}_{tag}", pixel)

        default = _rotation_r(run, dem, angle)
        exact = _rotation_r(lambda a, t: run(a, t, EXACT), dem, angle)
        print(f"{name} {angle}: r default {default:.4f}, exact {exact:.4f}")
        yield name, default, exact


@pytest.mark.parametrize("angle", [30.0, 17.0])
def test_rotated_dem_gives_rotated_shading(tmp_path, angle):
    """A real DEM rotated by a non-grid angle gives nearly the rotated shading (the bytes, as
    shown): the default loses at most twice the correlation the exact integral loses.

    Catches: directions along the grid only (the lobes turn with the grid, not with the
    terrain), a lattice-bound surface Ψ.
    """
    for name, default, exact in _rotation_scores(tmp_path, angle):
        assert 1.0 - default <= 2.0 * (1.0 - exact), f"{name}: r {default:.4f}, exact {exact:.4f}"


@pytest.mark.xfail(strict=True, reason="target not met yet (docs/method-default.md)")
def test_rotation_loses_no_more_than_the_integral(tmp_path):
    """The issue's target: under a 30° rotation the default loses no more correlation than the
    exact integral does."""
    for name, default, exact in _rotation_scores(tmp_path, 30.0):
        assert 1.0 - default <= 1.0 - exact, f"{name}: r {default:.4f}, exact {exact:.4f}"
