"""The file pipeline against the method run once on the whole array, without the pipeline.

Rasters are odd-sized and several windows large, so halos, lattice snapping, crops, the
block cache, the order of windows and the writer all take part; the reference is the
method's array function on the whole DEM, read here with rasterio on its own. Every method
is run explicitly (``method=...``) with explicit parameters and compared as float32, so the
tests do not depend on defaults or on the byte encoding.
"""

from __future__ import annotations

import os
import subprocess
import sys

import numpy as np
import pytest
import rasterio
from click.testing import CliRunner
from rasterio.transform import from_origin
from rasterio.windows import Window

from obscurance import MethodOptions, WriteOptions, obscurance_file
from obscurance.cli import main
from obscurance.io.reading import describe_dem
from obscurance.methods.spline import SplineParams
from obscurance.params import resolve
from obscurance.engine.tiling import global_origin

from conftest import fractal_terrain, write_dem

NODATA = -9999.0
ROWS, COLS = 613, 877  # odd, prime-ish: no block size or piece divides them

METHODS = {
    "spline": MethodOptions(method="spline", piece_size="9px", offset="-0.5m", decay="0.2/m"),
    "multiscale": MethodOptions(method="multiscale", piece_size="24px"),
    "horizon": MethodOptions(method="horizon", radius="150m", decay="0.05/m", directions=8),
}


def holey_terrain(rows: int, cols: int, seed: int) -> np.ndarray:
    data = fractal_terrain(rows, cols, seed=seed, relief=150.0)
    data[200:260, 300:420] = NODATA           # a void across window borders
    data[:5, 600:] = NODATA                   # a ragged edge
    data[rows - 40:, :37] = NODATA            # a nodata corner
    data[401, :] = NODATA                     # a one-pixel line
    return data


@pytest.fixture(scope="module")
def big_dems(tmp_path_factory):
    """A projected DEM off the piece lattice and a geographic one (per-row pixel widths)."""
    folder = tmp_path_factory.mktemp("big")
    projected = write_dem(folder / "utm.tif", holey_terrain(ROWS, COLS, 21), nodata=NODATA,
                          units="m", transform=from_origin(500130.0, 5199930.0, 10.0, 10.0))
    step = 1 / 3600  # 1" at 60 N: about 15 m x 31 m, dx varies from row to row
    geographic = write_dem(folder / "geo.tif", holey_terrain(ROWS, COLS, 22), nodata=NODATA,
                           units="m", crs="EPSG:4326",
                           transform=from_origin(10.0 + 7 * step, 60.4, step, step))
    # Sparse data (a lidar grid with gaps): about 80 % of pixels missing, so that pieces hover
    # around the usable threshold and missing pivots are filled from pivots two pieces away,
    # which is what the three-piece halo of the spline method is for.
    sparse = holey_terrain(ROWS, COLS, 23)
    sparse[np.random.default_rng(23).random(sparse.shape) < 0.8] = NODATA
    sparse = write_dem(folder / "sparse.tif", sparse, nodata=NODATA, units="m",
                       transform=from_origin(500130.0, 5199930.0, 10.0, 10.0))
    return {"projected": projected, "geographic": geographic, "sparse": sparse}


def whole_array_reference(path, options: MethodOptions) -> np.ndarray:
    """W of the whole raster by the resolved method's array function, in one call."""
    method = resolve(options, describe_dem(str(path))).method
    with rasterio.open(path) as src:
        data = src.read(1)
        transform = src.transform
    valid = (data != NODATA) & np.isfinite(data)
    dem = np.where(valid, data, np.nan).astype(np.float32)
    return method.compute(dem, valid, Window(0, 0, dem.shape[1], dem.shape[0]),
                          global_origin(transform))


def run_float(src, out, options, **write):
    obscurance_file(str(src), str(out), options, WriteOptions(dtype="float32", **write))
    with rasterio.open(out) as dst:
        assert dst.nodata == NODATA
        return dst.read(1)


CASES = [  # (method, raster, block size, jobs): each run covers many windows
    ("spline", "projected", None, 1), ("spline", "projected", 128, 2),
    ("spline", "projected", 203, 3), ("spline", "geographic", 100, 2),
    ("spline", "sparse", 64, 2), ("spline", "sparse", 128, 1), ("multiscale", "sparse", 128, 2),
    ("multiscale", "projected", 160, 2), ("multiscale", "geographic", 300, 1),
    ("horizon", "projected", 150, 2), ("horizon", "geographic", 128, 1),
]


@pytest.mark.parametrize("name, raster, block, jobs", CASES)
def test_file_equals_method_on_the_whole_array(tmp_path, big_dems, name, raster, block, jobs):
    """Bit for bit, nodata exactly where the input has none.

    Catches: a halo smaller than the method's reach (the sparse raster: a spline halo of two
    pieces instead of three), a read window not snapped to the
    lattice (or a wrong lattice origin per window), crops off by a pixel, windows written at
    the wrong offset or twice, the row offset lost for per-row pixel widths (geographic),
    nodata lost or invented at window borders, a race between worker threads.
    """
    src = big_dems[raster]
    options = METHODS[name]
    if name == "spline":  # the reference is the paper's method with these very parameters
        assert resolve(options, describe_dem(str(src))).method.params == SplineParams(
            9, 9, -0.5, 0.2)
    expected = whole_array_reference(src, options)
    got = run_float(src, tmp_path / "o.tif", options, jobs=jobs, block_size=block)
    assert got.shape == (ROWS, COLS)
    assert np.array_equal(got == NODATA, np.isnan(expected))
    assert np.array_equal(got[~np.isnan(expected)], expected[~np.isnan(expected)])
    # a real shading, not a constant (a method returning W = 1 passes nothing above)
    assert np.nanstd(expected) > 1e-3 and np.unique(expected).size > 1000


def invoke(*args):
    result = CliRunner().invoke(main, [str(a) for a in args])
    assert result.exit_code == 0, result.output
    return result


def read_float(path):
    with rasterio.open(path) as dst:
        return dst.read(1)


@pytest.mark.parametrize("raster", ["projected", "geographic"])
def test_horizon_cli_tiles_and_jobs_do_not_change_output(tmp_path, big_dems, raster):
    """``obscurance run --method horizon``: tiled == untiled, ``--jobs 2`` == ``--jobs 1``.

    The untiled run has one window (``--block-size`` as large as the raster). Only the CLI
    is used, so this holds for any correct horizon algorithm. Catches: a halo shorter than
    the radius (or computed for the widest instead of the narrowest pixel), the per-row
    pixel width taken from the window instead of the raster row, shared state between
    threads in the kernel.
    """
    src = big_dems[raster]
    common = ["--method", "horizon", "--radius", "150m", "--decay", "0.05/m",
              "--directions", "8", "--dtype", "float32", "-q"]
    untiled = tmp_path / "untiled.tif"
    invoke("run", src, untiled, *common, "--block-size", max(ROWS, COLS), "-j", "1")
    reference = read_float(untiled)
    assert (reference != NODATA).sum() > 0.9 * reference.size
    for block, jobs in [(128, 1), (128, 2), (97, 2), (None, 2)]:
        out = tmp_path / f"b{block}j{jobs}.tif"
        extra = ["--block-size", block] if block else []
        invoke("run", src, out, *common, *extra, "-j", jobs)
        assert np.array_equal(read_float(out), reference), (block, jobs)


def test_horizon_output_independent_of_kernel_threads(tmp_path, big_dems):
    """The horizon kernel may use threads of its own (numba): run the CLI in processes with
    NUMBA_NUM_THREADS=1 with --jobs 1 and NUMBA_NUM_THREADS=3 with --jobs 2 (set
    explicitly, so several threads run even on a one-core machine, where numba's default is
    a single thread): one result. This replaces a test that compared numba's default thread
    count with itself on a one-core machine.

    Catches: rows or tasks of a parallel kernel sharing a buffer, a reduction whose order
    depends on the thread count, the kernel lock removed so two window threads enter the
    parallel region at once.
    """
    src = big_dems["projected"]
    runs = []
    for threads, jobs in [(1, 1), (3, 2)]:  # side by side: the start-ups overlap
        out = tmp_path / f"t{threads}j{jobs}.tif"
        env = dict(os.environ, NUMBA_NUM_THREADS=str(threads))
        proc = subprocess.Popen(
            [sys.executable, "-m", "obscurance", "run", str(src), str(out), "--method",
             "horizon", "--radius", "150m", "--decay", "0.05/m", "--directions", "8",
             "--dtype", "float32", "--block-size", "256", "-j", str(jobs), "-q"],
            env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        runs.append((proc, out))
    outputs = []
    for proc, out in runs:
        stderr = proc.communicate(timeout=300)[1]
        assert proc.returncode == 0, stderr
        outputs.append(read_float(out))
    for got in outputs[1:]:
        assert np.array_equal(got, outputs[0])
