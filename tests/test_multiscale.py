"""The multiscale method: closed forms, the compiled kernels against the numpy reference,
tiling, inputs, CLI, and a DEM held out of the fit."""

from __future__ import annotations

import math

import numpy as np
import pytest
from click.testing import CliRunner
from rasterio.windows import Window

from obscurance import MethodOptions, WriteOptions, obscurance_file
from obscurance.cli import main
from obscurance.methods.multiscale import (DEFAULT_WEIGHTS, DIRECTIONS, DISTANCE,
                                           LEVEL_DIRECTIONS, NEAR_AXES_ONLY,
                                           MultiscaleParams, multiscale_halo,
                                           multiscale_lattice, multiscale_obscurance)
from obscurance.methods.tapered_planes import WIDE_TAPS, taper_variance
from obscurance.engine.tiling import crop_slices

from conftest import read, window_like_pipeline

#: Near steps, then per level: newly hidden share, depth, depth sine², tilt below, above.
WEIGHTS3 = ((1.1, 0.8, 0.6)
            + (0.5, 0.05, 2.0, 0.1, 0.03) + (0.4, 0.12, 1.0, 0.13, 0.09)
            + (0.3, 0.2, 0.5, 0.08, 0.05))
PARAMS = MultiscaleParams(base_x=3, base_y=2, levels=3, pixel_x=10.0, pixel_y=12.0,
                          near_x=(1, 2, 5), near_y=(1, 3, 4), weights=WEIGHTS3)
ENGINES = ("numba", "numpy")


@pytest.mark.parametrize("engine", ENGINES)
def test_planes_give_exactly_one(engine):
    """Every plane, level or tilted, gives W = 1: all depths and tilts are 0.

    Catches: a tilt measured against the horizontal instead of Ψ, ∇Φ or ∇Ψ in the wrong unit
    or axis (a tilted plane would darken), the coverage factor applied as 1 − c.
    """
    rows, cols = np.mgrid[0:97, 0:131].astype(np.float64)
    for plane in (np.full((97, 131), 250.0), 400.0 + 0.7 * cols - 1.3 * rows):
        w = multiscale_obscurance(plane, PARAMS, lattice_origin=(5, 11), engine=engine)
        assert np.all(w == np.float32(1.0))


def _paraboloid_w(a: float, b: float, params: MultiscaleParams) -> float:
    """Closed form in the interior of z = a x² + b y² (x, y in pixels).

    Near field: central differences are exact on a quadratic, so the neighbour at offset
    (ox, oy) px rises a ox² + b oy² above P's tangent plane, at a ground distance of
    |(ox pixel_x, oy pixel_y)|. Levels: the tapered least-squares plane of an nx × ny piece
    (and its neighbours, weighted (1, 2, 1) / 4 per axis) sits δ = a Var_w(u) + b Var_w(v)
    above the paraboloid at the piece's centre, with Var_w(u) = (nx² − 1)/12 + nx²/2 the
    weighted variance of the pixels' offsets, and has the paraboloid's slopes, so the Hermite surface through the pivots is the paraboloid lifted by
    δ (Hermite with zero twist reproduces a quadratic). A smooth level (the cubic B-spline of
    the pivots of the level before, tapered (1, 2, 3, 2, 1) / 9) lifts it by δ (that taper's
    variances) plus the B-spline's own variance, a n² / 3 + b n² / 3. L = δ everywhere inside, ∇L = 0 (no
    tilt), coverage 1, and tan β = δ / (DISTANCE × piece) in every direction. Each distance
    adds what it hides above the nearer ones (a running maximum of sin² per direction).
    """
    def sine2(t: float) -> float:
        t = max(t, 0.0)
        return t * t / (1.0 + t * t)

    near = len(params.near_x)
    gains = [0.0] * params.terms()
    hidden = [0.0] * len(DIRECTIONS)
    for j, (sx, sy) in enumerate(zip(params.near_x, params.near_y)):
        looks = [k for k, (d_row, d_col) in enumerate(DIRECTIONS)
                 if j >= NEAR_AXES_ONLY or d_row == 0 or d_col == 0]
        for k in looks:
            d_row, d_col = DIRECTIONS[k]
            if d_row and d_col:  # diagonals at the step over √2, as far as the axes
                ox, oy = d_col * max(1, round(sx / math.sqrt(2))), d_row * max(1, round(sy / math.sqrt(2)))
            else:
                ox, oy = d_col * sx, d_row * sy
            share = max(sine2((a * ox * ox + b * oy * oy)
                              / math.hypot(ox * params.pixel_x, oy * params.pixel_y)), hidden[k])
            gains[j] += (share - hidden[k]) / len(looks)
            hidden[k] = share
    for level, size in enumerate(params.piece_sizes()):
        piece = params.pieces()[params.lattice_of(level)]
        if params.is_smooth(level):
            # the cubic B-spline of samples of a quadratic lifts it by its variance, n² / 3
            delta = (a * (taper_variance(piece.piece_x, WIDE_TAPS) + piece.piece_x ** 2 / 3.0)
                     + b * (taper_variance(piece.piece_y, WIDE_TAPS) + piece.piece_y ** 2 / 3.0))
        else:
            delta = a * taper_variance(piece.piece_x) + b * taper_variance(piece.piece_y)
        first = near + 5 * level
        for k in LEVEL_DIRECTIONS:
            share = max(sine2(delta / (DISTANCE * size)), hidden[k])
            gains[first] += (share - hidden[k]) / len(LEVEL_DIRECTIONS)
            hidden[k] = share
        d = max(delta, 0.0) / size
        gains[first + 1] = d
        gains[first + 2] = d * d / (1 + d * d)
    return math.exp(-sum(w * g for w, g in zip(params.weights, gains)))


@pytest.mark.parametrize("engine", ENGINES)
@pytest.mark.parametrize("a, b", [(0.02, 0.035), (0.3, 0.1), (-0.05, -0.02)])
def test_paraboloid_interior_closed_form(engine, a, b):
    """A bowl gives the closed-form W in the interior; a dome gives exactly 1.

    Catches: bilinear instead of bicubic Hermite interpolation (L would vary and ∇L ≠ 0), a
    half-pixel shift of the pivots, depths not divided by each level's own piece, the sine
    term's 1 + D² lost, the weights of one level applied to another, near steps along the
    wrong axis or measured against the horizontal instead of the tangent plane, shares summed
    instead of raised to the running maximum, a level seen at the wrong distance.
    """
    rows, cols = np.mgrid[0:150, 0:170].astype(np.float64)
    dem = a * (cols - 80.3) ** 2 + b * (rows - 70.1) ** 2
    w = multiscale_obscurance(dem, PARAMS, lattice_origin=(0, 0), engine=engine)
    largest = PARAMS.pieces()[-1]
    inner = w[3 * largest.piece_y:-3 * largest.piece_y, 3 * largest.piece_x:-3 * largest.piece_x]
    expected = _paraboloid_w(a, b, PARAMS)
    assert inner.size > 500
    assert np.allclose(inner, expected, rtol=0, atol=2e-6)
    if a < 0:
        assert expected == 1.0 and np.all(inner == np.float32(1.0))
    else:
        assert expected < 0.999


def test_fused_kernel_matches_numpy_reference(terrain):
    """The compiled path (moment sums aggregated level to level, one fused evaluation) and
    the plain numpy reference (each level's planes fitted from the pixels) agree to rounding,
    with voids, on and off the lattice.

    Catches: a wrong shift when moments move to the parent's centre, children of the wrong
    parent, Ψ's gradient from the wrong Hermite derivative, one-sided ∇Φ next to voids.
    """
    dem = terrain.astype(np.float32)
    dem[40:52, 60:90] = np.nan
    valid = np.ones(dem.shape, bool)
    valid[100:130, 10:14] = False
    for origin in ((0, 0), (7, 13)):
        a = multiscale_obscurance(dem, PARAMS, valid=valid, lattice_origin=origin)
        b = multiscale_obscurance(dem, PARAMS, valid=valid, lattice_origin=origin,
                                  engine="numpy")
        assert np.array_equal(np.isnan(a), np.isnan(b))
        assert np.nanmax(np.abs(a - b)) < 1e-5
        assert np.nanmin(a) < 0.95  # the terrain is not trivially open


def test_pit_darker_than_ridge_and_edges_open():
    """A pit is dark, the same shape as a ridge is nearly open; beyond the raster's edge
    there is nothing to occlude, so a pit cut by the edge is lighter than a whole one."""
    rows, cols = np.mgrid[-60:60, -60:60].astype(np.float64)
    bump = 40.0 * np.exp(-(rows ** 2 + cols ** 2) / (2 * 12.0 ** 2))
    params = MultiscaleParams(base_x=3, base_y=3, levels=3, pixel_x=1.0, pixel_y=1.0,
                              near_x=(1, 2, 4), near_y=(1, 2, 4), weights=WEIGHTS3)
    pit = multiscale_obscurance(100.0 - bump, params)
    ridge = multiscale_obscurance(100.0 + bump, params)
    assert pit[60, 60] < ridge[60, 60] - 0.05
    assert ridge[60, 60] > 0.97 and np.all((pit > 0) & (pit <= 1))
    half = multiscale_obscurance((100.0 - bump)[:, 60:], params)
    assert half[60, 0] > pit[60, 60]


def test_inputs_unmodified(terrain):
    dem = terrain.copy()
    dem[5:9, 5:9] = np.nan
    valid = np.ones(dem.shape, bool)
    valid[30:40, 50:60] = False
    before, before_valid = dem.copy(), valid.copy()
    w = multiscale_obscurance(dem, PARAMS, valid=valid)
    assert np.array_equal(dem, before, equal_nan=True) and np.array_equal(valid, before_valid)
    assert np.array_equal(np.isnan(w), np.isnan(dem) | ~valid)


@pytest.mark.parametrize("origin", [(0, 0), (7, 13)])
def test_windows_equal_whole_array(terrain, origin):
    dem = terrain.copy()
    dem[40:52, 60:90] = np.nan  # a void
    whole = multiscale_obscurance(dem, PARAMS, lattice_origin=origin)
    rows, cols = dem.shape
    halo, lattice = multiscale_halo(PARAMS), multiscale_lattice(PARAMS)
    assert lattice == (6, 4) and halo == (36, 24)  # level 2: six of its lattice's (6, 4) pieces
    for window in (Window(0, 0, 37, 29), Window(100, 61, 53, 71), Window(290, 180, 27, 23),
                   Window(5, 190, 300, 13)):
        sub, src, lat = window_like_pipeline(dem, window, halo, lattice, origin)
        part = multiscale_obscurance(sub, PARAMS, lattice_origin=lat,
                                     crop=crop_slices(window, src))
        expected = whole[crop_slices(window, Window(0, 0, cols, rows))]
        assert np.array_equal(part, expected, equal_nan=True)


def test_bad_weights_and_steps_refused():
    for weights in (WEIGHTS3[:-1], (-1.0,) + WEIGHTS3[1:], (np.nan,) + WEIGHTS3[1:]):
        with pytest.raises(ValueError):
            MultiscaleParams(3, 3, 3, 1.0, 1.0, near_x=(1, 2, 4), near_y=(1, 2, 4),
                             weights=weights)
    for near_x, near_y in (((1, 2), (1, 2, 4)), ((0, 2, 4), (1, 2, 4)), ((1.5, 2, 4), (1, 2, 4))):
        with pytest.raises(ValueError):
            MultiscaleParams(3, 3, 3, 1.0, 1.0, near_x=near_x, near_y=near_y, weights=WEIGHTS3)


def test_block_size_and_jobs_do_not_change_output(tmp_path, dem_path):
    method = MethodOptions(method="multiscale", piece_size="90px")

    def run(name, **write):
        out = tmp_path / name
        obscurance_file(str(dem_path), str(out), method, WriteOptions(dtype="float32", **write))
        return read(out)

    reference, profile = run("ref.tif", jobs=1)
    assert profile["tags"]["OBSCURANCE_METHOD"] == "multiscale"
    assert profile["tags"]["OBSCURANCE_PIECE_PX"] == "90x90,180x180"
    assert profile["tags"]["OBSCURANCE_NEAR_PX"] == "6x6,11x11,22x22"
    for block, jobs in [(64, 1), (37, 2), (203, 1)]:
        got, _ = run(f"b{block}j{jobs}.tif", block_size=block, jobs=jobs)
        assert np.array_equal(got, reference), (block, jobs)


def test_default_method_is_multiscale(tmp_path, dem_path):
    out = tmp_path / "o.tif"
    result = CliRunner().invoke(main, ["run", str(dem_path), str(out)])
    assert result.exit_code == 0, result.output
    data, profile = read(out)
    assert profile["tags"]["OBSCURANCE_METHOD"] == "multiscale"
    assert profile["tags"]["OBSCURANCE_WEIGHTS"] == ",".join(f"{w:.6g}" for w in DEFAULT_WEIGHTS)
    assert "obscurance tone" in profile["tags"]["OBSCURANCE_BYTE_ENCODING"]
    valid = data[data > 0]
    assert valid.max() - valid.min() > 100
    bad = CliRunner().invoke(main, ["run", str(dem_path), str(tmp_path / "p.tif"),
                                    "--offset", "1m"])
    assert bad.exit_code != 0 and "--offset" in bad.output and "--method spline" in bad.output


def test_held_out_dem(shared_dems):
    """Weights fitted on the other real DEMs, scored on one left out (sf_south, 30 m in feet):
    the out-of-sample r against the horizon integral (measured 0.93 on these samples) and a
    wide margin over the paper's single-scale heuristic fitted the same way."""
    from obscurance.calibrate import CalibrationOptions, calibrate

    dems = [shared_dems / "sf_south_usgs24k_ft_converted.tif",
            shared_dems / "slo_ptuj_lidar1m_1000.tif", shared_dems / "N44W072.hgt"]
    report = calibrate([str(p) for p in dems], CalibrationOptions(samples=1, window=192,
                                                                   max_pixels=1000))
    held_out = report.out_of_sample["multiscale"][0].pearson_r
    assert held_out > 0.88
    assert held_out > report.out_of_sample["spline"][0].pearson_r + 0.1
