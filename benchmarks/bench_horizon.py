"""Benchmark: the horizon method vs peer sky-view-factor tools, side by side.

One command (from the repository root, with the package installed)::

    python benchmarks/bench_horizon.py [DEM] [--repeat 3]

DEM defaults to slo_ptuj_lidar1m_1000.tif (1000 x 1000, 1 m) in ../shared/dems (or
$OBSCURANCE_SHARED_DEMS). 16 directions each; medians over ``--repeat`` alternating rounds
(every case once per round: the machine's speed drifts between runs):

* ``horizon_obscurance`` on the array (the kernel alone, in-process, after a warm-up), the
  pyramid algorithm (default) at 100 px and 800 px, and the exact march at 100 px;
* ``obscurance run --method horizon --directions 16 --radius 100px`` (whole command: start-up,
  read, compute, write), the same at 800 px, and with ``--horizon-algorithm exact``;
* RVT's ``rvt.vis.sky_view_factor`` at 100 px (``pip install --no-deps rvt-py``; skipped if
  absent): on the array (the kernel alone, in-process), and as a whole command
  (``peer_rvt_svf.py``: start-up, read, compute, write as RVT's ``save_raster`` does); at
  800 px with ``--rvt-long`` (its cost is linear in the radius: 689 s);
* SAGA's Sky View Factor, ``saga_cmd ta_lighting 3`` (``apt-get install saga``; skipped if
  absent).

Targets (issue 10): whole command <= 0.2x RVT at 100 px (whole command against whole
command; the ratio to RVT's array call alone is shown too); 800 px <= 3x 100 px. Throughput in
Mpixel-directions per second, to compare with Timonen & Westerholm (2010): about 1.5
Gpixel-directions/s on a 2008 GPU. RVT and SAGA compute a simpler quantity (the sky-view
factor, no rho). Results go to stdout as a Markdown table and to
benchmarks/results-horizon.md.
"""

from __future__ import annotations

import argparse
import os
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
SHARED_DEMS = Path(os.environ.get("OBSCURANCE_SHARED_DEMS",
                                  HERE.parent.parent / "shared" / "dems"))
DEFAULT_DEM = SHARED_DEMS / "slo_ptuj_lidar1m_1000.tif"
DIRECTIONS, RADIUS_PX, LONG_RADIUS_PX = 16, 100, 800


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("dem", nargs="?", default=str(DEFAULT_DEM))
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--rvt-long", action="store_true",
                        help=f"also time RVT at {LONG_RADIUS_PX} px (over 10 minutes)")
    args = parser.parse_args()
    with rasterio.open(args.dem) as src:
        dem = src.read(1).astype(np.float32)
        res = abs(src.transform.a)
        nodata = src.nodata
    valid = np.isfinite(dem) if nodata is None else (dem != nodata)

    from obscurance.methods.horizon import horizon_obscurance

    dx = np.full(dem.shape[0], res)

    def kernel(radius_px: int, algorithm: str):
        return lambda: horizon_obscurance(dem, valid, dx, res, 1.0, radius_px * res,
                                          DIRECTIONS, 1.0 / (32 * res), algorithm=algorithm)

    cases: list[tuple[str, object]] = [
        (f"obscurance kernel (array), pyramid, {RADIUS_PX} px", kernel(RADIUS_PX, "pyramid")),
        (f"obscurance kernel (array), pyramid, {LONG_RADIUS_PX} px",
         kernel(LONG_RADIUS_PX, "pyramid")),
        (f"obscurance kernel (array), exact, {RADIUS_PX} px", kernel(RADIUS_PX, "exact")),
    ]
    for _, function in cases:
        function()  # compile / load the numba cache
    tmp = Path(tempfile.mkdtemp())
    out = tmp / "h.tif"
    command = [sys.executable, "-m", "obscurance", "run", args.dem, str(out), "--method",
               "horizon", "--directions", str(DIRECTIONS), "--overwrite", "-q"]

    def run(*extra: str):
        return lambda: subprocess.run(command + list(extra), check=True)

    cases += [
        (f"obscurance run --method horizon, {RADIUS_PX} px (command)",
         run("--radius", f"{RADIUS_PX}px")),
        (f"obscurance run --method horizon, {LONG_RADIUS_PX} px (command)",
         run("--radius", f"{LONG_RADIUS_PX}px")),
        (f"obscurance run --method horizon --horizon-algorithm exact, {RADIUS_PX} px (command)",
         run("--radius", f"{RADIUS_PX}px", "--horizon-algorithm", "exact")),
    ]
    try:
        import rvt.vis

        def rvt_svf(radius_px: int):
            return lambda: rvt.vis.sky_view_factor(dem=dem, resolution=res, compute_svf=True,
                                                   svf_n_dir=DIRECTIONS, svf_r_max=radius_px,
                                                   svf_noise=0)

        cases.append((f"RVT sky_view_factor (array), {RADIUS_PX} px", rvt_svf(RADIUS_PX)))
        rvt_command = [sys.executable, str(HERE / "peer_rvt_svf.py"), args.dem,
                       str(tmp / "rvt.tif"), "--directions", str(DIRECTIONS),
                       "--radius-px", str(RADIUS_PX)]
        cases.append((f"RVT sky_view_factor, {RADIUS_PX} px (command)",
                      lambda: subprocess.run(rvt_command, check=True)))
        if args.rvt_long:  # RVT's cost is linear in the radius: 689 s at 800 px
            cases.append((f"RVT sky_view_factor (array), {LONG_RADIUS_PX} px",
                          rvt_svf(LONG_RADIUS_PX)))
    except ImportError:
        print("RVT not installed (pip install --no-deps rvt-py): skipped")
    saga = shutil.which("saga_cmd")
    if saga:
        sdat = tmp / "dem.sdat"
        subprocess.run(["gdal_translate", "-q", "-of", "SAGA", args.dem, str(sdat)], check=True)
        saga_cmd = [saga, "-f=q", "ta_lighting", "3", "-DEM", str(tmp / "dem.sgrd"),
                    "-VISIBLE", str(tmp / "visible.sgrd"), "-METHOD", "0",
                    "-SVF", str(tmp / "svf.sgrd"), "-RADIUS", str(RADIUS_PX * res),
                    "-NDIRS", str(DIRECTIONS)]
        cases.append((f"SAGA ta_lighting 3, {RADIUS_PX} px (command)",
                      lambda: subprocess.run(saga_cmd, check=True, stdout=subprocess.DEVNULL)))
    else:
        print("saga_cmd not installed (apt-get install saga): skipped")

    times: dict[str, list[float]] = {name: [] for name, _ in cases}
    for _ in range(args.repeat):
        for name, function in cases:
            start = time.perf_counter()
            function()
            times[name].append(time.perf_counter() - start)
    shutil.rmtree(tmp, ignore_errors=True)
    med = {name: statistics.median(t) for name, t in times.items()}
    pixel_dirs = dem.size * DIRECTIONS / 1e6
    rvt_array = f"RVT sky_view_factor (array), {RADIUS_PX} px"
    rvt_command_name = f"RVT sky_view_factor, {RADIUS_PX} px (command)"
    lines = [f"{Path(args.dem).name}, {dem.shape[1]} x {dem.shape[0]} px, {DIRECTIONS} "
             f"directions; medians of {args.repeat} alternating rounds (2 shared cores: noisy):",
             "", "| tool | median wall (s) | runs (s) | Mpixel-directions/s "
             "| vs RVT command 100 px | vs RVT array 100 px |",
             "|---|---:|---|---:|---:|---:|"]

    def ratio(name: str, peer: str) -> str:
        return f"{med[name] / med[peer]:.2f}x" if peer in med else "-"

    for name, _ in cases:
        lines.append(f"| {name} | {med[name]:.2f} | {', '.join(f'{t:.2f}' for t in times[name])}"
                     f" | {pixel_dirs / med[name]:.0f} | {ratio(name, rvt_command_name)}"
                     f" | {ratio(name, rvt_array)} |")
    k100 = med[cases[0][0]]
    k800 = med[cases[1][0]]
    c100 = med[cases[3][0]]
    c800 = med[cases[4][0]]
    if rvt_command_name in med:
        lines += ["", f"Whole command at 100 px: {c100 / med[rvt_command_name]:.2f}x RVT's whole "
                  f"command, {c100 / med[rvt_array]:.2f}x RVT's array call alone "
                  "(target <= 0.2x)."]
    lines += ["", f"800 px / 100 px: kernel {k800 / k100:.2f}x, command {c800 / c100:.2f}x "
              "(target <= 3x).",
              f"Kernel throughput at 100 px: {pixel_dirs / k100:.0f} Mpixel-directions/s on "
              "this CPU, against about 1500 for Timonen & Westerholm (2010) on a 2008 GPU."]
    text = "\n".join(lines)
    print(text)
    (HERE / "results-horizon.md").write_text(text + "\n")


if __name__ == "__main__":
    main()
