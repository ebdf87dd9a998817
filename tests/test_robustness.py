"""Nothing a user types destroys data, exhausts the machine or ends in a traceback (issue 11).

Each case runs the command line as a user does: a subprocess (``python -m obscurance``); checks
of what a command computes (halos clamped, one window) run it in this process (click's runner).
"""

from __future__ import annotations

import hashlib
import os
import resource
import shutil
import re
import signal
import subprocess
import sys
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np
import pytest
import rasterio
from rasterio.transform import from_origin

from conftest import fractal_terrain, write_dem


def obscurance(*args, timeout: float = 300, **popen) -> subprocess.CompletedProcess:
    """Run ``python -m obscurance ARGS`` and return the finished process (text output)."""
    return subprocess.run([sys.executable, "-m", "obscurance", *map(str, args)],
                          capture_output=True, text=True, timeout=timeout, **popen)


def obscurance_all(*calls, **popen) -> list[subprocess.CompletedProcess]:
    """Run several ``python -m obscurance`` commands side by side (each call a sequence of
    arguments); their finished processes, in order. Their start-ups overlap: most of a short
    command is loading Python's libraries, one core each."""
    with ThreadPoolExecutor(max_workers=4) as pool:
        return list(pool.map(lambda args: obscurance(*args, **popen), calls))


def invoke_all(*calls) -> list[subprocess.CompletedProcess]:
    """Run several ``obscurance`` commands in this process (click's runner), one after the
    other, for checks of what they compute rather than of how a process ends; each result as
    a finished process (``stderr``: all the output)."""
    from click.testing import CliRunner

    from obscurance.cli import main

    done = []
    for args in calls:
        result = CliRunner().invoke(main, [str(a) for a in args])
        if result.exception is not None and not isinstance(result.exception, SystemExit):
            raise result.exception
        done.append(subprocess.CompletedProcess(args, result.exit_code, "", result.output))
    return done


def assert_one_line_error(proc: subprocess.CompletedProcess, status: int, *fragments: str):
    """Exit ``status``, no traceback, and an ``Error:`` line containing every fragment."""
    assert proc.returncode == status, (proc.returncode, proc.stderr)
    assert "Traceback" not in proc.stderr, proc.stderr
    errors = [line for line in proc.stderr.splitlines() if line.startswith("Error")]
    assert len(errors) == 1, proc.stderr
    for fragment in fragments:
        assert fragment in errors[0], proc.stderr


def digest(path: Path) -> str:
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def leftovers(folder: Path) -> list[str]:
    return sorted(p.name for p in Path(folder).rglob("*") if ".partial" in p.name)


def read_band(path: Path) -> np.ndarray:
    with rasterio.open(path) as src:
        return src.read(1)


@pytest.fixture
def small_dem(tmp_path: Path) -> Path:
    """A 90 x 120 px DEM, 10 m pixels."""
    return write_dem(tmp_path / "dem.tif", fractal_terrain(90, 120, seed=3, relief=300.0),
                     nodata=-9999.0, units="m")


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


# ---------------------------------------------------------------- bounded by the raster
def test_radius_past_the_diagonal_gives_the_diagonal(tmp_path, small_dem):
    # diagonal: hypot(90, 120) = 150 px
    radii = ("152", "15000", "1e12m")
    procs = obscurance_all(*(["run", small_dem, tmp_path / f"h{radius}.tif", "--method",
                              "horizon", "--radius", radius, "--directions", "8", "--dtype",
                              "float32"] for radius in radii))
    outs = {}
    for radius, proc in zip(radii, procs):
        assert proc.returncode == 0, proc.stderr
        outs[radius] = read_band(tmp_path / f"h{radius}.tif")
    assert np.array_equal(outs["152"], outs["15000"])
    assert np.array_equal(outs["152"], outs["1e12m"])
    assert "clamped" in proc.stderr


def test_shadow_length_past_the_diagonal_gives_the_diagonal(tmp_path, small_dem):
    lengths = ("152px", "100km", "1e15m")
    procs = obscurance_all(*(["relief", small_dem, tmp_path / f"s{length}.tif", "--shadows",
                              "--shadow-length", length, "--light", "300,10", "--dtype",
                              "float32"] for length in lengths))
    outs = {}
    for length, proc in zip(lengths, procs):
        assert proc.returncode == 0, proc.stderr
        outs[length] = read_band(tmp_path / f"s{length}.tif")
    assert np.array_equal(outs["152px"], outs["100km"])
    assert np.array_equal(outs["152px"], outs["1e15m"])


@pytest.mark.parametrize("command,option,lengths", [
    (["relief", "--shadows", "--light", "300,15"], "--shadow-length",
     ("480px", "850px", "1000000px")),
    (["run", "--method", "horizon", "--directions", "8"], "--radius", ("480", "850", "1000000")),
], ids=["shadow-length", "radius"])
def test_long_halos_on_a_small_raster_read_it_once_within_the_default_limit(
        tmp_path, command, option, lengths):
    """A 600 px DEM (diagonal 849 px) at the default --memory-limit: a halo reaching across
    most of the raster (480 px) or past it computes one window reading the raster once (it
    was refused, or cut into windows of 16-32 px that each read all of it); 10^6 px gives
    what 850 px gives; the one window equals windows of 128 px."""
    dem = write_dem(tmp_path / "dem.tif", fractal_terrain(600, 600, seed=5, relief=400.0),
                    nodata=-9999.0, units="m")
    tiled = tmp_path / "tiled.tif"
    *procs, proc = invoke_all(
        *([*command[:1], dem, tmp_path / f"o{length}.tif", *command[1:], option, length,
           "--jobs", "2", "--dtype", "float32"] for length in lengths),
        [*command[:1], dem, tiled, *command[1:], option, lengths[0], "--block-size", "128",
         "--memory-limit", "1GB", "--dtype", "float32"])
    outs = {}
    for length, one in zip(lengths, procs):
        assert one.returncode == 0, one.stderr
        assert "windows of 1024 px" in one.stderr, one.stderr  # one window: the raster
        outs[length] = read_band(tmp_path / f"o{length}.tif")
    assert np.array_equal(outs[lengths[1]], outs[lengths[2]])
    assert proc.returncode == 0, proc.stderr
    assert np.array_equal(outs[lengths[0]], read_band(tiled))


def test_windows_shrink_to_fit_the_memory_limit(tmp_path):
    dem = write_dem(tmp_path / "dem.tif", fractal_terrain(700, 650, seed=4, relief=200.0))
    reference, small = tmp_path / "ref.tif", tmp_path / "small.tif"
    relief = ["relief", dem, "--method", "spline", "--shadows", "--shadow-length", "60px",
              "--light", "300,20"]
    done, proc = obscurance_all([*relief[:2], reference, *relief[2:]],
                                [*relief[:2], small, *relief[2:], "--memory-limit", "24MB",
                                 "--jobs", "2"])
    assert done.returncode == 0, done.stderr
    assert proc.returncode == 0, proc.stderr
    shrunk = re.search(r"windows of (\d+) px", proc.stderr)
    assert shrunk and int(shrunk.group(1)) < 512, proc.stderr  # below the output's block
    assert np.array_equal(read_band(reference), read_band(small))


def test_a_window_that_cannot_fit_names_what_to_lower(tmp_path):
    dem = write_dem(tmp_path / "dem.tif", fractal_terrain(1000, 900, seed=4, relief=200.0))
    shadows, horizon = obscurance_all(
        ["relief", dem, tmp_path / "o.tif", "--shadows", "--shadow-length", "100km",
         "--memory-limit", "16MB"],
        ["run", dem, tmp_path / "o.tif", "--method", "horizon", "--radius", "50km",
         "--memory-limit", "16MB"])
    assert_one_line_error(shadows, 2, "--shadow-length", "--memory-limit")
    assert_one_line_error(horizon, 2, "--radius", "--memory-limit")
    assert not (tmp_path / "o.tif").exists()


# ---------------------------------------------------------------- signals
@pytest.mark.parametrize("command,sig,status", [
    ("run", signal.SIGINT, 130), ("run", signal.SIGTERM, 143), ("relief", signal.SIGTERM, 143),
])
def test_a_signal_stops_a_long_kernel_within_two_seconds(tmp_path, command, sig, status):
    dem = write_dem(tmp_path / "dem.tif", fractal_terrain(1600, 1600, seed=6))
    out = tmp_path / "o.tif"
    args = [sys.executable, "-m", "obscurance", command, str(dem), str(out), "--method",
            "horizon", "--directions", "1024", "--jobs", "1"]
    args += (["--radius", "1e9m", "--block-size", "2048"] if command == "run" else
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
    from obscurance.io import describe_dem, elevation_range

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
        "--nodata": lambda: _number(rng),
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


def test_the_windows_chosen_fit_the_budget_and_read_no_more_than_the_raster():
    """For any halo, the windows fit the budget, and a halo past the raster reads the raster."""
    from rasterio.windows import Window

    from obscurance.tiling import clamped_read_window, fit_windows, window_bytes

    rng = np.random.default_rng(7)
    for _ in range(300):
        width, height = (int(v) for v in rng.integers(1, 5000, size=2))
        halo = tuple(int(v) for v in rng.choice([0, 3, 40, 700, 10 ** 6, 10 ** 12], size=2))
        lattice = tuple(int(v) for v in rng.choice([1, 1, 8, 32], size=2))
        budget, workers = int(rng.choice([8, 64, 512, 4096])) * 2 ** 20, int(rng.integers(1, 9))
        fitted = fit_windows(budget, 24.0, halo, lattice, width, height, workers)
        if fitted is None:
            assert window_bytes(16, 24.0, halo, lattice, width, height) > budget
            continue
        block, count = fitted
        assert 1 <= count <= workers and block >= 16
        assert window_bytes(block, 24.0, halo, lattice, width, height) * count <= budget
        origin = (int(rng.integers(-10 ** 6, 10 ** 6)), int(rng.integers(-10 ** 6, 10 ** 6)))
        window = Window(0, 0, min(block, width), min(block, height))
        read = clamped_read_window(window, halo, lattice, origin, width, height)
        if halo[0] >= width:
            assert read.width <= width + 2 * (lattice[0] - 1)
        if halo[1] >= height:
            assert read.height <= height + 2 * (lattice[1] - 1)
        assert read.col_off <= 0 and read.row_off <= 0
        assert (read.col_off + origin[1]) % lattice[0] == 0


def test_a_threaded_method_takes_one_window_when_it_reads_less():
    """1000 px raster, halo 133 px, 37 B/px, two workers within the default budget: windows of
    512 px would read 1266² px in all against 1000² for one window. A method that spreads a
    window over the cores itself (the horizon method) takes the one window; a serial one
    keeps two workers (each reads at most 645² px)."""
    from obscurance.tiling import fit_windows

    budget = 96 * 2 ** 20
    assert fit_windows(budget, 37.0, (133, 133), (1, 1), 1000, 1000, 2, threaded=True) \
        == (1024, 1)
    assert fit_windows(budget, 37.0, (133, 133), (1, 1), 1000, 1000, 2) == (512, 2)


@pytest.mark.parametrize("args", [
    ["run"], ["run", "--method", "multiscale"], ["run", "--piece-size", "40px"],
    ["run", "--method", "horizon", "--radius", "45", "--directions", "8"],
    ["relief", "--shadows", "--shadow-length", "1km", "--light", "300,15"],
], ids=lambda a: " ".join(a))
def test_a_halo_clamped_to_the_raster_gives_what_the_full_halo_gives(tmp_path, args):
    """On a raster smaller than the halo, the CLI's output (windows of 16 px and one window)
    equals the method computed on the whole raster padded with nodata by its full halo."""
    from obscurance.api import WriteOptions, plan_file
    from obscurance.io import DemReader
    from obscurance.params import MethodOptions, ReliefOptions
    from obscurance.tiling import crop_slices, global_origin, read_window
    from rasterio.windows import Window

    dem = write_dem(tmp_path / "t.tif", fractal_terrain(30, 41, seed=2, relief=60.0),
                    nodata=-9999.0)
    outs = []
    extras = ([], ["--block-size", "16"])
    procs = invoke_all(*([args[0], dem, tmp_path / f"o{len(extra)}.tif", "--dtype",
                              "float32", *args[1:], *extra] for extra in extras))
    for extra, proc in zip(extras, procs):
        assert proc.returncode == 0, proc.stderr
        outs.append(read_band(tmp_path / f"o{len(extra)}.tif"))
    method_opts = {"--method": "method", "--piece-size": "piece_size", "--radius": "radius",
                   "--directions": "directions"}
    relief_opts = {"--shadow-length": "shadow_length", "--light": "lights"}
    given = dict(zip(args[1::2], args[2::2])) if args[0] == "run" else {}
    if args[0] == "relief":
        given = dict(zip(args[2::2], args[3::2]))
    method = MethodOptions(**{method_opts[k]: (int(v) if k == "--directions" else v)
                              for k, v in given.items() if k in method_opts})
    relief = None
    if args[0] == "relief":
        relief = ReliefOptions(shadows=True, **{relief_opts[k]: ((v,) if k == "--light" else v)
                                                 for k, v in given.items() if k in relief_opts})
    plan, _ = plan_file(str(dem), str(tmp_path / "unused.tif"), method, WriteOptions(), relief)
    m = plan.method
    assert max(m.halo()) >= 30  # the halo reaches past the raster
    whole = Window(0, 0, 41, 30)
    source = read_window(whole, m.halo(), m.lattice(), global_origin(plan.dem.transform))
    with DemReader(plan.dem) as reader:
        z, valid = reader.read(source)
    origin = global_origin(plan.dem.transform)
    lattice_origin = (origin[0] + int(source.row_off), origin[1] + int(source.col_off))
    w = m.compute(z, valid, source, lattice_origin, crop_slices(whole, source))
    expected = np.where(np.isnan(w), -9999.0, w).astype(np.float32)
    for out in outs:
        np.testing.assert_array_equal(out, expected)
