"""Benchmark: `obscurance relief` with and without cast shadows vs `obscurance run`, one run.

One command (from the repository root, with the package installed)::

    python benchmarks/bench_relief.py [--size 4096] [--repeat 3] [--method multiscale]

On the benchmark's synthetic fractal DEM (``benchmarks/bench_support.make_fractal_dem``,
10 m pixels, 100..1600 m), whole commands timed in alternating rounds (the machine's speed
drifts between runs; each case's median over the rounds), the W method given explicitly:

* ``obscurance run --method M``;
* ``obscurance relief --method M`` (default light 315,45);
* ``obscurance relief --method M --shadows`` (default shadow length: the DEM has no band
  statistics, so its elevation range is read whole first);
* the same on a copy of the DEM whose band has exact statistics (``STATISTICS_MINIMUM`` /
  ``MAXIMUM``, as ``gdalinfo -stats`` or many producers write them): no range pass;
* ``... --shadows --light 315,20`` (a low sun: longer shadows);
* ``... --shadows --multidirectional`` and ``... --shadows`` with two ``--light``s (the cost of
  shadows grows linearly with the number of lights);
* ``gdaldem hillshade -co TILED=YES -co COMPRESS=DEFLATE`` when gdaldem is installed.

Targets (issue 10): ``relief --shadows`` <= 1.3x ``relief``; ``relief`` <= 1.5x ``run``.
Results go to stdout as a Markdown table and to benchmarks/results-relief.md.
"""

from __future__ import annotations

import argparse
import shutil
import statistics
import subprocess
import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
WORK = HERE / "_work"
sys.path.insert(0, str(HERE))

from bench_support import make_fractal_dem  # noqa: E402


def with_statistics(src: Path, path: Path) -> Path:
    """A copy of ``src`` whose band carries its exact minimum and maximum as statistics."""
    import rasterio

    if not path.exists():
        tmp = path.with_suffix(".partial.tif")
        shutil.copyfile(src, tmp)
        with rasterio.open(tmp, "r+") as dst:
            z = dst.read(1)
            z = z[z != dst.nodata]
            dst.update_tags(1, STATISTICS_MINIMUM=f"{float(z.min()):.17g}",
                            STATISTICS_MAXIMUM=f"{float(z.max()):.17g}")
        tmp.replace(path)
    return path


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--size", type=int, default=4096)
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--method", default="multiscale")
    args = parser.parse_args()
    WORK.mkdir(exist_ok=True)
    src = make_fractal_dem(WORK / f"dem_{args.size}.tif", args.size)
    stated = with_statistics(src, WORK / f"dem_{args.size}_stats.tif")
    out = WORK / "relief_out.tif"
    exe = [sys.executable, "-m", "obscurance"]
    common = [str(src), str(out), "--method", args.method, "--overwrite", "-q"]
    cases = [
        ("run", exe + ["run"] + common),
        ("relief", exe + ["relief"] + common),
        ("relief --shadows", exe + ["relief"] + common + ["--shadows"]),
        ("relief --shadows, DEM with band statistics", exe + ["relief", str(stated)]
         + common[1:] + ["--shadows"]),
        ("relief --shadows --light 315,20", exe + ["relief"] + common
         + ["--shadows", "--light", "315,20"]),
        ("relief --shadows --multidirectional (4 lights)", exe + ["relief"] + common
         + ["--shadows", "--multidirectional"]),
        ("relief --shadows, 2 lights (315,45 and 45,30)", exe + ["relief"] + common
         + ["--shadows", "--light", "315,45", "--light", "45,30"]),
    ]
    gdaldem = shutil.which("gdaldem")
    if gdaldem:
        cases.append(("gdaldem hillshade", [gdaldem, "hillshade", "-q", "-co", "TILED=YES",
                                            "-co", "COMPRESS=DEFLATE", str(src), str(out)]))
    subprocess.run(cases[2][1], check=True)  # compile / load the numba caches
    times: dict[str, list[float]] = {name: [] for name, _ in cases}
    for _ in range(args.repeat):  # alternating rounds
        for name, cmd in cases:
            if out.exists():
                out.unlink()
            start = time.perf_counter()
            subprocess.run(cmd, check=True)
            times[name].append(time.perf_counter() - start)
    med = {name: statistics.median(t) for name, t in times.items()}
    lines = [f"{args.size} x {args.size} synthetic DEM, W by --method {args.method}; medians "
             f"of {args.repeat} alternating rounds (2 shared cores: noisy):", "",
             "| command | median wall (s) | runs (s) | vs run | vs relief |",
             "|---|---:|---|---:|---:|"]
    for name, _ in cases:
        lines.append(f"| {name} | {med[name]:.2f} | {', '.join(f'{t:.2f}' for t in times[name])}"
                     f" | {med[name] / med['run']:.2f}x | {med[name] / med['relief']:.2f}x |")
    text = "\n".join(lines)
    print(text)
    (HERE / "results-relief.md").write_text(text + "\n")


if __name__ == "__main__":
    main()
