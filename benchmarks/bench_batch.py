"""Benchmark: `obscurance batch` on a DEM cut into tiles of many sizes vs `run` on the DEM.

One command (from the repository root, with the package installed)::

    python benchmarks/bench_batch.py [--size 4096] [--tiles 1000,512,256,128,64]
        [--baseline REV] [--baseline-tiles SIZES] [--relief-baseline-tiles SIZES]
        [--revision REV] [--repeat 1] [--relief | --relief-only] [--planning 100]

On the benchmark's synthetic fractal DEM (``bench_support.make_fractal_dem``, 10 m pixels),
cut into tiles of each size (float32 GeoTIFFs, DEFLATE; the last row and column of tiles
smaller where the size divides nothing), whole commands are timed in alternating rounds
(the median of ``--repeat`` rounds), with their peak RSS:

* ``obscurance run DEM`` (defaults);
* ``obscurance batch TILES -o OUT --vrt OUT.vrt`` (defaults) into an empty folder (emptied,
  untimed, before each batch: a batch creates its outputs), and the same with the package
  at git revision ``--baseline`` (exported with ``git archive`` into benchmarks/_work, run
  with it first on PYTHONPATH), when given; ``--revision`` times another revision than the
  working tree as the new one (so that the tree can change while the benchmark runs);
* with ``--relief``: ``relief --shadows`` and ``batch --product relief --shadows`` too.

Each batch's VRT is compared with its whole run pixel for pixel. ``--planning N`` also plans
(``plan_batch``, nothing computed) a mosaic of N x N tiles of 32 px and of N/2 x N/2, in a
fresh process each (new and baseline alternately), and reports the planning time and the
growth of peak RSS over the process after import. The per-file floor is what any batch
over rasterio does per file, timed in this process: describe each tile (one open, its CRS
read), create, write and close its output.

Targets (issue 25): batch <= 1.3x run for 1024 tiles of 128 px and <= 1.6x for 4096 tiles of
64 px at 4096^2, peak RSS <= 300 MB, 1000 px tiles no slower than before.
Results go to stdout as Markdown tables and to benchmarks/results-batch.md.
"""

from __future__ import annotations

import argparse
import os
import resource
import shutil
import statistics
import subprocess
import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
REPO = HERE.parent
WORK = HERE / "_work"
sys.path.insert(0, str(HERE))

from bench_support import make_fractal_dem, timed_run  # noqa: E402


def cut_tiles(dem: Path, size: int, folder: Path) -> int:
    """Cut ``dem`` into tiles of ``size`` px in ``folder`` (kept between runs)."""
    import rasterio
    from rasterio.windows import Window

    done = folder / ".complete"
    if done.exists():
        return len(list(folder.glob("*.tif")))
    shutil.rmtree(folder, ignore_errors=True)
    folder.mkdir(parents=True)
    count = 0
    with rasterio.open(dem) as src:
        profile = src.profile
        for row in range(0, src.height, size):
            for col in range(0, src.width, size):
                window = Window(col, row, min(size, src.width - col),
                                min(size, src.height - row))
                tiled = window.width >= 256 and window.height >= 256
                p = dict(profile, width=int(window.width), height=int(window.height),
                         transform=src.window_transform(window), tiled=tiled)
                if tiled:
                    p.update(blockxsize=256, blockysize=256)
                else:
                    p.pop("blockxsize", None)
                    p.pop("blockysize", None)
                with rasterio.open(folder / f"t_{row:05d}_{col:05d}.tif", "w", **p) as dst:
                    dst.write(src.read(1, window=window), 1)
                count += 1
    done.write_text("")
    return count


def baseline_source(rev: str) -> Path:
    """The package at git revision ``rev``, exported into the work folder."""
    target = WORK / f"baseline-{rev}"
    if not (target / "src" / "obscurance").exists():
        target.mkdir(parents=True, exist_ok=True)
        archive = subprocess.run(["git", "-C", str(REPO), "archive", rev, "src"],
                                 check=True, capture_output=True).stdout
        subprocess.run(["tar", "-x", "-C", str(target)], input=archive, check=True)
    return target / "src"


#: The package timed as "new": the working tree (None), or ``--revision`` exported.
NEW_SOURCE: Path | None = None


def env_for(src: Path | None) -> dict[str, str]:
    env = dict(os.environ)
    if src is not None:
        env["PYTHONPATH"] = str(src) + os.pathsep + env.get("PYTHONPATH", "")
    return env


def cpu_children() -> float:
    usage = resource.getrusage(resource.RUSAGE_CHILDREN)
    return usage.ru_utime + usage.ru_stime


def timed(cmd: list[str], env: dict[str, str]) -> tuple[float, float, float]:
    """(wall s, CPU s of the process tree, peak RSS MB) of one whole command."""
    before = cpu_children()
    wall, rss, _ = timed_run(cmd, env)
    return wall, cpu_children() - before, rss


def warm_up(py: list[str], env: dict[str, str], relief: bool) -> None:
    """Run a tiny batch once so that numba's caches (next to the sources) are compiled."""
    tiles = REPO / "sample_dems" / "synthetic_tiles"
    out = WORK / "warm"
    variants = [[]] + ([["--product", "relief", "--shadows"]] if relief else [])
    for extra in variants:
        subprocess.run(py + ["batch", str(tiles), "-o", str(out), "--overwrite", "-q", *extra],
                       env=env, check=True, capture_output=True)
        subprocess.run(py + ["relief" if extra else "run", str(tiles / "tile_r0_c0.tif"),
                             str(out / "one.tif"), "--overwrite", "-q",
                             *(["--shadows"] if extra else [])],
                       env=env, check=True, capture_output=True)


def file_floor(folder: Path, out: Path) -> tuple[float, float]:
    """(wall s, CPU s) of the per-file work alone, in this process: open each tile (its size,
    grid and CRS, as describing it does), create its output with our creation options from
    that, write, close: what no batch over these files through rasterio avoids."""
    import numpy as np
    import rasterio

    from obscurance.io.geotiff import creation_options
    from obscurance.io.reading import GDAL_ENV
    from obscurance.engine.tilewriters import OutputBlocks

    shutil.rmtree(out, ignore_errors=True)
    out.mkdir(parents=True)
    blocks = OutputBlocks(creation_options({}, "uint8"), {})
    wall, cpu = time.perf_counter(), time.process_time()
    with rasterio.Env(**GDAL_ENV):
        for path in sorted(folder.glob("*.tif")):
            with rasterio.open(path) as src:
                profile = dict(driver="GTiff", width=src.width, height=src.height, count=1,
                               dtype="uint8", crs=src.crs, transform=src.transform, nodata=0,
                               **blocks.options(src.width, src.height))
            with rasterio.open(out / path.name, "w", **profile) as dst:
                dst.write(np.full((src.height, src.width), 128, dtype=np.uint8), 1)
    return time.perf_counter() - wall, time.process_time() - cpu


def same_raster(a: Path, b: Path) -> bool:
    import numpy as np
    import rasterio

    with rasterio.open(a) as x, rasterio.open(b) as y:
        return x.transform == y.transform and np.array_equal(x.read(1), y.read(1))


PLAN_SCRIPT = r"""
import resource, sys, time
from obscurance import MethodOptions, WriteOptions
from obscurance.batch import BatchOptions, plan_batch
def rss():
    with open("/proc/self/status") as fh:
        return next(int(l.split()[1]) for l in fh if l.startswith("VmHWM:")) / 1024
before = rss()
start = time.perf_counter()
plan, _ = plan_batch([sys.argv[1]], MethodOptions(), WriteOptions(), BatchOptions(sys.argv[2]))
seconds = time.perf_counter() - start
print(len(plan.mosaic.tiles), len(plan.tasks), f"{seconds:.3f}", f"{rss() - before:.1f}")
"""


def planning(count: int, base: Path | None) -> list[str]:
    """Plan batches of count^2 and (count/2)^2 tiles of 32 px (with the package of the
    working tree, or ``--revision``, and at ``base`` if given, alternately); Markdown rows."""
    import numpy as np
    import rasterio
    from rasterio.transform import from_origin

    rows = []
    for n in (count // 2, count):
        folder = WORK / f"plan_{n}x{n}"
        if not (folder / ".complete").exists():
            shutil.rmtree(folder, ignore_errors=True)
            folder.mkdir(parents=True)
            z = np.random.default_rng(1).random((32, 32), dtype=np.float32) * 100
            for i in range(n):
                for j in range(n):
                    with rasterio.open(folder / f"t_{i:04d}_{j:04d}.tif", "w", driver="GTiff",
                                       width=32, height=32, count=1, dtype="float32",
                                       crs="EPSG:32633", nodata=-9999,
                                       transform=from_origin(400000 + j * 320,
                                                             5300000 - i * 320, 10, 10)
                                       ) as dst:
                        dst.write(z, 1)
            (folder / ".complete").write_text("")
        cells = []
        for src in [NEW_SOURCE] + ([base] if base is not None else []):
            out = WORK / f"plan_out_{n}"
            shutil.rmtree(out, ignore_errors=True)
            proc = subprocess.run([sys.executable, "-c", PLAN_SCRIPT, str(folder), str(out)],
                                  check=True, capture_output=True, text=True, env=env_for(src))
            tiles, windows, seconds, mb = proc.stdout.split()
            cells += [f"{seconds} s", f"{mb} MB"]
        rows.append(f"| {n} x {n} = {tiles} | {windows} | " + " | ".join(cells) + " |")
    return rows


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--size", type=int, default=4096)
    parser.add_argument("--tiles", default="1000,512,256,128,64")
    parser.add_argument("--baseline", help="git revision of the batch to compare with")
    parser.add_argument("--baseline-tiles", help="tile sizes to time the baseline on "
                        "(default: all)")
    parser.add_argument("--relief-baseline-tiles", help="the same for the relief commands "
                        "(default: as --baseline-tiles)")
    parser.add_argument("--revision", help="git revision to time as the new batch "
                        "(default: the working tree)")
    parser.add_argument("--repeat", type=int, default=1)
    parser.add_argument("--relief", action="store_true",
                        help="also relief --shadows and batch --product relief --shadows")
    parser.add_argument("--relief-only", action="store_true",
                        help="only the relief commands (not the default product)")
    parser.add_argument("--planning", type=int, default=0, metavar="N",
                        help="also plan N x N tiles of 32 px (and N/2 x N/2)")
    args = parser.parse_args()
    WORK.mkdir(exist_ok=True)
    dem = make_fractal_dem(WORK / f"fractal_{args.size}.tif", args.size)
    sizes = [int(s) for s in args.tiles.split(",")]
    base = baseline_source(args.baseline) if args.baseline else None
    global NEW_SOURCE
    NEW_SOURCE = baseline_source(args.revision) if args.revision else None
    base_sizes = ([int(s) for s in args.baseline_tiles.split(",")] if args.baseline_tiles
                  else sizes)
    relief_base_sizes = ([int(s) for s in args.relief_baseline_tiles.split(",")]
                         if args.relief_baseline_tiles else base_sizes)
    py = [sys.executable, "-m", "obscurance"]
    args.relief = args.relief or args.relief_only
    products = ([] if args.relief_only else [("obscurance", [], ["run"], "")]) + (
        [("relief --shadows", ["--product", "relief", "--shadows"], ["relief", "--shadows"],
          "r")] if args.relief else [])
    counts = {size: cut_tiles(dem, size, WORK / f"tiles_{args.size}_{size}") for size in sizes}
    warm_up(py, env_for(NEW_SOURCE), args.relief)
    if base is not None:
        warm_up(py, env_for(base), args.relief)
    load = os.getloadavg()[0]
    lines = [f"Batch vs run on a {args.size}^2 fractal DEM (defaults, --vrt), whole commands, "
             f"median of {args.repeat}; {os.cpu_count()} cores, load average {load:.1f} at "
             "the start.", ""]
    for product, batch_extra, run_cmd, tag in products:
        cases: dict[str, tuple[list[str], dict[str, str]]] = {}
        whole = WORK / f"whole{tag}.tif"
        cases["run"] = (py + [*run_cmd[:1], str(dem), str(whole), "--overwrite",
                              *run_cmd[1:]], env_for(NEW_SOURCE))
        for size in sizes:
            for label, src in (("new", NEW_SOURCE), ("old", base)):
                timed_sizes = relief_base_sizes if tag else base_sizes
                if label == "old" and (base is None or size not in timed_sizes):
                    continue
                out = WORK / f"out{tag}_{size}_{label}"
                cases[f"{size} {label}"] = (
                    py + ["batch", str(WORK / f"tiles_{args.size}_{size}"), "-o", str(out),
                          "--vrt", str(out) + ".vrt", *batch_extra],
                    env_for(src))
        times: dict[str, list[float]] = {k: [] for k in cases}
        cpus: dict[str, list[float]] = {k: [] for k in cases}
        peaks: dict[str, float] = {k: 0.0 for k in cases}
        for _ in range(args.repeat):
            for key, (cmd, env) in cases.items():
                if cmd[3] == "batch":  # into an empty folder, as a batch is run
                    shutil.rmtree(cmd[cmd.index("-o") + 1], ignore_errors=True)
                wall, cpu, rss = timed(cmd, env)
                times[key].append(wall)
                cpus[key].append(cpu)
                peaks[key] = max(peaks[key], rss)
                print(f"{product} {key}: {wall:.2f} s, CPU {cpu:.2f} s, {rss:.0f} MB",
                      flush=True)
        run_s, run_cpu = statistics.median(times["run"]), statistics.median(cpus["run"])
        lines += [f"`{' '.join(run_cmd)}` on the whole DEM: {run_s:.2f} s (CPU {run_cpu:.2f} s), "
                  f"peak RSS {peaks['run']:.0f} MB", "",
                  "| tiles | batch | ratio to run | CPU ratio | peak RSS | VRT == run |"
                  + (" before | ratio before | CPU ratio before |" if base else ""),
                  "|---|---:|---:|---:|---:|---|" + ("---:|---:|---:|" if base else "")]
        for size in sizes:
            t = statistics.median(times[f"{size} new"])
            c = statistics.median(cpus[f"{size} new"])
            equal = same_raster(WORK / f"out{tag}_{size}_new.vrt", whole)
            row = (f"| {counts[size]} x {size} px | {t:.2f} s | {t / run_s:.2f}x | "
                   f"{c / run_cpu:.2f}x | {peaks[f'{size} new']:.0f} MB | "
                   f"{'yes' if equal else 'NO'} |")
            if base:
                old = times.get(f"{size} old")
                if old:
                    o, oc = statistics.median(old), statistics.median(cpus[f"{size} old"])
                    equal_old = same_raster(WORK / f"out{tag}_{size}_old.vrt", whole)
                    row += (f" {o:.2f} s | {o / run_s:.2f}x | {oc / run_cpu:.2f}x"
                            f"{'' if equal_old else ' (VRT differs)'} |")
                else:
                    row += " - | - | - |"
            lines.append(row)
        lines.append("")
        if not tag:
            floor_rows = []
            for size in sizes:
                wall, cpu = file_floor(WORK / f"tiles_{args.size}_{size}", WORK / "floor")
                floor_rows.append(f"| {counts[size]} x {size} px | {wall:.2f} s | "
                                  f"{wall / run_s:.2f}x | {cpu:.2f} s | {cpu / run_cpu:.2f}x |")
            lines += ["The per-file floor (in one process, through rasterio: open each tile "
                      "(its grid and CRS), create, write and close its output; no computation),"
                      " against the same run:", "",
                      "| tiles | floor | ratio to run | floor CPU | CPU ratio |",
                      "|---|---:|---:|---:|---:|", *floor_rows, ""]
    if args.planning:
        head = "| tiles | windows | time | peak RSS growth |" + (
            " time before | peak RSS growth before |" if base else "")
        lines += ["Planning (`plan_batch`: open every tile, index the mosaic, plan windows; "
                  "nothing computed), tiles of 32 px:", "", head,
                  "|---|---:|---:|---:|" + ("---:|---:|" if base else ""),
                  *planning(args.planning, base), ""]
    text = "\n".join(lines)
    print(text)
    (HERE / "results-batch.md").write_text(text + "\n")


if __name__ == "__main__":
    start = time.perf_counter()
    main()
    print(f"(benchmark took {time.perf_counter() - start:.0f} s)")
