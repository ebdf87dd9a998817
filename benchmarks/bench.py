"""Benchmark: obscurance run vs gdaldem hillshade vs the I/O floor, side by side.

One command (from the repository root, with the package installed)::

    python benchmarks/bench.py                 # 4096^2, 8192^2, 16384^2; 3 repeats
    python benchmarks/bench.py --sizes 8192 --repeat 5

It makes synthetic fractal float32 DEMs (DEFLATE, PREDICTOR=3, 512x512 tiles) in
benchmarks/_work/ (git-ignored), then times, for each size, median wall time and peak RSS of
the whole process tree (RSS and PSS, sampled every 20 ms from /proc) of:

* ``gdaldem hillshade -co TILED=YES -co COMPRESS=DEFLATE`` (skipped when gdaldem is absent);
* the I/O floor: reading the DEM and writing a byte output with the same options through our
  own reader, windows, worker pool and writer, with no computation;
* ``obscurance run`` with defaults (byte, DEFLATE) and with ``--jobs 1``.

It also reports per-stage times of one in-process pass (read, fit, interpolate, encode,
transfer = pickling a window's result, write). Results are printed as a Markdown table and
written to benchmarks/results.md.
"""

from __future__ import annotations

import argparse
import os
import pickle
import shutil
import statistics
import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
WORK = HERE / "_work"
sys.path.insert(0, str(HERE))

from bench_support import IOFloorMethod, make_fractal_dem, timed_run  # noqa: E402


def median_run(cmd: list[str], repeat: int, env=None, cleanup: Path | None = None):
    walls, rss, pss = [], [], []
    for _ in range(repeat):
        if cleanup is not None and cleanup.exists():
            cleanup.unlink()
        wall, peak_rss, peak_pss = timed_run(cmd, env)
        walls.append(wall)
        rss.append(peak_rss)
        pss.append(peak_pss)
    return statistics.median(walls), max(rss), max(pss), walls


def io_floor_main(src: str, dst: str, jobs: int) -> None:
    """Subprocess entry: the I/O floor through the real pipeline."""
    from obscurance.api import WriteOptions, plan_file
    from obscurance.params import MethodOptions
    from obscurance.pipeline import RunPlan, run

    plan, _ = plan_file(src, dst, MethodOptions(), WriteOptions(jobs=jobs, overwrite=True))
    # The same windows as the default run (no halo: nothing to compute).
    run(RunPlan(plan.dem, IOFloorMethod(), plan.output, plan.resolved_block_size(), plan.jobs,
                plan.memory_limit))


def stage_times(src: Path) -> dict[str, float]:
    """One in-process pass over all windows, timing each stage."""
    import numpy as np

    from obscurance.api import WriteOptions, plan_file
    from obscurance.io import AtomicGeoTIFF, DemReader
    from obscurance.methods import spline
    from obscurance.params import MethodOptions
    from obscurance.encoding import encode
    from obscurance.tiling import crop_slices, global_origin, output_windows, read_window

    out = WORK / "stages.tif"
    plan, _ = plan_file(str(src), str(out), MethodOptions(), WriteOptions(jobs=1, overwrite=True))
    method = plan.method
    params = method.params
    origin = global_origin(plan.dem.transform)
    t = dict.fromkeys(["read", "fit", "interpolate", "encode", "transfer", "write"], 0.0)
    with DemReader(plan.dem) as reader, AtomicGeoTIFF(plan.output, plan.dem) as writer:
        for window in output_windows(plan.dem.width, plan.dem.height, plan.resolved_block_size()):
            c0 = time.perf_counter()
            source = read_window(window, method.halo(), method.lattice(), origin)
            dem, valid = reader.read(source)
            c1 = time.perf_counter()
            lattice_origin = (origin[0] + int(source.row_off), origin[1] + int(source.col_off))
            pivots = spline.spline_pivots(dem, valid, params, lattice_origin)
            c2 = time.perf_counter()
            w = spline.evaluate_obscurance(dem, valid, pivots, params, crop_slices(window, source))
            c3 = time.perf_counter()
            values = encode(w, plan.output.dtype)
            c4 = time.perf_counter()
            values = pickle.loads(pickle.dumps((window, values)))[1]
            c5 = time.perf_counter()
            writer.write(window, np.ascontiguousarray(values))
            c6 = time.perf_counter()
            for key, a, b in [("read", c0, c1), ("fit", c1, c2), ("interpolate", c2, c3),
                              ("encode", c3, c4), ("transfer", c4, c5), ("write", c5, c6)]:
                t[key] += b - a
    return t


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--sizes", default="4096,8192,16384")
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--no-stages", action="store_true")
    parser.add_argument("--io-floor", nargs=3, metavar=("SRC", "DST", "JOBS"), help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.io_floor:
        io_floor_main(args.io_floor[0], args.io_floor[1], int(args.io_floor[2]))
        return

    WORK.mkdir(exist_ok=True)
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(
        [str(HERE)] + [p for p in os.environ.get("PYTHONPATH", "").split(os.pathsep) if p]))
    exe = sys.executable
    obscurance = [exe, "-m", "obscurance", "run"]
    gdaldem = shutil.which("gdaldem")
    cores = len(os.sched_getaffinity(0))
    rows = []
    stage_rows = []
    # Compile numba kernels (cached) before timing.
    warm = make_fractal_dem(WORK / "dem_512.tif", 512)
    timed_run(obscurance + [str(warm), str(WORK / "warm.tif"), "--overwrite", "-q"], env)

    for size in [int(s) for s in args.sizes.split(",")]:
        src = make_fractal_dem(WORK / f"dem_{size}.tif", size)
        mpx = size * size / 1e6
        out = WORK / f"out_{size}.tif"
        cases = []
        if gdaldem:
            cases.append(("gdaldem hillshade", [gdaldem, "hillshade", "-q", "-co", "TILED=YES",
                                                "-co", "COMPRESS=DEFLATE", str(src), str(out)]))
        cases.append((f"I/O floor (--jobs {cores})",
                      [exe, str(HERE / "bench.py"), "--io-floor", str(src), str(out), str(cores)]))
        cases.append(("I/O floor (--jobs 1)",
                      [exe, str(HERE / "bench.py"), "--io-floor", str(src), str(out), "1"]))
        cases.append((f"obscurance run (default, --jobs {cores})",
                      obscurance + [str(src), str(out), "--overwrite", "-q"]))
        cases.append(("obscurance run --jobs 1",
                      obscurance + [str(src), str(out), "--overwrite", "-q", "--jobs", "1"]))
        # Compression costs the single writer most of its time: the same at DEFLATE level 1.
        if gdaldem:
            cases.append(("gdaldem hillshade -co ZLEVEL=1",
                          [gdaldem, "hillshade", "-q", "-co", "TILED=YES", "-co",
                           "COMPRESS=DEFLATE", "-co", "ZLEVEL=1", str(src), str(out)]))
        cases.append((f"obscurance run --co ZLEVEL=1 (--jobs {cores})",
                      obscurance + [str(src), str(out), "--overwrite", "-q", "--co", "ZLEVEL=1"]))
        for name, cmd in cases:
            wall, rss, pss, walls = median_run(cmd, args.repeat, env, cleanup=out)
            rows.append((size, name, wall, mpx / wall, rss, pss, walls))
            print(f"{size}^2  {name:40s} {wall:7.2f} s  {mpx / wall:7.1f} Mpx/s  "
                  f"RSS {rss:6.0f} MB  PSS {pss:6.0f} MB", flush=True)
        if not args.no_stages and size <= 8192:
            stage_rows.append((size, stage_times(src)))

    lines = ["| DEM | command | median wall (s) | Mpixel/s | peak RSS, tree (MB) | "
             "peak PSS, tree (MB) | runs (s) |",
             "|---|---|---:|---:|---:|---:|---|"]
    for size, name, wall, rate, rss, pss, walls in rows:
        lines.append(f"| {size}² | {name} | {wall:.2f} | {rate:.1f} | {rss:.0f} | {pss:.0f} | "
                     f"{', '.join(f'{w:.2f}' for w in walls)} |")
    if stage_rows:
        lines += ["", "| DEM | " + " | ".join(stage_rows[0][1]) + " | total |",
                  "|---|" + "---:|" * (len(stage_rows[0][1]) + 1)]
        for size, t in stage_rows:
            lines.append(f"| {size}² | " + " | ".join(f"{v:.2f}" for v in t.values())
                         + f" | {sum(t.values()):.2f} |")
        lines.append("")
        lines.append("Per-stage seconds of one in-process pass (--jobs 1), summed over windows.")
    text = "\n".join(lines)
    print(text)
    (HERE / "results.md").write_text(text + "\n")


if __name__ == "__main__":
    main()
