"""Benchmark: `obscurance batch` on a DEM cut into tiles of many sizes vs `run` on the DEM.

One command (from the repository root, with the package installed)::

    python benchmarks/bench_batch.py [--size 4096] [--tiles 1000,512,256,128,64]
        [--baseline REV] [--repeat 1] [--relief] [--planning 100]

On the benchmark's synthetic fractal DEM (``bench_support.make_fractal_dem``, 10 m pixels),
cut into tiles of each size (float32 GeoTIFFs, DEFLATE; the last row and column of tiles
smaller where the size divides nothing), whole commands are timed in alternating rounds
(the median of ``--repeat`` rounds), with their peak RSS:

* ``obscurance run DEM`` (defaults);
* ``obscurance batch TILES -o OUT --vrt OUT.vrt`` (defaults), and the same with the package
  at git revision ``--baseline`` (exported with ``git archive`` into benchmarks/_work, run
  with it first on PYTHONPATH), when given;
* with ``--relief``: ``relief --shadows`` and ``batch --product relief --shadows`` too.

Each batch's VRT is compared with its whole run pixel for pixel. ``--planning N`` also plans
(``plan_batch``, nothing computed) a mosaic of N x N tiles of 32 px and of N/2 x N/2, in a
fresh process each, and reports the planning time and the growth of peak RSS over the
process after import.

Targets (issue 25): batch <= 1.3x run for 1024 tiles of 128 px and <= 1.6x for 4096 tiles of
64 px at 4096^2, peak RSS <= 300 MB, 1000 px tiles no slower than before.
Results go to stdout as Markdown tables and to benchmarks/results-batch.md.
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


def env_for(src: Path | None) -> dict[str, str]:
    env = dict(os.environ)
    if src is not None:
        env["PYTHONPATH"] = str(src) + os.pathsep + env.get("PYTHONPATH", "")
    return env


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


def planning(count: int) -> list[str]:
    """Plan batches of count^2 and (count/2)^2 tiles of 32 px; Markdown rows."""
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
        out = WORK / f"plan_out_{n}"
        shutil.rmtree(out, ignore_errors=True)
        proc = subprocess.run([sys.executable, "-c", PLAN_SCRIPT, str(folder), str(out)],
                              check=True, capture_output=True, text=True)
        tiles, windows, seconds, mb = proc.stdout.split()
        rows.append(f"| {n} x {n} = {tiles} | {windows} | {seconds} s | {mb} MB |")
    return rows


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--size", type=int, default=4096)
    parser.add_argument("--tiles", default="1000,512,256,128,64")
    parser.add_argument("--baseline", help="git revision of the batch to compare with")
    parser.add_argument("--baseline-tiles", help="tile sizes to time the baseline on "
                        "(default: all)")
    parser.add_argument("--repeat", type=int, default=1)
    parser.add_argument("--relief", action="store_true",
                        help="also relief --shadows and batch --product relief --shadows")
    parser.add_argument("--planning", type=int, default=0, metavar="N",
                        help="also plan N x N tiles of 32 px (and N/2 x N/2)")
    args = parser.parse_args()
    WORK.mkdir(exist_ok=True)
    dem = make_fractal_dem(WORK / f"fractal_{args.size}.tif", args.size)
    sizes = [int(s) for s in args.tiles.split(",")]
    base = baseline_source(args.baseline) if args.baseline else None
    base_sizes = ([int(s) for s in args.baseline_tiles.split(",")] if args.baseline_tiles
                  else sizes)
    py = [sys.executable, "-m", "obscurance"]
    products = [("obscurance", [], ["run"], "")] + (
        [("relief --shadows", ["--product", "relief", "--shadows"], ["relief", "--shadows"],
          "r")] if args.relief else [])
    counts = {size: cut_tiles(dem, size, WORK / f"tiles_{args.size}_{size}") for size in sizes}
    lines = [f"Batch vs run on a {args.size}^2 fractal DEM (defaults, --vrt), whole commands, "
             f"median of {args.repeat}; {os.cpu_count()} cores.", ""]
    for product, batch_extra, run_cmd, tag in products:
        cases: dict[str, tuple[list[str], dict[str, str]]] = {}
        whole = WORK / f"whole{tag}.tif"
        cases["run"] = (py + [*run_cmd[:1], str(dem), str(whole), "--overwrite",
                              *run_cmd[1:]], env_for(None))
        for size in sizes:
            for label, src in (("new", None), ("old", base)):
                if label == "old" and (base is None or size not in base_sizes):
                    continue
                out = WORK / f"out{tag}_{size}_{label}"
                cases[f"{size} {label}"] = (
                    py + ["batch", str(WORK / f"tiles_{args.size}_{size}"), "-o", str(out),
                          "--vrt", str(out) + ".vrt", "--overwrite", *batch_extra],
                    env_for(src))
        times: dict[str, list[float]] = {k: [] for k in cases}
        peaks: dict[str, float] = {k: 0.0 for k in cases}
        for _ in range(args.repeat):
            for key, (cmd, env) in cases.items():
                wall, rss, _ = timed_run(cmd, env)
                times[key].append(wall)
                peaks[key] = max(peaks[key], rss)
                print(f"{product} {key}: {wall:.2f} s, {rss:.0f} MB", flush=True)
        run_s = statistics.median(times["run"])
        lines += [f"`{' '.join(run_cmd)}`: run {run_s:.2f} s, peak RSS {peaks['run']:.0f} MB",
                  "", "| tiles | batch | ratio to run | peak RSS | VRT == run |"
                  + (" before | ratio before |" if base else ""),
                  "|---|---:|---:|---:|---|" + ("---:|---:|" if base else "")]
        for size in sizes:
            t = statistics.median(times[f"{size} new"])
            equal = same_raster(WORK / f"out{tag}_{size}_new.vrt", whole)
            row = (f"| {counts[size]} x {size} px | {t:.2f} s | {t / run_s:.2f}x | "
                   f"{peaks[f'{size} new']:.0f} MB | {'yes' if equal else 'NO'} |")
            if base:
                old = times.get(f"{size} old")
                row += (f" {statistics.median(old):.2f} s | {statistics.median(old) / run_s:.2f}x |"
                        if old else " - | - |")
            lines.append(row)
        lines.append("")
    if args.planning:
        lines += ["Planning (`plan_batch`: open every tile, index the mosaic, plan windows; "
                  "nothing computed), tiles of 32 px:", "",
                  "| tiles | windows | time | peak RSS growth |", "|---|---:|---:|---:|",
                  *planning(args.planning), ""]
    text = "\n".join(lines)
    print(text)
    (HERE / "results-batch.md").write_text(text + "\n")


if __name__ == "__main__":
    start = time.perf_counter()
    main()
    print(f"(benchmark took {time.perf_counter() - start:.0f} s)")
