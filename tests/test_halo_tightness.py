"""Halos are tight: decisive terrain exactly at the declared halo's reach.

For each method a DEM is built in which terrain at exactly the method's declared halo from
a pixel P changes W(P), and the same change one pixel further does not: the halo is what the
method needs, no less (the terrain at the reach matters) and, for the horizon method and the
spline-based ones, no more. Then the pipeline runs with P on the last column of a window,
so the decisive terrain lies exactly ``halo`` pixels beyond the window's edge: tiled must
equal untiled. A read window one pixel short (``tiling.read_window``) or a horizon halo one
pixel short fails here, where tiled == untiled tests on generic terrain pass.

* horizon, exact (and the pyramid within its exact samples): an exact sample lies on a whole
  pixel along the ray's major axis, so a peak ``ceil(radius)`` pixels away along an axis is
  sampled and one pixel further is not; the halo is ``ceil(radius / spacing)``.
* spline (piece p; also down the columns of a raster whose rows and columns snap to the
  lattice differently): a pivot missing for want of data is filled from its neighbours in two
  rounds, so with three void pieces beside P's (P alone valid in its piece), P's patch
  reaches the third piece over, whose last column is 3 p from P at the end of its piece:
  the halo, three pieces.
* multiscale: the same chain through the pivots of the pieces of S that its smooth level
  (2 S) goes through, two pieces longer: its cubic B-spline reaches the pivot two pieces
  over, and each pivot's plane is fitted to its piece and the two beside it each way
  (tapered (1, 2, 3, 2, 1) / 9), so the usable pivot at the chain's end reads the piece two
  beyond it. With five void pieces from P's (P alone valid), P's surface reaches the last
  column of the second piece beyond the void, 6 pieces from P at the end of its piece: the
  halo, six pieces (6 S).
* relief with shadows (light along an axis): the shadow of a peak reaches ``shadow length``
  pixels; the declared halo is two pixels more (the sweep lines' interpolation), which this
  test bounds: a halo shortened by more than its slack fails.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import rasterio
from click.testing import CliRunner
from rasterio.transform import from_origin

from conftest import write_dem
from obscurance import MethodOptions, WriteOptions
from obscurance.api import plan_file
from obscurance.cli import main
from obscurance.params import ReliefOptions
from obscurance.engine.tiling import global_origin

NODATA = -9999.0


def _run(tmp_path: Path, z: np.ndarray, command: str, options: list[str],
         block: int = 4096, transform=None) -> np.ndarray:
    dem = write_dem(tmp_path / "dem.tif", z.astype(np.float32), nodata=NODATA, units="m",
                    transform=transform)
    out = tmp_path / "out.tif"
    result = CliRunner().invoke(main, [command, str(dem), str(out), "-q", "--dtype", "float32",
                                       "--overwrite", "--block-size", str(block), "--jobs", "2",
                                       *options])
    assert result.exit_code == 0, result.output
    with rasterio.open(out) as f:
        return f.read(1, masked=True).astype(np.float64).filled(np.nan)


def _declared_halo(tmp_path: Path, z: np.ndarray, method: MethodOptions,
                   relief: ReliefOptions | None = None) -> tuple[int, int]:
    dem = write_dem(tmp_path / "halo.tif", z.astype(np.float32), nodata=NODATA, units="m")
    _, resolution = plan_file(str(dem), str(tmp_path / "halo_out.tif"), method,
                              WriteOptions(overwrite=True), relief)
    return tuple(resolution.method.halo())


def _check_reach(tmp_path, z, p, halo, bump, command, options, block=None, down=False,
                 transform=None):
    """W(P) changes when column ``P + halo`` (``down``: row) is raised by ``bump``, not when
    ``P + halo + 1`` is; and with P on a window's last column (row), the tiled run equals
    the untiled one."""
    def run(dem, block=4096):
        return _run(tmp_path, dem, command, options, block=block, transform=transform)

    axis = 0 if down else 1
    base = run(z)[p]
    at, beyond = z.copy(), z.copy()
    np.moveaxis(at, axis, 0)[p[axis] + halo] += bump
    np.moveaxis(beyond, axis, 0)[p[axis] + halo + 1] += bump
    w_at = run(at)
    w_beyond = run(beyond)
    assert w_at[p] != base, f"terrain at the declared halo ({halo} px) does not reach P"
    assert w_beyond[p] == base, f"terrain {halo + 1} px away reaches P: the halo is too short"
    tiled = run(at, block=block or p[axis] + 1)
    assert tiled[p] == w_at[p], "a window misses terrain at its halo's edge"
    np.testing.assert_array_equal(tiled, w_at)


# ----------------------------------------------------------------------- the horizon method
@pytest.mark.parametrize("algorithm, radius", [("exact", 17), ("exact", 40), ("pyramid", 12)])
def test_horizon_halo_is_tight(tmp_path, algorithm, radius):
    rows, cols = 21, 100
    z = np.full((rows, cols), 100.0)
    p = (10, 37)  # the first window is columns 0..37; the peak is `radius` columns beyond
    options = ["--method", "horizon", "--radius", f"{radius}px", "--horizon-algorithm",
               algorithm]
    halo = _declared_halo(tmp_path, z, MethodOptions(method="horizon", radius=f"{radius}px",
                                                     horizon_algorithm=algorithm))
    assert halo == (min(radius, cols), min(radius, rows))  # the halo read: within the raster
    _check_reach(tmp_path, z, p, halo[0], 500.0, "run", options)


def test_horizon_pyramid_halo_covers_its_far_cells(tmp_path):
    """Beyond its exact samples the pyramid reads cells around the ray: a peak at the radius
    but off the ray by up to a cell still counts. The declared halo covers it: tiled ==
    untiled with peaks on a window's far side at every distance up to the halo."""
    radius = 40
    rows, cols = 61, 160
    halo = _declared_halo(tmp_path, np.zeros((rows, cols)),
                          MethodOptions(method="horizon", radius=f"{radius}px"))
    z = np.full((rows, cols), 100.0)
    p = (30, 49)
    for d in range(radius - 8, halo[0] + 1):
        z[(30 + 7 * d) % rows, p[1] + d] += 300.0  # peaks at every distance, off the axis
    options = ["--method", "horizon", "--radius", f"{radius}px"]
    whole = _run(tmp_path, z, "run", options)
    np.testing.assert_array_equal(_run(tmp_path, z, "run", options, block=p[1] + 1), whole)


# ------------------------------------------------------------------- spline and multiscale
def _voided(piece: int, pieces: int = 10, first_void: int = 4, shift: int = 0):
    """Terrain in columns of pieces, pieces ``first_void`` .. ``first_void + 2`` void but
    for P, the last pixel of the first void piece (in the right half of its piece, so its
    patch uses the pivots of its piece and the next); the lattice's lines at columns
    ``shift`` mod ``piece``."""
    rows, cols = 3 * piece, pieces * piece
    y, x = np.mgrid[0:rows, 0:cols].astype(np.float64)
    z = 100.0 + 0.3 * x + 0.2 * y + 5.0 * np.sin(x / 3.0) * np.cos(y / 4.0)
    start = first_void * piece + shift
    z[:, start:start + 3 * piece] = NODATA
    p = (rows // 2, start + piece - 1)
    z[p] = 100.0 + 0.3 * p[1]
    return z, p


def test_spline_halo_is_tight(tmp_path):
    piece = 8
    z, p = _voided(piece)
    halo = _declared_halo(tmp_path, z, MethodOptions(method="spline", piece_size="8px"))
    assert halo == (3 * piece, 3 * piece)
    _check_reach(tmp_path, z, p, halo[0], 50.0, "run",
                 ["--method", "spline", "--piece-size", "8px"])


def test_spline_halo_is_tight_down_a_shifted_lattice(tmp_path):
    """The same down the columns, on a raster whose corner is 3 px west and 6 px south of the
    CRS origin: the global row and column of its first pixel (6 and -3) differ modulo the
    lattice, so rows and columns snap differently."""
    piece = 8
    shifted = from_origin(-10.0 * 3, -10.0 * 6, 10.0, 10.0)
    row0, col0 = global_origin(shifted)
    assert row0 % piece != col0 % piece
    z, p = _voided(piece, shift=-row0 % piece)  # the lattice's lines where the rows have them
    z, p = np.ascontiguousarray(z.T), (p[1], p[0])
    _check_reach(tmp_path, z, p, 3 * piece, 50.0, "run",
                 ["--method", "spline", "--piece-size", "8px"], down=True, transform=shifted)


def _voided_smooth(piece: int, pieces: int = 14, first_void: int = 4):
    """Terrain in columns of pieces for the multiscale method, whose smooth level (2 S) is the
    cubic B-spline of the pivots of the pieces of S, tapered (1, 2, 3, 2, 1) / 9: pieces
    k = ``first_void`` .. k + 4 void but for P, the last pixel of piece k, whose B-spline
    uses the pivots k - 1 .. k + 2. Pivots k + 2 and k + 3 are short of data (their tapered
    fits reach at most the ninth of piece k + 5: below the usable quarter of a piece), pivot
    k + 4 is usable (k + 5 at two ninths, k + 6 at one). Filling, two rounds: k + 3 from
    k + 4, then k + 2 from k + 3 (and k + 1, filled from k); the plane of k + 4 reads piece
    k + 6 to its last column, six pieces from P; no pivot P depends on reads piece k + 7."""
    rows, cols = 5 * piece, pieces * piece
    y, x = np.mgrid[0:rows, 0:cols].astype(np.float64)
    z = 100.0 + 0.3 * x + 0.2 * y + 5.0 * np.sin(x / 3.0) * np.cos(y / 4.0)
    start = first_void * piece
    z[:, start:start + 5 * piece] = NODATA
    p = (rows // 2, start + piece - 1)
    z[p] = 100.0 + 0.3 * p[1]
    return z, p


def test_multiscale_halo_is_tight(tmp_path):
    """The default method's reach is its declared halo, six pieces of S (its smooth level's
    B-spline two pivots away, two rounds of filling, the wide taper two pieces beside):
    terrain at the halo changes W(P), one pixel further not. A halo one pixel short or long
    fails (the read window, snapped out to the lattice, would hide a short one)."""
    scale = 8  # S: pieces of 8 px; the smooth level goes through their pivots
    z, p = _voided_smooth(scale)
    halo = _declared_halo(tmp_path, z, MethodOptions(piece_size=f"{scale}px"))
    assert halo[0] == halo[1] == 6 * scale
    _check_reach(tmp_path, z, p, halo[0], 50.0, "run", ["--piece-size", f"{scale}px"])


# --------------------------------------------------------------------- relief with shadows
def test_relief_shadow_reach_and_halo(tmp_path):
    """Light from the west at 20 degrees: a peak's shadow reaches exactly ``length`` pixels
    east (the sweep runs along the rows), one further it does not; the declared halo covers
    that with at most two pixels to spare, and tiled == untiled with the peak at the halo."""
    length = 30
    rows, cols = 21, 120
    z = np.full((rows, cols), 100.0)
    p = (10, 40 + length)
    options = ["--shadows", "--shadow-length", f"{length}px", "--light", "270,20",
               "--method", "horizon", "--radius", "2px"]
    halo = _declared_halo(tmp_path, z, MethodOptions(method="horizon", radius="2px"),
                          ReliefOptions(lights=("270,20",), shadows=True,
                                        shadow_length=f"{length}px"))
    assert length <= halo[0] <= length + 2
    base = _run(tmp_path, z, "relief", options)[p]
    at, beyond = z.copy(), z.copy()
    at[p[0], p[1] - length] += 1000.0  # west of P: P is in its shadow
    beyond[p[0], p[1] - length - 1] += 1000.0
    w_at = _run(tmp_path, at, "relief", options)
    assert w_at[p] < base
    assert _run(tmp_path, beyond, "relief", options)[p] == base
    # P on the first column of a window: the peak `length` px before the window's edge
    shaded = np.flatnonzero(w_at[p[0]] < base)
    assert shaded.max() == p[1]
    np.testing.assert_array_equal(_run(tmp_path, at, "relief", options, block=p[1]), w_at)
