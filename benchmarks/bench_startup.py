"""Benchmark: start-up, whole commands on a small DEM, side by side, one run.

One command (from the repository root, with the package installed)::

    python benchmarks/bench_startup.py [--repeat 15] [--baseline-src DIR]

Whole commands timed in interleaved rounds (the machine's speed drifts; each case's median
over the rounds), with the compiled kernels already cached (``obscurance warm-up`` runs
first), outputs in a temporary folder:

* ``python -c pass`` (the interpreter alone);
* ``obscurance --version``;
* ``obscurance run sample_dems/jacksboro.tif`` (403 x 344 px, the default method) and the
  same with ``--method spline``;
* ``gdaldem hillshade`` on the same DEM, when gdaldem is installed.

Wall time (median, minimum), CPU time of the process (user + system, median) and peak RSS
(``ru_maxrss`` of the process). Targets (issue 27): ``obscurance --version`` <= 0.3 s and the
default run of jacksboro <= 0.5 s wall: the table's last column says whether the median
meets them. ``--baseline-src DIR`` adds the obscurance commands of another checkout
(``PYTHONPATH=DIR``, e.g. a ``git worktree`` of an earlier commit's ``src``; its kernels
warmed up too) to the same rounds, for an A/B comparison. The first (compiling) run's memory
is benchmarks/bench_memory.py ``--first-run``'s. Results go to stdout as a Markdown table and
to benchmarks/results-startup.md.

``--importtime ROUNDS`` instead runs the default run of jacksboro under ``python -X
importtime`` (its own overhead included) and prints the self time of its imports by group
(numpy, rasterio, pyproj, numba, ...: :data:`IMPORT_GROUPS`), medians of the rounds, beside
the baseline's with ``--baseline-src``.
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

HERE = Path(__file__).resolve().parent
REPO = HERE.parent
DEM = REPO / "sample_dems" / "jacksboro.tif"
#: as an install runs: with the modules' compiled bytecode (PYTHONDONTWRITEBYTECODE would
#: make every run compile the package's sources again, about 0.1-0.2 s)
_ENV = {k: v for k, v in os.environ.items() if k != "PYTHONDONTWRITEBYTECODE"}


def _executable(name: str) -> str:
    beside = Path(sys.executable).parent / name
    return str(beside) if beside.exists() else (shutil.which(name) or name)


def timed(cmd: list[str], env: dict[str, str] | None = None) -> tuple[float, float, float]:
    """Run ``cmd``: (wall s, CPU s of the process, its peak RSS in MB)."""
    start = time.perf_counter()
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                            env=env or _ENV)
    _, status, usage = os.wait4(proc.pid, 0)
    wall = time.perf_counter() - start
    proc.returncode = os.waitstatus_to_exitcode(status)
    if proc.returncode != 0:
        raise RuntimeError(f"{' '.join(cmd)} failed with status {proc.returncode}")
    return wall, usage.ru_utime + usage.ru_stime, usage.ru_maxrss / 1024.0


#: the targets (issue 27), by case name
TARGETS = {"obscurance --version": 0.3, "obscurance run jacksboro.tif (default)": 0.5}

#: ``--importtime``'s groups: a module counts in the group of its longest matching prefix
IMPORT_GROUPS = (
    ("click", ("click",)),
    ("numpy (without numpy.ma)", ("numpy",)),
    ("numpy.ma", ("numpy.ma",)),
    ("rasterio, affine, attrs, certifi", ("rasterio", "affine", "attr", "certifi")),
    ("pyproj", ("pyproj",)),
    ("PyYAML (numba's configuration file)", ("yaml",)),
    ("llvmlite", ("llvmlite",)),
    ("numba.np.arrayobj and the unicode support it imports",
     ("numba.np.arrayobj", "numba.cpython.unicode", "numba.cpython.unicode_support",
      "numba.cpython.charseq", "numba.cpython.hashing", "numba.cpython.randomimpl",
      "numba.cpython.slicing", "numba.misc.quicksort", "numba.misc.mergesort")),
    ("numba (the rest)", ("numba",)),
    ("obscurance", ("obscurance",)),
)


def _import_group(module: str) -> str:
    best, length = "the standard library and others", 0
    for label, prefixes in IMPORT_GROUPS:
        for prefix in prefixes:
            if (module == prefix or module.startswith(prefix + ".")) and len(prefix) > length:
                best, length = label, len(prefix)
    return best


def import_times(cmd: list[str], env: dict[str, str]) -> dict[str, float]:
    """One run of ``cmd`` (a Python program) under ``python -X importtime``: the self time
    (ms) of its imports by :data:`IMPORT_GROUPS`, and their sum (``all imports``)."""
    proc = subprocess.run([sys.executable, "-X", "importtime", *cmd], env=env, text=True,
                          stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, check=True)
    groups: dict[str, float] = {}
    for line in proc.stderr.splitlines():
        if not line.startswith("import time:") or "self [us]" in line:
            continue
        own, _, module = line.split(":", 1)[1].split("|")
        label = _import_group(module.strip())
        groups[label] = groups.get(label, 0.0) + int(own) / 1000.0
    groups["all imports"] = sum(groups.values())
    return groups


def import_breakdown(rounds: int, variants: dict[str, dict[str, str]], out: Path) -> str:
    """``--importtime``: the default run of jacksboro under ``-X importtime``, ``rounds``
    interleaved rounds per variant; the medians as a Markdown table."""
    runs: dict[str, list[dict[str, float]]] = {tag: [] for tag in variants}
    for _ in range(rounds):
        for tag, env in variants.items():
            runs[tag].append(import_times(
                ["-m", "obscurance", "run", str(DEM), str(out / "w.tif"), "--overwrite", "-q"],
                env))
    labels = [label for label, _ in IMPORT_GROUPS] + ["the standard library and others",
                                                      "all imports"]
    names = [tag.strip(" []") or "this checkout" for tag in variants]
    lines = [f"| imports of a default run of jacksboro (self ms, median of {rounds}) | "
             + " | ".join(names) + " |", "|---|" + "---:|" * len(names)]
    for label in labels:
        lines.append(f"| {label} | " + " | ".join(
            f"{statistics.median(r.get(label, 0.0) for r in runs[tag]):.0f}"
            for tag in variants) + " |")
    return "\n".join(lines) + "\n"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--repeat", type=int, default=15)
    parser.add_argument("--baseline-src", help="another checkout's src/ to compare with")
    parser.add_argument("--importtime", type=int, metavar="ROUNDS",
                        help="instead: the default run's imports by group (python -X "
                             "importtime), medians of ROUNDS interleaved rounds")
    opts = parser.parse_args()
    obscurance = _executable("obscurance")
    variants = {"": _ENV}
    if opts.baseline_src:
        variants[" [baseline]"] = {**_ENV, "PYTHONPATH": opts.baseline_src}
    for env in variants.values():
        subprocess.run([obscurance, "warm-up", "-q"], check=True, env=env)
    if opts.importtime:
        with tempfile.TemporaryDirectory(prefix="bench-startup-") as folder:
            print(import_breakdown(opts.importtime, variants, Path(folder)))
        return
    with tempfile.TemporaryDirectory(prefix="bench-startup-") as folder:
        out = Path(folder)
        cases: dict[str, tuple[list[str], dict[str, str] | None]] = {
            "python -c pass": ([sys.executable, "-c", "pass"], None)}
        for tag, env in variants.items():
            cases.update({
                f"obscurance --version{tag}": ([obscurance, "--version"], env),
                f"obscurance run jacksboro.tif (default){tag}": (
                    [obscurance, "run", str(DEM), str(out / "w.tif"), "--overwrite", "-q"], env),
                f"obscurance run jacksboro.tif --method spline{tag}": (
                    [obscurance, "run", str(DEM), str(out / "s.tif"), "--method", "spline",
                     "--overwrite", "-q"], env),
            })
        if shutil.which("gdaldem"):
            cases["gdaldem hillshade jacksboro.tif"] = (
                ["gdaldem", "hillshade", "-q", str(DEM), str(out / "h.tif")], None)
        for cmd, env in cases.values():  # once each: files in the page cache
            timed(cmd, env)
        results: dict[str, list[tuple[float, float, float]]] = {name: [] for name in cases}
        for _ in range(opts.repeat):
            for name, (cmd, env) in cases.items():
                results[name].append(timed(cmd, env))
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    command = f"python benchmarks/bench_startup.py --repeat {opts.repeat}" + (
        f" --baseline-src {opts.baseline_src}" if opts.baseline_src else "")
    lines = [f"`{command}`: {opts.repeat} interleaved rounds, kernels cached; load average "
             f"{load:.1f} at the end on {os.cpu_count()} cores.", "",
             "| command | median wall (s) | min wall (s) | median CPU (s) | peak RSS (MB) | "
             "target |",
             "|---|---:|---:|---:|---:|---|"]
    for name, runs in results.items():
        walls = [r[0] for r in runs]
        target = TARGETS.get(name)
        verdict = "" if target is None else (
            f"<= {target} s: {'met' if statistics.median(walls) <= target else 'NOT met'}")
        lines.append(f"| {name} | {statistics.median(walls):.3f} | {min(walls):.3f} | "
                     f"{statistics.median(r[1] for r in runs):.3f} | "
                     f"{max(r[2] for r in runs):.0f} | {verdict} |")
    text = "\n".join(lines) + "\n"
    print(text)
    (HERE / "results-startup.md").write_text("# Start-up\n\n" + text, encoding="utf-8")


if __name__ == "__main__":
    main()
