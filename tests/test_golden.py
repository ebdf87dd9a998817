"""Golden checks of the defaults.

* The default outputs of every DEM of ``sample_dems/`` (``run``, ``run --method spline``,
  ``run --method horizon``, ``relief``, no other options) against the checksums stored in
  ``tests/golden/checksums.json``: any change of a default (a fitted weight, a constant, a
  kernel's arithmetic) changes a byte somewhere. When the change is intended, regenerate the
  file with ``python tests/golden/regenerate.py`` and say why in the commit message.
* The default method follows the integral: its Pearson r against ``--method horizon
  --horizon-algorithm exact`` (the reference, with its defaults) above a stated floor on the
  committed DEMs and on terrain generated here, and well above the paper's single-scale
  heuristic's.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest
import rasterio
from click.testing import CliRunner

from conftest import REPO, fractal_terrain, write_dem
from obscurance.cli import main

sys.path.insert(0, str(Path(__file__).resolve().parent / "golden"))
import outputs  # noqa: E402


@pytest.mark.parametrize("product", sorted(outputs.PRODUCTS))
def test_default_outputs_match_the_stored_checksums(tmp_path, product):
    stored = outputs.load()
    changed = []
    for dem in outputs.sample_dems():
        key = outputs.key(dem, product)
        got = outputs.output_digest(dem, product, tmp_path)
        if stored.get(key) != got:
            changed.append(f"{key}: stored {stored.get(key)}, now {got}")
    assert not changed, (
        f"the default output of {product!r} changed on {len(changed)} sample DEM(s):\n  "
        + "\n  ".join(changed) + f"\nIf the change is intended (a new default, a fixed "
        f"error), run `{outputs.REGENERATE}` and commit tests/golden/checksums.json with the "
        f"reason in the commit message.")


def test_every_sample_dem_has_a_checksum():
    stored = outputs.load()
    expected = {outputs.key(d, p) for d in outputs.sample_dems() for p in outputs.PRODUCTS}
    assert set(stored) == expected, f"run `{outputs.REGENERATE}`"


def _float_output(dem: Path, out: Path, *options: str) -> np.ndarray:
    result = CliRunner().invoke(main, ["run", str(dem), str(out), "-q", "--dtype", "float32",
                                       "--jobs", "2", "--overwrite", *options])
    assert result.exit_code == 0, result.output
    with rasterio.open(out) as f:
        return f.read(1, masked=True).astype(np.float64).filled(np.nan)


#: DEM -> floor of the default's r against the integral. The README claims out-of-sample
#: r = 0.91-0.99 (median 0.97) on the real DEMs: 0.95 for the real sample (measured 0.977),
#: 0.90 for the committed synthetic terrains (measured 0.952, 0.919), 0.85 for generated
#: power-law terrain, rough at every scale unlike any DEM of the calibration (measured
#: 0.933; python tests/golden/correlations.py). The paper's spline heuristic measures 0.65-0.69 on them: the default must beat
#: it by 0.15.
FLOORS = {"jacksboro.tif": 0.95, "synthetic_voids.tif": 0.90, "synthetic_feet.tif": 0.90,
          "generated_fractal.tif": 0.85}


@pytest.mark.parametrize("name", sorted(FLOORS))
def test_default_method_follows_the_integral(tmp_path, name):
    if name == "generated_fractal.tif":
        dem = write_dem(tmp_path / name, fractal_terrain(150, 170, seed=3, relief=300.0),
                        units="m")
    else:
        dem = REPO / "sample_dems" / name
    default = _float_output(dem, tmp_path / "default.tif")
    integral = _float_output(dem, tmp_path / "horizon.tif", "--method", "horizon",
                             "--horizon-algorithm", "exact")
    spline = _float_output(dem, tmp_path / "spline.tif", "--method", "spline")
    both = np.isfinite(default) & np.isfinite(integral)
    assert both.mean() > 0.5
    r = np.corrcoef(default[both], integral[both])[0, 1]
    r_spline = np.corrcoef(spline[both], integral[both])[0, 1]
    assert r >= FLOORS[name], f"{name}: r = {r:.4f} against the integral, floor {FLOORS[name]}"
    assert r >= r_spline + 0.15, f"{name}: r = {r:.4f}, the spline heuristic's {r_spline:.4f}"
