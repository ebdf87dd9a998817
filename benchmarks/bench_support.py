"""Helpers for the benchmark: the synthetic DEM, an I/O-floor method, a process-tree RSS sampler.

Importable by worker processes (the benchmark puts this folder on PYTHONPATH).
"""

from __future__ import annotations

import os
import subprocess
import threading
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np


def make_fractal_dem(path: Path, size: int, seed: int = 42) -> Path:
    """An 8192x8192-style float32 fractal DEM: DEFLATE, PREDICTOR=3, 512x512 tiles.

    Spectral synthesis (power-law spectrum) in float32 with scipy.fft, written in strips.
    """
    import rasterio
    import scipy.fft
    from rasterio.transform import from_origin
    from rasterio.windows import Window

    if path.exists():
        return path
    rng = np.random.default_rng(seed)
    fy = np.fft.fftfreq(size).astype(np.float32)[:, None]
    fx = np.fft.rfftfreq(size).astype(np.float32)[None, :]
    with np.errstate(divide="ignore"):
        amplitude = (fx * fx + fy * fy) ** np.float32(-1.1)
    amplitude[0, 0] = 0
    phase = rng.random(amplitude.shape, dtype=np.float32) * np.float32(2 * np.pi)
    spectrum = (amplitude * np.exp(1j * phase)).astype(np.complex64)
    del amplitude, phase
    z = scipy.fft.irfft2(spectrum, s=(size, size), workers=-1).astype(np.float32)
    del spectrum
    z -= z.min()
    z *= np.float32(1500.0 / z.max())
    z += np.float32(100.0)
    tmp = path.with_suffix(".partial.tif")
    profile = dict(driver="GTiff", width=size, height=size, count=1, dtype="float32",
                   crs="EPSG:32633", transform=from_origin(400000, 5300000, 10, 10),
                   nodata=-9999, tiled=True, blockxsize=512, blockysize=512,
                   compress="DEFLATE", predictor=3, BIGTIFF="IF_SAFER")
    with rasterio.Env(GDAL_NUM_THREADS="ALL_CPUS"), rasterio.open(tmp, "w", **profile) as dst:
        for row in range(0, size, 1024):
            dst.write(z[row:row + 1024], 1, window=Window(0, row, size, min(1024, size - row)))
    os.replace(tmp, path)
    return path


@dataclass(frozen=True)
class IOFloorMethod:
    """No computation: the same windows, reader, workers, encoding and writer as a run.

    Without ``values``, W = 1 wherever there is data (a constant output, which DEFLATE
    compresses almost for free). With ``values`` (the path of a float32 ``.npy`` of the real
    W of this DEM, memory-mapped), each window's W is copied from it, so that the writer
    compresses exactly the bytes of the real run.
    """

    values: str | None = None
    name: str = "io-floor"
    product: str = "obscurance"
    bytes_per_pixel: float = 8.0

    def halo(self) -> tuple[int, int]:
        return 0, 0

    def lattice(self) -> tuple[int, int]:
        return 1, 1

    def compute(self, dem, valid, window, lattice_origin, crop=None):
        if self.values is None:
            w = np.where(valid, np.float32(1.0), np.float32(np.nan))
            return w if crop is None else w[crop]
        real = np.load(self.values, mmap_mode="r")
        r0, c0 = int(window.row_off), int(window.col_off)
        w = np.array(real[r0:r0 + int(window.height), c0:c0 + int(window.width)])
        return w if crop is None else w[crop]

    def metadata(self) -> dict[str, str]:
        return {"OBSCURANCE_METHOD": "io-floor"}


def _tree_pids(pid: int) -> list[int]:
    pids, stack = [], [pid]
    while stack:
        p = stack.pop()
        pids.append(p)
        try:
            for task in os.listdir(f"/proc/{p}/task"):
                with open(f"/proc/{p}/task/{task}/children") as fh:
                    stack.extend(int(c) for c in fh.read().split())
        except (FileNotFoundError, ProcessLookupError, PermissionError):
            continue
    return pids


def _sum_field(pids: list[int], name: str, field: str) -> int:
    total = 0
    for p in pids:
        try:
            with open(f"/proc/{p}/{name}") as fh:
                for line in fh:
                    if line.startswith(field):
                        total += int(line.split()[1])
                        break
        except (FileNotFoundError, ProcessLookupError, PermissionError):
            continue
    return total


def timed_run(cmd: list[str], env: dict[str, str] | None = None, sample: bool = True
              ) -> tuple[float, float, float]:
    """Run ``cmd``; return (wall seconds, peak RSS and peak PSS of the process tree in MB).

    With ``sample``, the tree's RSS (``/proc/PID/status``, cheap) is summed every 10 ms and
    its PSS (``smaps_rollup``: the kernel walks the page tables, which costs the measured
    run some CPU) every 100 ms; RSS counts pages shared between processes once per process,
    PSS splits them. Without, only the wall time is measured (the peaks are 0): time runs
    and memory runs are kept apart.
    """
    start = time.perf_counter()
    proc = subprocess.Popen(cmd, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    peak = [0, 0]
    stop = threading.Event()

    def watch() -> None:
        tick = 0
        while not stop.is_set():
            pids = _tree_pids(proc.pid)
            peak[0] = max(peak[0], _sum_field(pids, "status", "VmRSS:"))
            if tick % 10 == 0:
                peak[1] = max(peak[1], _sum_field(pids, "smaps_rollup", "Pss:"))
            tick += 1
            time.sleep(0.01)

    watcher = threading.Thread(target=watch, daemon=True)
    if sample:
        watcher.start()
    _, err = proc.communicate()
    wall = time.perf_counter() - start
    stop.set()
    if sample:
        watcher.join()
    if proc.returncode != 0:
        raise RuntimeError(f"{' '.join(cmd)} failed: {err.decode()[-2000:]}")
    return wall, peak[0] / 1024.0, peak[1] / 1024.0
