"""Shared fixtures: synthetic georeferenced DEMs on tmp_path, the real DEMs of ../shared."""

from __future__ import annotations

import hashlib
import os
import subprocess
import sys
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

# Before numpy loads OpenBLAS: the calibration's least-squares fits (a few thousand rows) gain
# nothing from BLAS threads, and on a busy two-core machine OpenBLAS's spinning threads made
# them 3-10x slower (tests/test_calibrate.py: 62 s against 23 s). Commands run by the tests
# inherit it; their kernels are numba's, whose threads this does not touch.
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np  # noqa: E402
import pytest  # noqa: E402
import rasterio  # noqa: E402
from rasterio.transform import from_origin  # noqa: E402

REPO = Path(__file__).resolve().parents[1]
SHARED_DEMS = Path(os.environ.get("OBSCURANCE_SHARED_DEMS", REPO.parent / "shared" / "dems"))


def fractal_terrain(rows: int, cols: int, seed: int = 0, relief: float = 100.0) -> np.ndarray:
    """Deterministic rough terrain (power-law spectrum), float32."""
    rng = np.random.default_rng(seed)
    fy = np.fft.fftfreq(rows)[:, None]
    fx = np.fft.rfftfreq(cols)[None, :]
    f = np.sqrt(fx * fx + fy * fy)
    f[0, 0] = 1.0
    spectrum = (rng.normal(size=f.shape) + 1j * rng.normal(size=f.shape)) / f ** 1.6
    spectrum[0, 0] = 0
    z = np.fft.irfft2(spectrum, s=(rows, cols))
    z = (z - z.min()) / (z.max() - z.min()) * relief + 200.0
    return z.astype(np.float32)


def write_dem(path: Path, data: np.ndarray, *, crs: str | None = "EPSG:32633",
              transform=None, nodata=None, units: str | None = None,
              driver: str = "GTiff", **extra) -> Path:
    """Write a single-band DEM with explicit georeferencing."""
    rows, cols = data.shape
    transform = transform if transform is not None else from_origin(500000.0, 5200000.0, 10.0, 10.0)
    profile = dict(driver=driver, width=cols, height=rows, count=1, dtype=data.dtype.name,
                   transform=transform, nodata=nodata, **extra)
    if crs is not None:
        profile["crs"] = crs
    with rasterio.open(path, "w", **profile) as dst:
        dst.write(data, 1)
        if units:
            dst.units = (units,)
    return path


@pytest.fixture
def terrain() -> np.ndarray:
    """A 203 x 317 rough terrain (sizes that divide nothing)."""
    return fractal_terrain(203, 317, seed=1)


@pytest.fixture
def dem_path(tmp_path: Path, terrain: np.ndarray) -> Path:
    """The terrain as a 10 m UTM GeoTIFF, nodata -9999, with a void and a ragged edge."""
    data = terrain.copy()
    data[50:60, 80:95] = -9999.0
    data[:3, 200:] = -9999.0
    return write_dem(tmp_path / "dem.tif", data, nodata=-9999.0, units="m")


@pytest.fixture
def shared_dems() -> Path:
    """../shared/dems, or skip."""
    if not SHARED_DEMS.is_dir():
        pytest.skip("../shared/dems is not present")
    return SHARED_DEMS


def read(path: Path) -> tuple[np.ndarray, dict]:
    """Band 1 and the profile of a raster."""
    with rasterio.open(path) as src:
        return src.read(1), dict(src.profile) | {"tags": src.tags(), "band_tags": src.tags(1),
                                                  "descriptions": src.descriptions}


def window_like_pipeline(dem: np.ndarray, window, halo, lattice, origin):
    """What the pipeline reads for ``window``: the halo-grown, lattice-snapped window of ``dem``
    (NaN outside it), and the global lattice index of its pixel (0, 0).

    Returns (sub-array, source window, lattice origin).
    """
    from obscurance.engine.tiling import read_window

    rows, cols = dem.shape
    src = read_window(window, halo, lattice, origin)
    sub = np.full((int(src.height), int(src.width)), np.nan, np.float32)
    r0, c0 = max(int(src.row_off), 0), max(int(src.col_off), 0)
    r1 = min(int(src.row_off + src.height), rows)
    c1 = min(int(src.col_off + src.width), cols)
    sub[r0 - int(src.row_off):r1 - int(src.row_off),
        c0 - int(src.col_off):c1 - int(src.col_off)] = dem[r0:r1, c0:c1]
    return sub, src, (origin[0] + int(src.row_off), origin[1] + int(src.col_off))


# ---------------------------------------------------------------- helpers of the tests only
def encode(w: np.ndarray, dtype: str, product: str = "obscurance") -> np.ndarray:
    """The encoded values alone (see :func:`obscurance.encoding.encode_with_statistics`)."""
    from obscurance.encoding import encode_with_statistics

    return encode_with_statistics(w, dtype, product)[0]


def tone_from_w(w: np.ndarray) -> np.ndarray:
    """Obscurance-tone bytes of W in numpy: the documented mapping, independently of the
    compiled encoder."""
    from obscurance.encoding import TONE_FLOOR, TONE_SPAN

    w = np.asarray(w, dtype=np.float64)
    with np.errstate(divide="ignore", invalid="ignore"):
        a = -np.log(np.clip(w, 0.0, 1.0))
        t = np.minimum(np.log1p(a / TONE_FLOOR) / TONE_SPAN, 1.0)
    dn = 255.0 - np.rint(254.0 * t)
    return np.where(np.isnan(w), 0, dn).astype(np.uint8)


def cache_for_raster(unit: tuple[int, int], width: int, height: int, windows, max_bytes: int):
    """A :class:`~obscurance.io.blockcache.BlockCache` of one raster (key 0) with the planned
    reads ``windows``, in order."""
    from obscurance.io.blockcache import BlockCache

    cache = BlockCache(max_bytes)
    cache.add_raster(0, unit, width, height)
    cache.plan([(0, window)] for window in windows)
    return cache


# ------------------------------------------- running the command line as a user does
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


def free_port() -> int:
    """A TCP port of 127.0.0.1 that nothing listens on (now)."""
    import socket

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture(scope="session")
def dask_scheduler():
    """The address of a dask.distributed scheduler with one worker process of 2 threads, each
    started as its own process (as on a cluster: the worker sees the tasks' arguments only
    pickled); shut down at the end of the session. Skips without dask.distributed."""
    pytest.importorskip("distributed")
    from distributed import Client

    port = free_port()
    address = f"tcp://127.0.0.1:{port}"
    env = dict(os.environ, PYTHONPATH=str(REPO / "src"))
    quiet = {"env": env, "stdout": subprocess.DEVNULL, "stderr": subprocess.DEVNULL}
    scheduler = subprocess.Popen([sys.executable, "-m", "distributed.cli.dask_scheduler",
                                  "--host", "127.0.0.1", "--port", str(port),
                                  "--no-dashboard"], **quiet)
    worker = subprocess.Popen([sys.executable, "-m", "distributed.cli.dask_worker", address,
                               "--host", "127.0.0.1", "--nworkers", "1", "--nthreads", "2",
                               "--no-dashboard", "--no-nanny"], **quiet)
    try:
        with Client(address, timeout="30s") as client:
            client.wait_for_workers(1, timeout=30)
        yield address
    finally:
        try:  # a clean shutdown of scheduler and workers; then signals, bounded in time
            with Client(address, timeout="5s") as client:
                client.shutdown()
        except Exception:  # noqa: BLE001 - the cluster may not have come up
            pass
        for process in (worker, scheduler):
            try:
                process.wait(timeout=10)
            except subprocess.TimeoutExpired:
                process.terminate()
                try:
                    process.wait(timeout=5)
                except subprocess.TimeoutExpired:
                    process.kill()
                    process.wait(timeout=5)
