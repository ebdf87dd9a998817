"""The memory bound: peak RSS of whole commands for radii and shadow lengths of 10 px to 100x
the raster, under --memory-limit; and of the first, compiling run.

    python benchmarks/bench_memory.py [--size 600] [--limits 128MB,1GB] [--directions 8]
    python benchmarks/bench_memory.py --first-run [--baseline-src DIR]

``--first-run`` (the targets of issues 26 and 22): ``obscurance run`` on an empty kernel
cache (a new ``OBSCURANCE_CACHE_DIR``, as after installing) and then warm, for a 64 x 64 px
DEM at ``--memory-limit`` 16MB, 64MB and 128MB and for the 8192 x 8192 px benchmark DEM of
benchmarks/bench.py at the default limit; the peak RSS (and PSS) of the whole process tree,
sampled every 10 ms (bench_support.timed_run). Targets: every first run within the warm tiny
run's peak (the fixed cost) + the limit + 20 MB; the 8192² one <= 300 MB first and warm.
``--baseline-src DIR`` runs the same with ``PYTHONPATH=DIR`` (another checkout's ``src``)
beside, alternating, for an A/B comparison. Results go to benchmarks/results-memory-first.md.

For each option value the command runs once as a subprocess; its peak RSS is the kernel's
``ru_maxrss`` of that child (the whole process: libraries, numba, GDAL's cache, the windows).
The process's fixed size is measured the same way on a 64 x 64 px DEM. A run that cannot fit
one window stops before computing with a one-line error: the table shows it as "refused".
Results go to stdout as a Markdown table and to benchmarks/results-memory.md.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))

from bench_support import make_fractal_dem  # noqa: E402


def peak_rss(args: list[str]) -> tuple[float, float, int, str]:
    """(peak RSS MB, seconds, exit status, last stderr line) of ``obscurance ARGS``."""
    start = time.perf_counter()
    proc = subprocess.Popen([sys.executable, "-m", "obscurance", *args],
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    stderr = proc.stderr.read()
    _, status, usage = os.wait4(proc.pid, 0)
    proc.returncode = os.waitstatus_to_exitcode(status)
    seconds = time.perf_counter() - start
    lines = [line.strip() for line in stderr.splitlines() if line.strip()]
    windows = next((line for line in lines if line.startswith("windows of")), "")
    last = lines[-1] if lines else ""
    return usage.ru_maxrss / 1024.0, seconds, proc.returncode, windows if proc.returncode == 0 \
        else last


def first_runs(baseline_src: str | None) -> None:
    """The ``--first-run`` table (see the module docstring)."""
    from bench_support import timed_run

    work = HERE / "_work"
    work.mkdir(exist_ok=True)
    tiny = make_fractal_dem(work / "dem_64.tif", 64)
    big = make_fractal_dem(work / "dem_8192.tif", 8192)
    variants = {"this checkout": None} if baseline_src is None else {
        "this checkout": None, "baseline": baseline_src}
    cases = [(tiny, "16MB"), (tiny, "64MB"), (tiny, "128MB"), (big, None)]
    base_env = {k: v for k, v in os.environ.items()
                if k not in ("OBSCURANCE_NO_PRECOMPILE", "PYTHONDONTWRITEBYTECODE")}
    rows = []
    for dem, limit in cases:
        for variant, src in variants.items():  # alternating: the machine's speed drifts
            env = dict(base_env, OBSCURANCE_CACHE_DIR=tempfile.mkdtemp(prefix="first-run-"))
            if src:
                env["PYTHONPATH"] = src
            cmd = [sys.executable, "-m", "obscurance", "run", str(dem),
                   str(work / "first_out.tif"), "--overwrite", "-q",
                   *(["--memory-limit", limit] if limit else [])]
            first = timed_run(cmd, env=env)
            warm = timed_run(cmd, env=env)
            tiny_warm = warm if dem == tiny else timed_run(
                [sys.executable, "-m", "obscurance", "run", str(tiny),
                 str(work / "first_out.tif"), "--overwrite", "-q"], env=env)
            rows.append((variant, dem, limit, first, warm, tiny_warm))
            print(rows[-1], flush=True)
    load = os.getloadavg()[0]
    lines = [f"`python benchmarks/bench_memory.py --first-run"
             f"{' --baseline-src ' + baseline_src if baseline_src else ''}`: peak RSS (PSS) of "
             f"the process tree, MB; first run on an empty kernel cache, then warm; load "
             f"average {load:.1f} at the end on {os.cpu_count()} cores.", "",
             "| variant | DEM | --memory-limit | first run: s | first: peak RSS (PSS) | "
             "warm: peak RSS (PSS) | warm tiny (fixed) | bound | first within |",
             "|---|---|---|---:|---:|---:|---:|---:|---|"]
    for variant, dem, limit, first, warm, tiny_warm in rows:
        if limit is None:
            bound, name = 300.0, f"{dem.stem} (8192²)"
        else:
            bound = tiny_warm[1] + float(limit[:-2]) + 20.0
            name = f"{dem.stem} (64²)"
        lines.append(f"| {variant} | {name} | {limit or 'default (128MB)'} | {first[0]:.1f} | "
                     f"{first[1]:.0f} ({first[2]:.0f}) | {warm[1]:.0f} ({warm[2]:.0f}) | "
                     f"{tiny_warm[1]:.0f} | {bound:.0f} | "
                     f"{'yes' if first[1] <= bound and warm[1] <= bound else 'NO'} |")
    text = "\n".join(lines)
    print(text)
    (HERE / "results-memory-first.md").write_text(text + "\n")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--size", type=int, default=600, help="raster edge in px")
    parser.add_argument("--limits", default="128MB,1GB", help="--memory-limit values")
    parser.add_argument("--directions", type=int, default=8)
    parser.add_argument("--jobs", type=int, default=2)
    parser.add_argument("--first-run", action="store_true",
                        help="the first (compiling) run's table instead")
    parser.add_argument("--baseline-src", help="with --first-run: another checkout's src/")
    opts = parser.parse_args()
    if opts.first_run:
        first_runs(opts.baseline_src)
        return
    work = Path(tempfile.mkdtemp(prefix="obscurance-bench-memory-"))
    dem = make_fractal_dem(work / f"dem{opts.size}.tif", opts.size)
    tiny = make_fractal_dem(work / "tiny.tif", 64)
    fixed, _, _, _ = peak_rss(["run", str(tiny), str(work / "tiny_out.tif"), "-q", "-j", "1"])
    lengths = [10, 100, opts.size, 10 * opts.size, 100 * opts.size]
    rows = []
    for limit in opts.limits.split(","):
        for label, command, option, extra in (
                ("horizon --radius", "run", "--radius",
                 ["--method", "horizon", "--directions", str(opts.directions)]),
                ("relief --shadows --shadow-length", "relief", "--shadow-length",
                 ["--shadows", "--light", "315,20"])):
            for px in lengths:
                value = f"{px}" if option == "--radius" else f"{px}px"
                out = work / "out.tif"
                rss, seconds, status, note = peak_rss(
                    [command, str(dem), str(out), "--overwrite", option, value,
                     "--memory-limit", limit, "-j", str(opts.jobs), *extra])
                limit_mb = float(limit.rstrip("MBGB")) * (1024 if limit.endswith("GB") else 1)
                rows.append((label, limit, px, px / opts.size, rss, rss - fixed,
                             rss - fixed <= limit_mb, seconds, status, note))
                print(rows[-1], flush=True)
    lines = [f"Peak RSS of whole commands on a {opts.size} x {opts.size} px float32 DEM "
             f"(`--jobs {opts.jobs}`; the process's fixed size, measured on a 64 px DEM, is "
             f"{fixed:.0f} MB).", "",
             "| command | --memory-limit | length (px) | × raster | peak RSS (MB) | "
             "above fixed (MB) | within limit | s | outcome |",
             "|---|---|---:|---:|---:|---:|---|---:|---|"]
    for label, limit, px, ratio, rss, above, within, seconds, status, note in rows:
        outcome = note if status == 0 else f"refused (exit {status}): {note[:90]}"
        lines.append(f"| {label} | {limit} | {px} | {ratio:g} | {rss:.0f} | {above:.0f} | "
                     f"{'yes' if within else 'NO'} | {seconds:.1f} | {outcome} |")
    text = "\n".join(lines)
    print(text)
    (HERE / "results-memory.md").write_text(text + "\n")


if __name__ == "__main__":
    np.seterr(all="ignore")
    main()
