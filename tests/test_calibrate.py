"""Calibration of the spline method against the horizon method."""

from __future__ import annotations

import json

import numpy as np
import pytest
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


def test_calibrate_dem_reports_a_fit(tmp_path):
    src = write_dem(tmp_path / "dem.tif", fractal_terrain(260, 300, seed=4, relief=300), units="m")
    result = calibrate_dem(str(src), CalibrationOptions(samples=2, window=128))
    assert 0 < result.pearson_r <= 1 and result.mean_abs_error < result.default_mean_abs_error
    assert result.piece_m > 0 and result.decay_per_m > 0
    assert len(result.candidates) == 6
    assert set(result.methods) == {"spline", "multiscale"}
    assert 0 < result.multiscale["pearson_r"] <= 1 and result.multiscale["tilt_weight"] > 0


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
