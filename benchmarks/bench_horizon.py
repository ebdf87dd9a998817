"""Benchmark: the horizon method vs peer sky-view-factor tools, side by side.

One command (from the repository root, with the package installed)::

    python benchmarks/bench_horizon.py [DEM] [--repeat 3]

DEM defaults to ../shared/dems/slo_ptuj_lidar1m_1000.tif (1000 x 1000, 1 m). Timed, median
wall of ``--repeat`` runs, 16 directions and a 100 px radius each:

* ``horizon_obscurance`` on the array (the kernel alone, in-process, after a warm-up);
* ``obscurance run --method horizon --directions 16 --radius 100px`` (whole command: start-up,
  read, compute, write);
* RVT's ``rvt.vis.sky_view_factor`` (``pip install --no-deps rvt-py``; skipped if absent);
* SAGA's Sky View Factor, ``saga_cmd ta_lighting 3`` (``apt-get install saga``; skipped if
  absent).

RVT and SAGA compute a simpler quantity (the sky-view factor, no ρ). Results go to stdout as a
Markdown table and to benchmarks/results-horizon.md.
"""

from __future__ import annotations

import argparse
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import rasterio

HERE = Path(__file__).resolve().parent
DEFAULT_DEM = HERE.parent.parent / "shared" / "dems" / "slo_ptuj_lidar1m_1000.tif"
DIRECTIONS, RADIUS_PX = 16, 100


def median_time(function, repeat: int) -> tuple[float, list[float]]:
    times = []
    for _ in range(repeat):
        start = time.perf_counter()
        function()
        times.append(time.perf_counter() - start)
    return statistics.median(times), times


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("dem", nargs="?", default=str(DEFAULT_DEM))
    parser.add_argument("--repeat", type=int, default=3)
    args = parser.parse_args()
    with rasterio.open(args.dem) as src:
        dem = src.read(1).astype(np.float32)
        res = abs(src.transform.a)
        nodata = src.nodata
    valid = np.isfinite(dem) if nodata is None else (dem != nodata)
    rows = []

    from obscurance.methods.horizon import horizon_obscurance

    dx = np.full(dem.shape[0], res)
    kernel = lambda: horizon_obscurance(dem, valid, dx, res, 1.0, RADIUS_PX * res,  # noqa: E731
                                        DIRECTIONS, 1.0 / (32 * res))
    kernel()  # compile / load the numba cache
    rows.append(("obscurance horizon kernel (array)", *median_time(kernel, args.repeat)))

    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "h.tif"
        cmd = [sys.executable, "-m", "obscurance", "run", args.dem, str(out), "--method",
               "horizon", "--directions", str(DIRECTIONS), "--radius", f"{RADIUS_PX}px",
               "--overwrite", "-q"]
        rows.append(("obscurance run --method horizon (command)",
                     *median_time(lambda: subprocess.run(cmd, check=True), args.repeat)))

        try:
            import rvt.vis

            def rvt_svf():
                rvt.vis.sky_view_factor(dem=dem, resolution=res, compute_svf=True,
                                        svf_n_dir=DIRECTIONS, svf_r_max=RADIUS_PX, svf_noise=0)

            rows.append(("RVT sky_view_factor (array)", *median_time(rvt_svf, args.repeat)))
        except ImportError:
            print("RVT not installed (pip install --no-deps rvt-py): skipped")

        saga = shutil.which("saga_cmd")
        if saga:
            sdat = Path(tmp) / "dem.sdat"
            subprocess.run(["gdal_translate", "-q", "-of", "SAGA", args.dem, str(sdat)],
                           check=True)
            cmd = [saga, "-f=q", "ta_lighting", "3", "-DEM", str(Path(tmp) / "dem.sgrd"),
                   "-VISIBLE", str(Path(tmp) / "visible.sgrd"), "-METHOD", "0",
                   "-SVF", str(Path(tmp) / "svf.sgrd"), "-RADIUS", str(RADIUS_PX * res),
                   "-NDIRS", str(DIRECTIONS)]
            rows.append(("SAGA ta_lighting 3 (command)",
                         *median_time(lambda: subprocess.run(cmd, check=True,
                                                             stdout=subprocess.DEVNULL),
                                      args.repeat)))
        else:
            print("saga_cmd not installed (apt-get install saga): skipped")

    kernel_time = rows[0][1]
    lines = [f"{Path(args.dem).name}, {dem.shape[1]} x {dem.shape[0]} px, {DIRECTIONS} "
             f"directions, radius {RADIUS_PX} px:", "",
             "| tool | median wall (s) | runs (s) | vs obscurance kernel |",
             "|---|---:|---|---:|"]
    for name, median, times in rows:
        lines.append(f"| {name} | {median:.2f} | {', '.join(f'{t:.2f}' for t in times)} | "
                     f"{median / kernel_time:.1f}x |")
    text = "\n".join(lines)
    print(text)
    (HERE / "results-horizon.md").write_text(text + "\n")


if __name__ == "__main__":
    main()
