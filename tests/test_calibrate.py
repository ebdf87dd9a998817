"""Calibration of the heuristics against the horizon integral, out of sample."""

from __future__ import annotations

import json

import numpy as np
import pytest
import rasterio
from click.testing import CliRunner

from obscurance.calibrate import (PIECE_FACTORS, CalibrationOptions, DemSample, calibrate,
                                  fit_multiscale_weights, fit_offset_decay, sample_dem,
                                  sample_windows, score)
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


def _run(tmp_path, src, name, *args):
    out = tmp_path / f"{name}.tif"
    done = CliRunner().invoke(main, ["run", str(src), str(out), "--dtype", "float32",
                                     "-j", "1", "-q", *args])
    assert done.exit_code == 0, done.output
    with rasterio.open(out) as dst:
        return dst.read(1, masked=True).filled(np.nan).astype(np.float64)


def test_calibrate_reports_what_the_commands_compute(tmp_path):
    """The defaults' r and MAE are those of ``obscurance run`` (multiscale and spline) against
    ``obscurance run --method horizon --horizon-algorithm exact`` (the reference by default)
    on the sample windows, recomputed here from the CLI's
    float32 outputs; the spline fit, given back to the CLI in metres, scores what is reported.

    Catches: r or MAE computed on the wrong pixels, the defaults' figures from the wrong
    method, C or k reported relative to something else than the piece on the ground, the
    piece factor relative to something else than S.
    """
    dems = [write_dem(tmp_path / f"dem{i}.tif", fractal_terrain(230, 260, seed=4 + i,
                                                                relief=250 + 100 * i), units="m")
            for i in range(2)]
    report = calibrate([str(p) for p in dems], CalibrationOptions(samples=2, window=128,
                                                                   max_pixels=1000))
    fit = report.spline_fit
    assert fit["piece_per_scale"] in PIECE_FACTORS
    for i, src in enumerate(dems):
        sampled = np.zeros((230, 260), bool)
        for w in sample_windows(260, 230, 2, 128):
            sampled[w.toslices()] = True
        target = _run(tmp_path, src, f"h{i}", "--method", "horizon",
                      "--horizon-algorithm", "exact")[sampled]

        def figures(w):
            got = w[sampled]
            return np.corrcoef(got, target)[0, 1], np.mean(np.abs(got - target))

        for method in ("multiscale", "spline"):
            r, mae = figures(_run(tmp_path, src, f"{method}{i}", "--method", method))
            assert report.defaults[method][i].pearson_r == pytest.approx(r, abs=1e-5)
            assert report.defaults[method][i].mean_abs_error == pytest.approx(mae, rel=1e-4)
        piece_px = round(32 * fit["piece_per_scale"])  # 10 m pixels: S = 320 m
        piece_m = piece_px * 10.0
        fitted = _run(tmp_path, src, f"fit{i}", "--method", "spline", "--piece-size",
                      f"{piece_px}px", "--offset", f"{fit['offset_per_piece'] * piece_m:.12f}m",
                      "--decay", f"{fit['decay_times_piece'] / piece_m:.12f}/m")
        r, mae = figures(fitted)
        assert report.in_sample["spline"][i].pearson_r == pytest.approx(r, abs=1e-4)


def test_leave_one_out_fits_on_the_others_only(tmp_path):
    """The out-of-sample score of a DEM is that of the weights fitted on the other DEMs
    alone. Catches: the held-out DEM left in the fit, the wrong DEM scored."""
    dems = [str(write_dem(tmp_path / f"d{i}.tif", fractal_terrain(160, 170, seed=10 + i,
                                                                  relief=150 + 120 * i)))
            for i in range(3)]
    options = CalibrationOptions(samples=1, window=96, max_pixels=500)
    everything = calibrate(dems, options)
    others = calibrate(dems[1:], options)
    held_out = sample_dem(dems[0], options)
    weights = np.asarray(others.multiscale_weights).ravel()
    expected = score(np.exp(-held_out.multiscale @ weights), held_out.target)
    got = everything.out_of_sample["multiscale"][0]
    assert got.pearson_r == pytest.approx(expected.pearson_r, abs=1e-9)
    assert got.mean_abs_error == pytest.approx(expected.mean_abs_error, rel=1e-9)
    assert everything.in_sample["multiscale"][0].mean_abs_error <= got.mean_abs_error + 1e-12
    folders = calibrate(dems, CalibrationOptions(samples=1, window=96, max_pixels=500,
                                                 leave_out="folder"))
    assert all(np.isnan(s.pearson_r) for s in folders.out_of_sample["multiscale"])


def test_weights_recovered_from_a_known_model():
    """Catches: the fit not weighting DEMs equally, weights' order scrambled, a bound lost."""
    rng = np.random.default_rng(3)
    truth = np.array([0.2, 1.5, 0.0, 0.05] * 2)
    samples = []
    for n in (5000, 800):
        x = rng.uniform(0, 0.3, (n, truth.size))
        y = np.exp(-x @ truth)
        samples.append(DemSample(path="x", group=str(n), scale_m=1.0, terms=truth.size, target=y,
                                 multiscale=x, spline=np.zeros((n, 4)), defaults={},
                                 fit_rows=np.arange(n)))
    got = fit_multiscale_weights(samples)
    assert np.allclose(got, truth, atol=1e-6)


def test_calibrate_cli(tmp_path):
    dems = [str(write_dem(tmp_path / f"dem{i}.tif", fractal_terrain(200, 210, seed=2 + i,
                                                                     relief=200)))
            for i in range(2)]
    result = CliRunner().invoke(main, ["calibrate", *dems, "--samples", "1", "--window", "40",
                                       "--json"])
    assert result.exit_code == 0, result.output
    data = json.loads(result.stdout)
    assert data["pixels"][0] > 0 and "out_of_sample:multiscale" in data["summary"]
    text = CliRunner().invoke(main, ["calibrate", *dems, "--samples", "1", "--window", "40"])
    assert text.exit_code == 0 and "out of sample: multiscale median r" in text.output


def test_calibrate_cli_bad_input(tmp_path):
    result = CliRunner().invoke(main, ["calibrate", str(tmp_path / "missing.tif")])
    assert result.exit_code == 1 and "no such file" in result.output


def test_calibrate_reference_algorithm(tmp_path):
    """``--horizon-algorithm`` chooses the reference: the exact march by default, the pyramid
    on request (different references give different out-of-sample figures); a bad value is a
    usage error, not a traceback."""
    dems = [str(write_dem(tmp_path / f"dem{i}.tif", fractal_terrain(200, 210, seed=7 + i,
                                                                     relief=300)))
            for i in range(2)]
    args = ["calibrate", *dems, "--samples", "1", "--window", "64", "--json"]
    runs = {}
    for algorithm in (None, "exact", "pyramid"):
        extra = ["--horizon-algorithm", algorithm] if algorithm else []
        result = CliRunner().invoke(main, args + extra)
        assert result.exit_code == 0, result.output
        runs[algorithm] = json.loads(result.stdout)["out_of_sample"]["multiscale"]
    assert runs[None] == runs["exact"] != runs["pyramid"]
    bad = CliRunner().invoke(main, args + ["--horizon-algorithm", "fast"])
    assert bad.exit_code == 2 and "Traceback" not in bad.output
