"""Benchmark: artifacts of the horizon method's fast far field against the exact march.

One command (from the repository root, with the package installed)::

    python benchmarks/bench_horizon_artifacts.py [--long] [--save DIR]

For synthetic landforms (``tests/landforms.py``: a Gaussian hill, a crater, a cone, a valley at
30 degrees to the grid; 512 x 512, 10 m pixels) and real DEMs from ../shared/dems (or
$OBSCURANCE_SHARED_DEMS: the 1 m lidar slo_ptuj, 1000 x 1000, and 600 x 600 of SRTM N44W072),
the horizon method's defaults (16 directions, radius 3 S, decay 1 / S, S = 32 px of ground)
with ``algorithm="pyramid"`` (the default) and ``"exact"`` (the reference), on the arrays:

* ``p99 |dDN|``: the 99th percentile of |DN - DN of the exact march| in the byte output (the
  obscurance tone), and the largest;
* ``mean |dW|`` and Pearson r of W against the exact march;
* ``ring`` (landforms): the worst ring's spread p98 - p2 of the byte output along rings around
  the centre, from 12 px out (``tests/shading_metrics.py``), for both algorithms;
* ``grid``: the largest ``grid_peak_ratio`` (``tests/shading_metrics.py``) of the difference
  pyramid - exact over the cell sizes 4 to 128 px, and that period, away from the edges (a
  radius and 40 px, or as much as leaves 256 px): the power at the period's harmonics over
  the power between them, about 1 when the difference has no periodic pattern; a grid of cells
  anchored to the pixel grid gives tens to thousands;
* kernel seconds of each (in-process, after a warm-up; medians of ``--repeat`` runs).

``--long``: also at 30 S (960 px; rays stop at the array's edge). ``--save DIR`` writes each
case's W arrays (``DIR/<case>_<radius>.npz``) for figures. Results go to stdout as a Markdown
table.
"""

from __future__ import annotations

import argparse
import math
import os
import statistics
import sys
import time
from pathlib import Path

import numpy as np
import rasterio
from rasterio.windows import Window

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent / "tests"))

from landforms import cone, crater, gaussian_hill, inclined_valley  # noqa: E402
from shading_metrics import ring_spread, worst_grid_ratio  # noqa: E402

from obscurance.encoding import encode_with_statistics  # noqa: E402
from obscurance.methods.horizon import horizon_obscurance  # noqa: E402

SHARED_DEMS = Path(os.environ.get("OBSCURANCE_SHARED_DEMS",
                                  HERE.parent.parent / "shared" / "dems"))
PIECE_PX, DIRECTIONS = 32, 16


def cases() -> list[tuple[str, np.ndarray, np.ndarray, float, float, bool]]:
    """(name, z in metres, valid, dx_m, dy_m, radially symmetric)."""
    out = []
    for name, z in (("hill", gaussian_hill()), ("crater", crater()), ("cone", cone()),
                    ("valley30", inclined_valley())):
        out.append((name, z, np.ones(z.shape, bool), 10.0, 10.0, name != "valley30"))
    lidar = SHARED_DEMS / "slo_ptuj_lidar1m_1000.tif"
    if lidar.exists():
        with rasterio.open(lidar) as src:
            z = src.read(1).astype(np.float64)
        out.append(("slo_ptuj", z, np.isfinite(z), 1.0, 1.0, False))
    srtm = SHARED_DEMS / "N44W072.hgt"
    if srtm.exists():
        with rasterio.open(srtm) as src:
            z = src.read(1, window=Window(300, 300, 600, 600)).astype(np.float64)
            nodata = src.nodata
            lat = src.xy(600, 600)[1]
            dy = src.res[1] * math.pi / 180.0 * 6371008.8
        out.append(("srtm_N44W072", z, z != nodata, dy * math.cos(math.radians(lat)), dy, False))
    return out


def run(z, valid, dx, dy, radius_m, piece_m, algorithm, **far):
    start = time.perf_counter()
    w = horizon_obscurance(z, valid, np.full(z.shape[0], dx), dy, 1.0, radius_m, DIRECTIONS,
                           1.0 / piece_m, algorithm=algorithm, **far)
    return w, time.perf_counter() - start


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--long", action="store_true", help="also at 30 S (960 px)")
    parser.add_argument("--repeat", type=int, default=1)
    parser.add_argument("--save", type=Path)
    parser.add_argument("--only", help="comma-separated case names")
    parser.add_argument("--near-px", type=int, help="exact samples of the fast algorithm")
    parser.add_argument("--per-octave", type=int, help="far samples per octave")
    parser.add_argument("--reuse-exact", type=Path,
                        help="read the exact march from this --save directory instead")
    args = parser.parse_args()
    z0 = gaussian_hill(64)
    for algorithm in ("pyramid", "exact"):  # warm-up (compilation, caches)
        run(z0, np.ones(z0.shape, bool), 10.0, 10.0, 300.0, 320.0, algorithm)
    factors = (3, 30) if args.long else (3,)
    print("| case | radius | p99 / max abs dDN | mean abs dW | r | ring pyramid / exact (DN) | "
          "grid | s pyramid / exact |")
    print("|---|---|---|---|---|---|---|---|")
    for name, z, valid, dx, dy, symmetric in cases():
        if args.only and name not in args.only.split(","):
            continue
        piece_m = PIECE_PX * math.sqrt(dx * dy)
        for factor in factors:
            results = {}
            far = {key: value for key, value in (("near_px", args.near_px),
                                                  ("per_octave", args.per_octave)) if value}
            for algorithm in ("pyramid", "exact"):
                times = []
                if algorithm == "exact" and args.reuse_exact:
                    saved = np.load(args.reuse_exact / f"{name}_{factor}S.npz")
                    results[algorithm] = (saved["exact"], float("nan"))
                    continue
                for _ in range(max(1, args.repeat)):
                    w, seconds = run(z, valid, dx, dy, factor * piece_m, piece_m, algorithm,
                                     **(far if algorithm == "pyramid" else {}))
                    times.append(seconds)
                results[algorithm] = (w, statistics.median(times))
            fast, exact = results["pyramid"][0], results["exact"][0]
            if args.save:
                args.save.mkdir(parents=True, exist_ok=True)
                np.savez_compressed(args.save / f"{name}_{factor}S.npz", pyramid=fast,
                                    exact=exact)
            dn_fast = encode_with_statistics(fast, "uint8")[0].astype(np.int64)
            dn_exact = encode_with_statistics(exact, "uint8")[0].astype(np.int64)
            ok = np.isfinite(exact) & np.isfinite(fast)
            ddn = np.abs(dn_fast - dn_exact)[ok]
            dw = (fast - exact)[ok].astype(np.float64)
            r = np.corrcoef(fast[ok], exact[ok])[0, 1]
            ring = "-"
            if symmetric:
                ring = (f"{ring_spread(dn_fast).max():.0f} / {ring_spread(dn_exact).max():.0f}")
            # the interior, a radius (and the far field's reach) from the edges: there rays
            # stop at the edge after the last far sample inside, which depends on the
            # distance to the edge modulo the sample spacing
            diff = np.where(ok, fast - exact, 0.0)
            m = min(int(math.ceil(factor * piece_m / min(dx, dy))) + 40,
                    (min(diff.shape) - 256) // 2)
            if m > 0:
                diff = diff[m:-m, m:-m]
            grid, period = worst_grid_ratio(diff)
            print(f"| {name} | {factor} S | {np.percentile(ddn, 99):.0f} / {ddn.max()} | "
                  f"{np.abs(dw).mean():.1e} | {r:.4f} | {ring} | {grid:.1f} ({period} px) | "
                  f"{results['pyramid'][1]:.2f} / {results['exact'][1]:.2f} |", flush=True)


if __name__ == "__main__":
    main()
