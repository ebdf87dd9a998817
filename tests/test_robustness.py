"""Nothing a user types destroys data, exhausts the machine or ends in a traceback (issue 11).

Each case runs the command line as a user does: a subprocess (``python -m obscurance``); the
helpers that run it are in ``conftest.py``. What bounds the work by the raster (halos clamped,
windows within the memory limit) is in ``test_bounded.py``.
"""

from __future__ import annotations

import os
import resource
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import rasterio
from rasterio.transform import from_origin

from conftest import (assert_one_line_error, digest, fractal_terrain, leftovers, obscurance,
                      obscurance_all, read_band, write_dem)


# ---------------------------------------------------------------- data loss
@pytest.mark.parametrize("command", ["run", "relief"])
def test_the_input_is_never_an_output(tmp_path, small_dem, command):
    before = digest(small_dem)
    link = tmp_path / "link.tif"
    link.symlink_to(small_dem)
    hard = tmp_path / "hard.tif"
    os.link(small_dem, hard)
    spellings = [str(small_dem), "dem.tif", "./dem.tif", f"../{tmp_path.name}/dem.tif",
                 str(link), str(hard)]
    *procs, preview = obscurance_all(
        *([command, "dem.tif", output, "--overwrite"] for output in spellings),
        [command, "dem.tif", "out.tif", "--overwrite", "--preview", "./dem.tif"], cwd=tmp_path)
    for output, proc in zip(spellings, procs):
        assert_one_line_error(proc, 1, "would replace the input")
    assert preview.returncode == 2 and "Traceback" not in preview.stderr
    assert digest(small_dem) == before
    assert not (tmp_path / "out.tif").exists()
    assert leftovers(tmp_path) == []


def test_a_qml_onto_an_input_is_refused(tmp_path, small_dem):
    style_named = tmp_path / "out.qml"  # an input whose name the style would take
    shutil.copy(small_dem, style_named)
    before = digest(style_named)
    proc = obscurance("run", style_named, tmp_path / "out.tif", "--qml", "--overwrite")
    assert_one_line_error(proc, 1, "QML style would replace the input")
    assert digest(style_named) == before


# ---------------------------------------------------------------- signals
@pytest.mark.parametrize("command,sig,status", [
    ("run", signal.SIGINT, 130), ("run", signal.SIGTERM, 143), ("relief", signal.SIGTERM, 143),
])
def test_a_signal_stops_a_long_kernel_within_two_seconds(tmp_path, command, sig, status):
    dem = write_dem(tmp_path / "dem.tif", fractal_terrain(1600, 1600, seed=6))
    out = tmp_path / "o.tif"
    args = [sys.executable, "-m", "obscurance", command, str(dem), str(out), "--method",
            "horizon", "--directions", "1024", "--jobs", "1"]
    # (the horizon method's far field at the raster's diagonal: 7 levels, 112 B/px, over the
    # default 128 MB for 1600 x 1600 px)
    args += (["--radius", "1e9m", "--block-size", "2048", "--memory-limit", "512MB"]
             if command == "run" else
             ["--radius", "200", "--block-size", "512", "--memory-limit", "512MB"])
    proc = subprocess.Popen(args, stderr=subprocess.PIPE, text=True,
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    line = ""
    while "windows of" not in line:  # the plan is printed: the kernel starts now
        line = proc.stderr.readline()
        assert line or proc.poll() is None, "exited before computing"
    time.sleep(1.5)
    assert proc.poll() is None, "finished before the signal: make the run longer"
    sent = time.monotonic()
    proc.send_signal(sig)
    stderr = proc.communicate(timeout=60)[1]
    elapsed = time.monotonic() - sent
    assert proc.returncode == status, stderr
    assert elapsed < 2.0, f"stopped {elapsed:.2f} s after the signal"
    assert "Traceback" not in stderr
    assert sorted(p.name for p in tmp_path.iterdir()) == ["dem.tif"]


# ---------------------------------------------------------------- batch: an unreadable tile
def _tiles(folder: Path, rows: int = 3, cols: int = 3, size: int = 100) -> list[Path]:
    folder.mkdir()
    z = fractal_terrain(rows * size, cols * size, seed=8, relief=150.0)
    paths = []
    for i in range(rows):
        for j in range(cols):
            t = from_origin(500000.0 + j * size * 10, 5200000.0 - i * size * 10, 10.0, 10.0)
            paths.append(write_dem(folder / f"t{i}{j}.tif",
                                   z[i * size:(i + 1) * size, j * size:(j + 1) * size],
                                   transform=t, tiled=True, blockxsize=16, blockysize=16,
                                   compress="deflate"))
    return paths


def _damage(path: Path, how: str) -> None:
    data = bytearray(path.read_bytes())
    if how == "truncate":  # a truncated download: header intact, the last blocks missing
        path.write_bytes(bytes(data[:len(data) * 2 // 3]))
        return
    with rasterio.open(path) as src:  # garbage inside one block, found only when decoded
        offset = int(src.get_tag_item("BLOCK_OFFSET_3_5", "TIFF", bidx=1))
        size = int(src.get_tag_item("BLOCK_SIZE_3_5", "TIFF", bidx=1))
    data[offset:offset + size] = bytes(range(256)) * (size // 256) + bytes(size % 256)
    path.write_bytes(bytes(data))


@pytest.fixture(scope="module")
def without_the_middle_tile(tmp_path_factory) -> Path:
    """The outputs of ``batch`` on the 3 x 3 tiles of :func:`_tiles` without the middle one
    (the reference of an unreadable middle tile)."""
    folder = tmp_path_factory.mktemp("without_the_middle_tile")
    paths = _tiles(folder / "in")
    alone = obscurance("batch", *paths[:4], *paths[5:], "-o", folder / "ref", "--jobs", "1",
                       "--method", "horizon", "--radius", "40")
    assert alone.returncode == 0, alone.stderr
    return folder / "ref"


@pytest.mark.parametrize("how", ["truncate", "corrupt"])
def test_an_unreadable_tile_is_a_gap(tmp_path, how, without_the_middle_tile):
    paths = _tiles(tmp_path / "in")
    bad = paths[4]  # the middle tile: every other tile is its neighbour
    _damage(bad, how)
    proc = obscurance("batch", *paths, "-o", tmp_path / "out", "--jobs", "2",
                      "--block-size", "64", "--method", "horizon", "--radius", "40")
    assert proc.returncode == 1, proc.stderr
    assert "Traceback" not in proc.stderr
    assert f"failed: {bad}" in proc.stderr and ("truncated" in proc.stderr
                                               or "cannot read" in proc.stderr), proc.stderr
    assert "8 written, 0 skipped, 1 failed" in proc.stderr, proc.stderr
    others = [p for p in paths if p != bad]
    for path in others:
        name = path.stem + "_obscurance.tif"
        assert np.array_equal(read_band(tmp_path / "out" / name),
                              read_band(without_the_middle_tile / name)), name
    assert not (tmp_path / "out" / (bad.stem + "_obscurance.tif")).exists()
    assert leftovers(tmp_path) == []


def test_a_truncated_input_names_the_file_and_block(tmp_path):
    [path] = _tiles(tmp_path / "in", 1, 1, 200)
    _damage(path, "truncate")
    proc = obscurance("run", path, tmp_path / "o.tif")
    assert_one_line_error(proc, 1, str(path), "block (row", "offset")


# ---------------------------------------------------------------- tracebacks and exit codes
BAD_VALUES = [
    (["--piece-size", "1e309"], "--piece-size"), (["--offset", "1e309m"], "--offset"),
    (["--decay", "1e309"], "--decay"), (["--decay", "abc"], "--decay"),
    (["--decay", "-0.5"], "--decay"), (["--piece-size", "abc"], "--piece-size"),
    (["--method", "horizon", "--radius", "1e309"], "--radius"),
    (["--method", "horizon", "--radius", "nan"], "--radius"),
    (["--piece-size", "inf"], "--piece-size"), (["--nodata", "abc"], "--nodata"),
    (["--memory-limit", "0"], "--memory-limit"), (["--memory-limit", "1KB"], "--memory-limit"),
    (["--memory-limit", "1e309GB"], "--memory-limit"),
    (["--co", "COMPRESS=FOO"], "--co"), (["--co", "ZLEVEL=99"], "--co"),
    (["--band", "7"], "--band"), (["--directions", "100000"], "--directions"),
    (["--dtype", "int16"], "--dtype"),
]


BAD_RELIEF_VALUES = [
    (["--ambient", "nan"], "--ambient"), (["--diffuse", "inf"], "--diffuse"),
    (["--light", "315,1e309"], "--light"), (["--shadows", "--shadow-length", "-5m"],
                                            "--shadow-length"),
]


@pytest.fixture(scope="module")
def bad_value_runs(tmp_path_factory) -> dict:
    """Each bad value's command, run side by side: {(command, args): (process, output)}."""
    folder = tmp_path_factory.mktemp("bad_values")
    dem = write_dem(folder / "dem.tif", fractal_terrain(90, 120, seed=3, relief=300.0),
                    nodata=-9999.0, units="m")
    cases = [("run", tuple(args)) for args, _ in BAD_VALUES]
    cases += [("relief", tuple(args)) for args, _ in BAD_RELIEF_VALUES]
    outputs = [folder / f"o{i}.tif" for i in range(len(cases))]
    procs = obscurance_all(*([command, dem, out, *args]
                             for (command, args), out in zip(cases, outputs)))
    return {case: (proc, out) for case, proc, out in zip(cases, procs, outputs)}


@pytest.mark.parametrize("args,option", BAD_VALUES, ids=[" ".join(a) for a, _ in BAD_VALUES])
def test_a_bad_option_value_is_a_usage_error(bad_value_runs, args, option):
    proc, out = bad_value_runs["run", tuple(args)]
    assert_one_line_error(proc, 2, option)
    assert not out.exists()


@pytest.mark.parametrize("args,option", BAD_RELIEF_VALUES)
def test_a_bad_relief_value_is_a_usage_error(bad_value_runs, args, option):
    proc, _ = bad_value_runs["relief", tuple(args)]
    assert_one_line_error(proc, 2, option)


def test_an_output_extension_gdal_would_not_write_is_refused(tmp_path, small_dem):
    png, jpg = obscurance_all(["run", small_dem, tmp_path / "out.png"],
                              ["run", small_dem, tmp_path / "out.tif", "--preview",
                               tmp_path / "p.jpg"])
    assert_one_line_error(png, 2, "out.tif", "--preview")
    assert_one_line_error(jpg, 2, "--preview")
    assert list(tmp_path.glob("out*")) == []


def _limit_file_size(limit: int):
    def apply() -> None:
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)  # writes past the limit fail (EFBIG)
        resource.setrlimit(resource.RLIMIT_FSIZE, (limit, limit))
    return apply


@pytest.mark.parametrize("options,limit", [
    (["--dtype", "float32", "--co", "COMPRESS=NONE"], 300_000),  # the write fails
    ([], 200_000),  # GDAL's compression threads fail, and closing succeeds: blocks missing
    ([], 0),  # nothing at all can be written, not even the header
], ids=["uncompressed", "compressed", "nothing"])
def test_a_full_disk_is_a_one_line_error_and_keeps_the_old_output(tmp_path, options, limit):
    dem = write_dem(tmp_path / "dem.tif", fractal_terrain(800, 800, seed=2))
    out = tmp_path / "o.tif"
    out.write_bytes(b"the previous result")
    proc = obscurance("run", dem, out, "--overwrite", *options,
                      preexec_fn=_limit_file_size(limit))
    assert_one_line_error(proc, 1, str(out), "cannot write")
    assert out.read_bytes() == b"the previous result"
    assert leftovers(tmp_path) == []


def test_a_side_output_that_cannot_be_written_is_a_one_line_error(tmp_path, small_dem):
    """The QGIS style and the preview, written after the output, fail as it does."""
    sides = {"--qml": tmp_path / "o.qml", "--preview": tmp_path / "p.png"}
    for path in sides.values():
        path.write_bytes(b"immutable")
        if subprocess.run(["chattr", "+i", str(path)], capture_output=True).returncode != 0:
            pytest.skip("chattr +i is not available here")
    try:
        qml, preview = obscurance_all(
            ["run", small_dem, tmp_path / "o.tif", "--overwrite", "--qml"],
            ["run", small_dem, tmp_path / "q.tif", "--overwrite", "--preview", sides["--preview"]])
        assert_one_line_error(qml, 1, str(sides["--qml"]), "cannot write")
        assert_one_line_error(preview, 1, str(sides["--preview"]), "cannot write")
        assert all(path.read_bytes() == b"immutable" for path in sides.values())
        assert leftovers(tmp_path) == []
    finally:
        for path in sides.values():
            subprocess.run(["chattr", "-i", str(path)])


def test_an_output_that_cannot_be_replaced_is_a_one_line_error(tmp_path, small_dem):
    out = tmp_path / "o.tif"
    out.write_bytes(b"immutable")
    if subprocess.run(["chattr", "+i", str(out)], capture_output=True).returncode != 0:
        pytest.skip("chattr +i is not available here")
    try:
        proc = obscurance("run", small_dem, out, "--overwrite")
        assert_one_line_error(proc, 1, str(out), "cannot replace")
        assert out.read_bytes() == b"immutable"
        assert leftovers(tmp_path) == []
    finally:
        subprocess.run(["chattr", "-i", str(out)])


# ---------------------------------------------------------------- API and help texts
def test_the_api_raises_obscurance_errors(tmp_path, small_dem):
    from obscurance import MethodOptions, WriteOptions, obscurance_file
    from obscurance.errors import ObscuranceError

    with pytest.raises(ObscuranceError, match="dtype"):
        obscurance_file(str(small_dem), str(tmp_path / "o.tif"), MethodOptions(),
                        WriteOptions(dtype="int16"))
    (tmp_path / "o.tif").write_bytes(b"x")
    with pytest.raises(ObscuranceError, match=r"WriteOptions\(overwrite=True\)"):
        obscurance_file(str(small_dem), str(tmp_path / "o.tif"))


def test_elevation_range_applies_the_band_scale_and_offset(tmp_path):
    from obscurance.io.reading import describe_dem
    from obscurance.io.mosaic import elevation_range

    raw = np.array([[0, 100], [50, 200]], dtype=np.int16)
    path = write_dem(tmp_path / "scaled.tif", raw)
    with rasterio.open(path, "r+") as dst:
        dst.scales, dst.offsets = (0.5,), (1000.0,)
    assert elevation_range(describe_dem(str(path))) == pytest.approx(100.0)


def test_batch_vrt_carries_band_statistics(tmp_path):
    paths = _tiles(tmp_path / "in", 1, 2, 60)
    vrt = tmp_path / "out" / "tiles.vrt"
    proc = obscurance("batch", *paths, "-o", tmp_path / "out", "--vrt", vrt)
    assert proc.returncode == 0, proc.stderr
    with rasterio.open(vrt) as src:
        tags = src.tags(1)
        data = src.read(1, masked=True)
    assert float(tags["STATISTICS_MINIMUM"]) == data.min()
    assert float(tags["STATISTICS_MAXIMUM"]) == data.max()
    assert float(tags["STATISTICS_MEAN"]) == pytest.approx(float(data.mean()), rel=1e-6)


def test_batch_help_says_what_scheduler_replaces():
    proc = obscurance("batch", "--help")
    assert "instead of local workers" in " ".join(proc.stdout.split())
    assert "local processes" not in proc.stdout


# ---------------------------------------------------------------- property: any value
_NUMBERS = ["0", "-0", "1", "-1", "1e-300", "1e-30", "0.5", "2", "7", "31", "1e3", "1e6",
            "1e12", "1e308", "1e309", "-1e309", "inf", "-inf", "nan", "abc", "", "1e", "0x10"]


def _number(rng: np.random.Generator) -> str:
    if rng.random() < 0.6:
        return str(rng.choice(_NUMBERS))
    value = 10 ** rng.uniform(-8, 14) * rng.choice([1, 1, 1, -1])
    return f"{value:.6g}"


def _option_values(rng: np.random.Generator) -> dict[str, callable]:
    unit = lambda *units: str(rng.choice(units))  # noqa: E731
    return {
        "--piece-size": lambda: _number(rng) + unit("", "px", "m", "km", "ft"),
        "--offset": lambda: _number(rng) + unit("", "m", "ft"),
        "--decay": lambda: _number(rng) + unit("", "/m", "/ft"),
        "--radius": lambda: _number(rng) + unit("", "px", "m", "km"),
        "--directions": lambda: str(int(rng.choice([0, 1, 3, 16, 1024, 1025, 10 ** 12]))),
        "--nodata": lambda: ",".join(_number(rng) for _ in range(int(rng.integers(1, 3)))),
        "--z-factor": lambda: _number(rng),
        "--block-size": lambda: str(int(rng.choice([1, 15, 16, 17, 100, 10 ** 6, 10 ** 15]))),
        "--memory-limit": lambda: _number(rng) + unit("", "KB", "MB", "GB", "TB"),
        "--jobs": lambda: str(int(rng.choice([0, 1, 2, 7, 10 ** 9]))),
        "--band": lambda: str(int(rng.choice([0, 1, 2, 10 ** 12]))),
    }


def _relief_values(rng: np.random.Generator) -> dict[str, callable]:
    return {
        "--ambient": lambda: _number(rng), "--diffuse": lambda: _number(rng),
        "--light": lambda: ",".join(_number(rng) for _ in range(int(rng.integers(1, 4)))),
        "--shadow-length": lambda: _number(rng) + str(rng.choice(["", "px", "m", "km"])),
    }


def test_any_value_of_any_numeric_option_is_a_clean_error_or_a_valid_output(tmp_path):
    """Random and extreme values (seeded): exit 0 with a valid raster, or exit 1/2 with one
    ``Error:`` line; never a traceback."""
    from click.testing import CliRunner

    from obscurance.cli import main

    dem = write_dem(tmp_path / "dem.tif", fractal_terrain(30, 41, seed=9, relief=80.0),
                    nodata=-9999.0)
    rng = np.random.default_rng(20261215)
    runner = CliRunner()
    outcomes = {0: 0, 1: 0, 2: 0}
    for trial in range(160):
        relief = trial % 3 == 2
        values = _option_values(rng)
        if relief:
            values.update(_relief_values(rng))
        names = rng.choice(sorted(values), size=int(rng.integers(1, 4)), replace=False)
        args = ["relief" if relief else "run", str(dem), str(tmp_path / "o.tif"), "-q",
                "--overwrite", "--method", str(rng.choice(["spline", "horizon", "multiscale"]))]
        if relief and rng.random() < 0.7:
            args.append("--shadows")
        for name in names:
            args += [name, values[name]()]
        result = runner.invoke(main, args)
        assert result.exit_code in outcomes, (args, result.output, result.exception)
        if result.exception is not None and not isinstance(result.exception, SystemExit):
            raise AssertionError(f"{args}: {result.exception!r}") from result.exception
        assert "Traceback" not in result.output, (args, result.output)
        if result.exit_code == 0:
            with rasterio.open(tmp_path / "o.tif") as src:
                data = src.read(1)
                assert src.width == 41 and src.height == 30
                assert data.dtype == np.uint8 and data.max() <= 255
        else:
            errors = [line for line in result.output.splitlines() if line.startswith("Error")]
            assert len(errors) == 1, (args, result.output)
        outcomes[result.exit_code] += 1
    assert outcomes[0] > 10 and outcomes[2] > 10, outcomes
