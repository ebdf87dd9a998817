"""Benchmark: obscurance run vs gdaldem hillshade vs the I/O floor, side by side.

One command (from the repository root, with the package installed)::

    python benchmarks/bench.py                 # 4096^2, 8192^2, 16384^2; 3 repeats
    python benchmarks/bench.py --sizes 8192 --repeat 5

It makes synthetic fractal float32 DEMs (DEFLATE, PREDICTOR=3, 512x512 tiles) in
benchmarks/_work/ (git-ignored), then times, for each size, median wall time, peak RSS and PSS
of the whole process tree (sampled from /proc, in one more run than those timed) and the
output's size, of:

* ``gdaldem hillshade -co TILED=YES -co COMPRESS=DEFLATE`` (skipped when gdaldem is absent),
  and the same with our creation options (``PREDICTOR=2 ZLEVEL=1``);
* the I/O floor: reading the DEM and writing a byte output with the same options through our
  own reader, windows, workers and writer, with no computation: writing a constant, and
  writing the real output's values (copied from a memory-mapped array);
* ``obscurance run`` with defaults (the multiscale method, byte, DEFLATE), with ``--method
  spline``, with ``--jobs 1`` and with gdaldem's compression (``--co PREDICTOR=1 --co
  ZLEVEL=6``).

It also times the pipeline alone (in-process ``run()``, no start-up) with one and with all
workers, in alternating pairs, with the cores it keeps busy, and the stages of one
single-threaded pass (read, compute, encode, write) of the default and the spline method.
Results are printed as Markdown tables and written to benchmarks/results.md.
"""

from __future__ import annotations

import argparse
import os
import shutil
import statistics
import subprocess
import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
WORK = HERE / "_work"
sys.path.insert(0, str(HERE))

from bench_support import IOFloorMethod, make_fractal_dem, timed_run  # noqa: E402


def median_run(cmd: list[str], repeat: int, env=None, cleanup: Path | None = None):
    """Median wall time of ``repeat`` unobserved runs; peak memory from one more, sampled."""
    walls, size = [], 0
    for attempt in range(repeat + 1):
        if cleanup is not None and cleanup.exists():
            cleanup.unlink()
        wall, rss, pss = timed_run(cmd, env, sample=attempt == repeat)
        if attempt < repeat:
            walls.append(wall)
        if cleanup is not None and cleanup.exists():
            size = cleanup.stat().st_size
    return statistics.median(walls), rss, pss, walls, size


def _floor_plan(src: str, dst: str, jobs: int, values: str | None):
    from obscurance.api import WriteOptions, plan_file
    from obscurance.params import MethodOptions
    from obscurance.engine.pipeline import plan_run

    plan, _ = plan_file(src, dst, MethodOptions(), WriteOptions(jobs=jobs, overwrite=True))
    # The same windows as the default run (no halo: nothing to compute).
    return plan_run(plan.dem, IOFloorMethod(values), plan.output, plan.block_size, jobs,
                    plan.memory_limit)


def io_floor_main(src: str, dst: str, jobs: int, values: str | None) -> None:
    """Subprocess entry: the I/O floor through the real pipeline."""
    from obscurance.engine.pipeline import run

    run(_floor_plan(src, dst, jobs, values))


def real_values(src: Path, size: int, env) -> Path:
    """The float32 W of ``src`` as a .npy (for the floor that writes the real bytes)."""
    import numpy as np
    import rasterio

    npy = WORK / f"w_{size}.npy"
    if npy.exists():
        return npy
    tif = WORK / f"w_{size}.tif"
    subprocess.run([sys.executable, "-m", "obscurance", "run", str(src), str(tif), "--dtype",
                    "float32", "--overwrite", "-q"], check=True, env=env)
    with rasterio.open(tif) as ds:
        w = ds.read(1)
    w[w == -9999] = np.nan
    np.save(npy, w)
    tif.unlink()
    return npy


def pipeline_scaling(src: Path, jobs: int, repeat: int) -> dict[str, float]:
    """The in-process pipeline (``run()``: no start-up, kernels loaded) with one worker and
    with ``jobs``, in alternating pairs (this machine's speed drifts between runs): median
    wall times, the median of the pairs' speed-ups, and the cores used (CPU / wall) with
    ``jobs`` workers."""
    import resource

    from obscurance.api import WriteOptions, plan_file
    from obscurance.params import MethodOptions
    from obscurance.engine.pipeline import run

    def once(workers: int) -> tuple[float, float]:
        plan, _ = plan_file(str(src), str(WORK / "pipeline.tif"), MethodOptions(),
                            WriteOptions(jobs=workers, overwrite=True))
        usage = resource.getrusage(resource.RUSAGE_SELF)
        start = time.perf_counter()
        run(plan)
        wall = time.perf_counter() - start
        after = resource.getrusage(resource.RUSAGE_SELF)
        return wall, (after.ru_utime + after.ru_stime) - (usage.ru_utime + usage.ru_stime)

    once(jobs)  # loads the kernels and warms the page cache
    ones, manys, ratios, cores = [], [], [], []
    for _ in range(repeat):
        one, _ = once(1)
        many, cpu = once(jobs)
        ones.append(one)
        manys.append(many)
        ratios.append(one / many)
        cores.append(cpu / many)
    return {"one": statistics.median(ones), "many": statistics.median(manys),
            "speedup": statistics.median(ratios), "cores": statistics.median(cores)}


def stage_times(src: Path, method_name: str) -> dict[str, float]:
    """One single-threaded pass over the windows of a ``--jobs 1`` run, timing each stage."""
    import numpy as np

    from obscurance.api import WriteOptions, plan_file
    from obscurance.encoding import encode_with_statistics
    from obscurance.io.geotiff import AtomicGeoTIFF
    from obscurance.io.reading import DemReader
    from obscurance.params import MethodOptions
    from obscurance.engine.pipeline import cache_budget, shared_block_cache
    from obscurance.engine.tiling import crop_slices, global_origin

    out = WORK / "stages.tif"
    plan, _ = plan_file(str(src), str(out), MethodOptions(method=method_name),
                        WriteOptions(jobs=1, overwrite=True))
    method = plan.method
    origin = global_origin(plan.dem.transform)
    tasks = list(plan.tasks)
    cache = shared_block_cache(plan.dem, tasks, cache_budget(plan.memory_limit))
    t = dict.fromkeys(["read", "compute", "encode", "write"], 0.0)
    with DemReader(plan.dem, cache) as reader, AtomicGeoTIFF(plan.output, plan.dem) as writer:
        for task in tasks:
            c0 = time.perf_counter()
            target, source = task.target, task.read
            dem, valid = reader.read(source)
            c1 = time.perf_counter()
            lattice_origin = (origin[0] + int(source.row_off), origin[1] + int(source.col_off))
            w = method.compute(dem, valid, source, lattice_origin, crop_slices(target, source))
            c2 = time.perf_counter()
            values, stats = encode_with_statistics(w, plan.output.dtype, method.product)
            c3 = time.perf_counter()
            writer.write(task.window, np.ascontiguousarray(values), stats)
            c4 = time.perf_counter()
            for key, a, b in [("read", c0, c1), ("compute", c1, c2), ("encode", c2, c3),
                              ("write", c3, c4)]:
                t[key] += b - a
    return t


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--sizes", default="4096,8192,16384")
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--no-stages", action="store_true")
    parser.add_argument("--io-floor", nargs=4, metavar=("SRC", "DST", "JOBS", "VALUES"),
                        help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.io_floor:
        src, dst, jobs, values = args.io_floor
        io_floor_main(src, dst, int(jobs), None if values == "-" else values)
        return

    WORK.mkdir(exist_ok=True)
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(
        [str(HERE)] + [p for p in os.environ.get("PYTHONPATH", "").split(os.pathsep) if p]))
    exe = sys.executable
    obscurance = [exe, "-m", "obscurance", "run"]
    gdaldem = shutil.which("gdaldem")
    cores = len(os.sched_getaffinity(0))
    rows, stage_rows, pipeline_rows = [], [], []
    # Compile numba kernels (cached) before timing.
    warm = make_fractal_dem(WORK / "dem_512.tif", 512)
    timed_run(obscurance + [str(warm), str(WORK / "warm.tif"), "--overwrite", "-q"], env)

    for size in [int(s) for s in args.sizes.split(",")]:
        src = make_fractal_dem(WORK / f"dem_{size}.tif", size)
        values = real_values(src, size, env)
        mpx = size * size / 1e6
        out = WORK / f"out_{size}.tif"
        floor = [exe, str(HERE / "bench.py"), "--io-floor", str(src), str(out)]
        cases = []
        if gdaldem:
            hillshade = [gdaldem, "hillshade", "-q", "-co", "TILED=YES", "-co", "COMPRESS=DEFLATE"]
            cases.append(("gdaldem hillshade", hillshade + [str(src), str(out)]))
            cases.append(("gdaldem hillshade, our compression (PREDICTOR=2 ZLEVEL=1)",
                          hillshade + ["-co", "PREDICTOR=2", "-co", "ZLEVEL=1", str(src),
                                       str(out)]))
        cases += [
            (f"I/O floor, constant output (--jobs {cores})", floor + [str(cores), "-"]),
            (f"I/O floor, the real output's bytes (--jobs {cores})",
             floor + [str(cores), str(values)]),
            ("I/O floor, the real output's bytes (--jobs 1)", floor + ["1", str(values)]),
            (f"obscurance run (default: multiscale, --jobs {cores})",
             obscurance + [str(src), str(out), "--overwrite", "-q"]),
            (f"obscurance run --method spline (--jobs {cores})",
             obscurance + [str(src), str(out), "--overwrite", "-q", "--method", "spline"]),
            ("obscurance run --jobs 1",
             obscurance + [str(src), str(out), "--overwrite", "-q", "--jobs", "1"]),
            ("obscurance run, gdaldem's compression (--co PREDICTOR=1 --co ZLEVEL=6)",
             obscurance + [str(src), str(out), "--overwrite", "-q", "--co", "PREDICTOR=1",
                           "--co", "ZLEVEL=6"]),
        ]
        for name, cmd in cases:
            wall, rss, pss, walls, nbytes = median_run(cmd, args.repeat, env, cleanup=out)
            rows.append((size, name, wall, mpx / wall, rss, pss, nbytes, walls))
            print(f"{size}^2  {name:60s} {wall:7.2f} s  {mpx / wall:7.1f} Mpx/s  "
                  f"RSS {rss:6.0f} MB  PSS {pss:6.0f} MB  {nbytes / 1e6:6.1f} MB", flush=True)
        scaling = pipeline_scaling(src, cores, args.repeat)
        pipeline_rows.append((size, scaling))
        print(f"{size}^2  pipeline alone: --jobs 1 {scaling['one']:.2f} s, --jobs {cores} "
              f"{scaling['many']:.2f} s, speed-up {scaling['speedup']:.2f}x, "
              f"{scaling['cores']:.2f} cores busy", flush=True)
        if not args.no_stages:
            for method_name in ("multiscale", "spline"):
                stage_rows.append((f"{size}², {method_name}", stage_times(src, method_name)))

    lines = ["| DEM | command | median wall (s) | Mpixel/s | peak RSS, tree (MB) | "
             "peak PSS, tree (MB) | output (MB) | runs (s) |",
             "|---|---|---:|---:|---:|---:|---:|---|"]
    for size, name, wall, rate, rss, pss, nbytes, walls in rows:
        lines.append(f"| {size}² | {name} | {wall:.2f} | {rate:.1f} | {rss:.0f} | {pss:.0f} | "
                     f"{nbytes / 1e6:.1f} | {', '.join(f'{w:.2f}' for w in walls)} |")
    lines += ["", f"| DEM | pipeline alone, --jobs 1 (s) | pipeline alone, --jobs {cores} (s) | "
              f"speed-up (median of pairs) | cores busy with --jobs {cores} |",
              "|---|---:|---:|---:|---:|"]
    for size, sc in pipeline_rows:
        lines.append(f"| {size}² | {sc['one']:.2f} | {sc['many']:.2f} | {sc['speedup']:.2f}x | "
                     f"{sc['cores']:.2f} |")
    if stage_rows:
        keys = list(stage_rows[0][1])
        lines += ["", "| DEM | " + " | ".join(keys) + " | total | total per Mpixel |",
                  "|---|" + "---:|" * (len(keys) + 2)]
        for label, t in stage_rows:
            total = sum(t.values())
            size = int(label.split("²")[0])
            lines.append(f"| {label} | " + " | ".join(f"{v:.2f}" for v in t.values())
                         + f" | {total:.2f} | {total / (size * size / 1e6) * 1000:.1f} ms |")
        lines.append("")
        lines.append("Per-stage seconds of one single-threaded pass over the windows of a "
                     "--jobs 1 run.")
    by_case = {(size, name): wall for size, name, wall, *_ in rows}
    lines += ["", "| DEM | default (multiscale) / spline | default / gdaldem hillshade |",
              "|---|---:|---:|"]
    for size in sorted({r[0] for r in rows}):
        default = by_case.get((size, f"obscurance run (default: multiscale, --jobs {cores})"))
        spline = by_case.get((size, f"obscurance run --method spline (--jobs {cores})"))
        hill = by_case.get((size, "gdaldem hillshade"))
        lines.append(f"| {size}² | {default / spline:.2f}x | "
                     + (f"{default / hill:.2f}x |" if hill else "n/a |"))
    text = "\n".join(lines)
    print(text)
    (HERE / "results.md").write_text(text + "\n")


if __name__ == "__main__":
    main()
