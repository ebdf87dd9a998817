"""Print the default method's and the spline heuristic's Pearson r against the exact horizon
integral on the DEMs of ``tests/test_golden.py`` (the table of docs/testing.md). Run from
the repository: ``python tests/golden/correlations.py``."""

from __future__ import annotations

import sys
import tempfile
from pathlib import Path

import numpy as np

TESTS = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(TESTS))

import test_golden as g  # noqa: E402
from conftest import REPO, fractal_terrain, write_dem  # noqa: E402


def main() -> None:
    print("| DEM | floor | r | the spline heuristic's r |\n|---|---|---|---|")
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        for name, floor in sorted(g.FLOORS.items()):
            if name == "generated_fractal.tif":
                dem = write_dem(tmp / name, fractal_terrain(150, 170, seed=3, relief=300.0),
                                units="m")
            else:
                dem = REPO / "sample_dems" / name
            default = g._float_output(dem, tmp / "default.tif")
            integral = g._float_output(dem, tmp / "horizon.tif", "--method", "horizon",
                                       "--horizon-algorithm", "exact")
            spline = g._float_output(dem, tmp / "spline.tif", "--method", "spline")
            both = np.isfinite(default) & np.isfinite(integral)
            r = np.corrcoef(default[both], integral[both])[0, 1]
            rs = np.corrcoef(spline[both], integral[both])[0, 1]
            print(f"| {name} | {floor} | {r:.3f} | {rs:.3f} |")


if __name__ == "__main__":
    main()
