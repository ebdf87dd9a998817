"""The memory bound: peak RSS of whole commands for radii and shadow lengths of 10 px to 100x
the raster, under --memory-limit.

    python benchmarks/bench_memory.py [--size 600] [--limits 128MB,1GB] [--directions 8]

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


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--size", type=int, default=600, help="raster edge in px")
    parser.add_argument("--limits", default="128MB,1GB", help="--memory-limit values")
    parser.add_argument("--directions", type=int, default=8)
    parser.add_argument("--jobs", type=int, default=2)
    opts = parser.parse_args()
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
