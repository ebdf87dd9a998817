"""The command line through click's CliRunner (and a real process for interruption)."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest
import rasterio
from click.testing import CliRunner
from rasterio.transform import Affine

from obscurance.cli import main, rio_obscurance

from conftest import fractal_terrain, read, write_dem


def invoke(*args):
    return CliRunner().invoke(main, [str(a) for a in args])


def assert_clean_error(result, fragment):
    assert result.exit_code != 0
    assert "Traceback" not in result.output
    lines = [line for line in result.output.strip().splitlines() if line.strip()]
    assert any(fragment in line for line in lines), result.output
    assert lines[-1].startswith("Error") or "Usage" in result.output


def test_run_writes_output_and_report(tmp_path, dem_path):
    out = tmp_path / "o.tif"
    result = invoke("run", dem_path, out, "--jobs", "1")
    assert result.exit_code == 0, result.output
    assert "method: multiscale; pieces 32x32, 64x64 px (320 .. 640 m)" \
        in result.output
    assert "vertical unit: m" in result.output
    assert out.exists()


def test_quiet_prints_nothing(tmp_path, dem_path):
    result = invoke("run", dem_path, tmp_path / "o.tif", "-q", "-j", "1")
    assert result.exit_code == 0 and result.output == ""


def test_options_in_map_units(tmp_path, dem_path):
    result = invoke("run", dem_path, tmp_path / "o.tif", "--method", "spline",
                    "--piece-size", "500m", "--offset",
                    "-2m", "--decay", "0.05/m", "--dtype", "float32", "-j", "1",
                    "--co", "COMPRESS=LZW", "--block-size", "100")
    assert result.exit_code == 0, result.output
    assert "piece 50 x 50 px" in result.output and "decay k = 0.05 /m\n" in result.output
    assert "offset C = -2 m\n" in result.output  # metres: each value once
    data, profile = read(tmp_path / "o.tif")
    assert profile["dtype"] == "float32" and profile["nodata"] == -9999
    assert profile["compress"] == "lzw"


def test_unlabelled_vertical_unit_is_reported_as_assumed(tmp_path, terrain):
    src = write_dem(tmp_path / "in.tif", terrain)
    result = invoke("run", src, tmp_path / "o.tif", "-j", "1")
    assert "assumed" in result.output


@pytest.mark.parametrize("args,fragment", [
    (["--piece-size", "1px"], "at least 2 px"),
    (["--piece-size", "5000px"], "larger than the raster"),
    (["--piece-size", "12 furlongs"], "unknown unit"),
    (["--piece-size", "0.01deg"], "degrees need a geographic CRS"),
    (["--method", "spline", "--offset", "2px"], "unknown unit"),
    (["--method", "spline", "--decay", "0.1/parsec"], "unknown unit"),
    (["--method", "spline", "--decay", "-0.1/m"], "must not be negative"),
    (["--decay", "0.1/m"], "used by --method spline or horizon only"),
    (["--band", "3"], "band 3 out of range"),
    (["--co", "COMPRESS"], "NAME=VALUE"),
    (["--z-unit", "yards"], "Invalid value"),
    (["--memory-limit", "lots"], "memory size"),
    (["--jobs", "0"], "Invalid value"),
])
def test_bad_parameters(tmp_path, dem_path, args, fragment):
    result = invoke("run", dem_path, tmp_path / "o.tif", *args)
    assert_clean_error(result, fragment)
    assert not (tmp_path / "o.tif").exists()


def test_bad_inputs(tmp_path, terrain):
    out = tmp_path / "o.tif"
    assert_clean_error(invoke("run", tmp_path / "missing.tif", out), "no such file")
    junk = tmp_path / "junk.tif"
    junk.write_bytes(b"II*\x00 definitely not a tiff")
    assert_clean_error(invoke("run", junk, out), "not a raster")
    assert_clean_error(invoke("run", tmp_path, out), "is a folder")
    no_crs = write_dem(tmp_path / "nocrs.tif", terrain, crs=None)
    assert_clean_error(invoke("run", no_crs, out), "has no CRS")
    rotated = write_dem(tmp_path / "rot.tif", terrain,
                        transform=Affine(10, 0.5, 500000, 0.5, -10, 5200000))
    assert_clean_error(invoke("run", rotated, out), "rotated or sheared")
    if os.geteuid() != 0:  # root reads anything
        locked = write_dem(tmp_path / "locked.tif", terrain)
        locked.chmod(0)
        assert_clean_error(invoke("run", locked, out), "permission denied")


def test_output_safety(tmp_path, dem_path):
    out = tmp_path / "o.tif"
    out.write_bytes(b"keep me")
    assert_clean_error(invoke("run", dem_path, out, "-j", "1"), "exists (use --overwrite")
    assert out.read_bytes() == b"keep me"
    assert_clean_error(invoke("run", dem_path, tmp_path / "nope" / "o.tif"), "does not exist")
    result = invoke("run", dem_path, out, "-j", "1", "--overwrite", "-q")
    assert result.exit_code == 0
    with rasterio.open(out) as dst:
        assert dst.count == 1


def test_rio_plugin_is_the_same_command(tmp_path, dem_path):
    result = CliRunner().invoke(rio_obscurance, [str(dem_path), str(tmp_path / "r.tif"), "-j", "1", "-q"])
    assert result.exit_code == 0, result.output
    invoke("run", dem_path, tmp_path / "o.tif", "-j", "1", "-q")
    assert np.array_equal(read(tmp_path / "r.tif")[0], read(tmp_path / "o.tif")[0])


def test_rio_entry_point_registered():
    from importlib.metadata import entry_points

    names = [ep.name for ep in entry_points(group="rasterio.rio_plugins")]
    assert "obscurance" in names


def test_help_and_version(tmp_path, dem_path):
    """``--version`` and the version stamped into outputs are the installed package's.

    Catches: ``__version__`` drifting from pyproject's version (a release whose outputs and
    ``--version`` name the previous one), a help text that lost the options.
    """
    from importlib.metadata import version

    assert "--piece-size" in invoke("run", "--help").output
    installed = version("obscurance")
    assert invoke("--version").output == f"obscurance, version {installed}\n"
    out = tmp_path / "o.tif"
    assert invoke("run", dem_path, out, "--method", "spline", "-j", "1", "-q").exit_code == 0
    assert read(out)[1]["tags"]["OBSCURANCE_VERSION"] == installed


@pytest.mark.parametrize("sig, delay", [(signal.SIGINT, 0.0), (signal.SIGTERM, 0.3)],
                         ids=["SIGINT-starting", "SIGTERM-computing"])
def test_interrupted_run_leaves_no_output(tmp_path, sig, delay):
    """Each signal at one of two moments (both go through the same handler; the status for
    each is checked in tests/test_robustness.py)."""
    src = write_dem(tmp_path / "big.tif", fractal_terrain(1500, 1500, seed=5))
    out = tmp_path / "o.tif"
    out.write_bytes(b"old result")
    cmd = [sys.executable, "-m", "obscurance", "run", str(src), str(out), "--overwrite",
           "--block-size", "32", "--jobs", "2", "-q"]
    # A shell without job control starts background children with SIGINT ignored; a user's
    # terminal does not.
    proc = subprocess.Popen(cmd, stderr=subprocess.PIPE, text=True,
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    deadline = time.time() + 120
    while not any(p.name.endswith(".partial") for p in tmp_path.iterdir()):
        assert proc.poll() is None, proc.stderr.read()
        assert time.time() < deadline
        time.sleep(0.05)
    time.sleep(delay)  # 0: while the workers start; later: while they compute
    proc.send_signal(sig)
    stderr = proc.communicate(timeout=120)[1]
    assert proc.returncode != 0, stderr
    assert "Traceback" not in stderr, stderr
    assert out.read_bytes() == b"old result"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["big.tif", "o.tif"]


def test_engine_is_no_option(tmp_path, dem_path):
    """``--engine`` (one live choice, threads, in the unreleased 0.1) is gone: a usage error."""
    out = tmp_path / "o.tif"
    result = invoke("run", dem_path, out, "-q", "--engine", "threads")
    assert result.exit_code == 2, result.output
    # click words it "No such option '--engine'" or "No such option: --engine" (8.2)
    assert "No such option" in result.output and "--engine" in result.output
    assert not out.exists()


def test_report_gives_feet_values_in_metres_and_feet(tmp_path, dem_path):
    result = invoke("run", dem_path, tmp_path / "o.tif", "--method", "spline", "--z-unit", "ft",
                    "--offset", "-2m", "--decay", "0.05/m", "-j", "1")
    assert result.exit_code == 0, result.output
    # 2 m = 6.562 ft; 0.05 /m = 0.01524 /ft
    assert "offset C = -2 m = -6.562 ft\n" in result.output
    assert "decay k = 0.05 /m = 0.01524 /ft\n" in result.output
