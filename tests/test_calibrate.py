"""Calibration of the spline method against the horizon method."""

from __future__ import annotations

import json

import numpy as np
import pytest
import rasterio
from click.testing import CliRunner

from obscurance.calibrate import CalibrationOptions, calibrate_dem, fit_offset_decay, sample_windows
from obscurance.cli import main

from conftest import fractal_terrain, write_dem


def test_fit_recovers_known_offset_and_decay():
    rng = np.random.default_rng(0)
    depth = rng.normal(0, 2, 20000)
    target = np.exp(-0.7 * np.maximum(depth - 0.5, 0))
    c, k, sse = fit_offset_decay(depth, target)
    assert c == pytest.approx(0.5, abs=1e-3) and k == pytest.approx(0.7, rel=1e-3)
    assert sse < 1e-8


def test_sample_windows_inside_and_distinct():
    windows = sample_windows(1000, 700, 4, 384)
    assert len(windows) == 4
    for w in windows:
        assert w.col_off >= 0 and w.col_off + w.width <= 1000
        assert w.row_off >= 0 and w.row_off + w.height <= 700
    assert len(sample_windows(100, 100, 4, 384)) == 1


def test_calibrate_dem_reports_what_the_commands_compute(tmp_path):
    """The reported r and MAE are those of ``obscurance run`` with the reported parameters
    (and with the defaults) against ``obscurance run --method horizon``, on the sample
    windows: recomputed here from the CLI's float32 outputs, not from calibrate's arrays.

    Catches: r or MAE computed on the wrong pixels or arrays, C, k or the piece reported in
    another unit than the one stated (per pixel, per foot, in pixels), the best candidate
    reported with another candidate's figures, the defaults' figures from the wrong method.
    """
    src = write_dem(tmp_path / "dem.tif", fractal_terrain(260, 300, seed=4, relief=300), units="m")
    result = calibrate_dem(str(src), CalibrationOptions(samples=2, window=128))
    assert len(result.candidates) == 6
    assert set(result.methods) == {"spline", "multiscale"}
    assert result.mean_abs_error <= min(c["mean_abs_error"] for c in result.candidates) + 1e-12
    assert result.mean_abs_error < result.default_mean_abs_error

    def run(name, *args):
        out = tmp_path / f"{name}.tif"
        done = CliRunner().invoke(main, ["run", str(src), str(out), "--dtype", "float32",
                                         "-j", "1", "-q", *args])
        assert done.exit_code == 0, done.output
        with rasterio.open(out) as dst:
            return dst.read(1, masked=True).filled(np.nan).astype(np.float64)

    nx, ny = result.piece_px
    assert nx == ny and result.piece_m == pytest.approx(nx * 10.0)
    horizon = run("horizon", "--method", "horizon")
    fitted = run("fitted", "--method", "spline", "--piece-size", f"{nx}px",
                 "--offset", f"{result.offset_m:.12f}m", "--decay", f"{result.decay_per_m:.12f}/m")
    default_spline = run("spline", "--method", "spline")
    default_multiscale = run("multiscale", "--method", "multiscale")
    sampled = np.zeros(horizon.shape, bool)
    for w in sample_windows(300, 260, 2, 128):
        sampled[w.toslices()] = True
    target = horizon[sampled]

    def figures(w):
        got = w[sampled]
        return np.corrcoef(got, target)[0, 1], np.mean(np.abs(got - target))

    r, mae = figures(fitted)
    assert result.pearson_r == pytest.approx(r, abs=1e-5)
    assert result.mean_abs_error == pytest.approx(mae, rel=1e-4)
    for i, candidate in enumerate(result.candidates):
        cx, cy = candidate["piece_px"]
        w = run(f"candidate{i}", "--method", "spline", "--piece-size", f"{cx}px",
                "--offset", f"{candidate['offset_m']:.12f}m",
                "--decay", f"{candidate['decay_per_m']:.12f}/m")
        r, mae = figures(w)
        assert candidate["pearson_r"] == pytest.approx(r, abs=1e-5), candidate
        assert candidate["mean_abs_error"] == pytest.approx(mae, rel=1e-4), candidate
    r, mae = figures(default_spline)
    assert result.default_pearson_r == pytest.approx(r, abs=1e-5)
    assert result.default_mean_abs_error == pytest.approx(mae, rel=1e-4)
    assert result.methods["spline"]["pearson_r"] == pytest.approx(r, abs=1e-5)
    assert result.methods["spline"]["mean_abs_error"] == pytest.approx(mae, rel=1e-4)
    r, mae = figures(default_multiscale)
    assert result.methods["multiscale"]["pearson_r"] == pytest.approx(r, abs=1e-5)
    assert result.methods["multiscale"]["mean_abs_error"] == pytest.approx(mae, rel=1e-4)


def test_calibrate_cli_json(tmp_path):
    src = write_dem(tmp_path / "dem.tif", fractal_terrain(200, 210, seed=2, relief=200))
    result = CliRunner().invoke(main, ["calibrate", str(src), "--samples", "1", "--window", "96",
                                       "--json"])
    assert result.exit_code == 0, result.output
    data = json.loads(result.stdout)
    assert data["dems"][0]["pixels"] > 0 and "decay_times_scale" in data["summary"]


def test_calibrate_cli_bad_input(tmp_path):
    result = CliRunner().invoke(main, ["calibrate", str(tmp_path / "missing.tif")])
    assert result.exit_code == 1 and "no such file" in result.output
