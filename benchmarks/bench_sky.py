"""Benchmark: ``obscurance sky`` against RVT's ``sky_illumination``, whole commands side by side.

One command (from the repository root, with the package installed)::

    python benchmarks/bench_sky.py [DEM] [--repeat 3] [--no-rvt]

DEM defaults to slo_ptuj_lidar1m_1000.tif (1000 x 1000, 1 m) in ../shared/dems (or
$OBSCURANCE_SHARED_DEMS). 32 directions, 100 px radius, float32 output; every case once per
round, ``--repeat`` rounds alternating (the machine's speed drifts), medians:

* ``obscurance sky DEM OUT --model M --directions 32 --radius 100px --dtype float32`` for
  the three skies (whole command: start-up, read, compute, write), and the overcast sky at
  800 px (the cost is logarithmic in the radius);
* RVT's ``rvt.vis.sky_illumination`` (overcast, no shadow) at 100 px as a whole command
  (``peer_rvt_sky.py``; ``pip install --no-deps rvt-py``; skipped if absent).

Target (issue 23): whole command <= 0.2x RVT's, wall-clock against wall-clock (the headline
line under the table). Wall-clock seconds and CPU seconds (user + system of the child
process: less disturbed by other work on a loaded machine) are both reported. Results go to stdout as a Markdown table and to benchmarks/results-sky.md.
"""

from __future__ import annotations

import argparse
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
SHARED_DEMS = Path(os.environ.get("OBSCURANCE_SHARED_DEMS",
                                  HERE.parent.parent / "shared" / "dems"))
DEFAULT_DEM = SHARED_DEMS / "slo_ptuj_lidar1m_1000.tif"
DIRECTIONS, RADIUS_PX, LONG_RADIUS_PX = 32, 100, 800


def timed(args: list[str]) -> tuple[float, float]:
    """Wall-clock and CPU seconds of one whole command."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    start = time.perf_counter()
    subprocess.run(args, check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    wall = time.perf_counter() - start
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    return wall, (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("dem", nargs="?", default=str(DEFAULT_DEM))
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--no-rvt", action="store_true")
    args = parser.parse_args()
    exe = str(Path(sys.executable).with_name("obscurance"))
    tmp = Path(tempfile.mkdtemp(prefix="bench_sky_"))
    cases: dict[str, list[str]] = {}
    for model in ("uniform", "overcast", "clear"):
        cases[f"obscurance sky --model {model}, {RADIUS_PX} px"] = [
            exe, "sky", args.dem, str(tmp / f"{model}.tif"), "--model", model, "--directions",
            str(DIRECTIONS), "--radius", f"{RADIUS_PX}px", "--dtype", "float32", "--overwrite",
            "-q"] + (["--sun", "135,30"] if model == "clear" else [])
    cases[f"obscurance sky --model overcast, {LONG_RADIUS_PX} px"] = [
        exe, "sky", args.dem, str(tmp / "long.tif"), "--model", "overcast", "--directions",
        str(DIRECTIONS), "--radius", f"{LONG_RADIUS_PX}px", "--dtype", "float32",
        "--overwrite", "-q"]
    rvt = "RVT sky_illumination (overcast), whole command, 100 px"
    if not args.no_rvt:
        try:
            import rvt.vis as _rvt_vis  # noqa: F401
            cases[rvt] = [sys.executable, str(HERE / "peer_rvt_sky.py"), args.dem,
                          str(tmp / "rvt.tif"), "--model", "overcast", "--directions",
                          str(DIRECTIONS), "--radius-px", str(RADIUS_PX)]
        except ImportError:
            print("RVT not installed (pip install --no-deps rvt-py): skipped", file=sys.stderr)
    subprocess.run(cases[next(iter(cases))], check=True)  # numba's cache, the OS's file cache
    walls: dict[str, list[float]] = {k: [] for k in cases}
    cpus: dict[str, list[float]] = {k: [] for k in cases}
    for _ in range(args.repeat):
        for name, command in cases.items():
            wall, cpu = timed(command)
            walls[name].append(wall)
            cpus[name].append(cpu)
    load = os.getloadavg()[0]
    lines = [f"DEM {os.path.basename(args.dem)}, {DIRECTIONS} directions, medians of "
             f"{args.repeat} alternating rounds, load average {load:.1f} on "
             f"{os.cpu_count()} cores at the end", "",
             "| case | wall s | CPU s | wall / RVT | CPU / RVT |", "|---|---|---|---|---|"]
    ref_wall = statistics.median(walls[rvt]) if rvt in walls else None
    ref_cpu = statistics.median(cpus[rvt]) if rvt in cpus else None
    for name in cases:
        w, c = statistics.median(walls[name]), statistics.median(cpus[name])
        ratio_w = f"{w / ref_wall:.2f}x" if ref_wall else "-"
        ratio_c = f"{c / ref_cpu:.2f}x" if ref_cpu else "-"
        lines.append(f"| {name} | {w:.2f} | {c:.2f} | {ratio_w} | {ratio_c} |")
    headline = f"obscurance sky --model overcast, {RADIUS_PX} px"
    if ref_wall and ref_cpu:
        w = statistics.median(walls[headline])
        c = statistics.median(cpus[headline])
        lines += ["", f"Whole command at {RADIUS_PX} px (overcast): {w / ref_wall:.2f}x RVT's whole "
                  f"command in wall-clock time (target <= 0.2x), {c / ref_cpu:.2f}x in CPU time."]
    text = "\n".join(lines)
    print(text)
    (HERE / "results-sky.md").write_text("# bench_sky.py\n\n" + text + "\n")


if __name__ == "__main__":
    main()
