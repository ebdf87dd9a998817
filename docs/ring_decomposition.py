"""Split the ring spread of round landforms into a radial and an angular part.

A developer tool. Run from the repository root::

    PYTHONPATH=src:tests python docs/ring_decomposition.py

The ring-by-ring target (``tests/test_default_isotropy.py``) takes, on each ring of pixels
whose distance from the centre rounds to m px, p98 − p2 of the bytes. A ring one pixel wide
holds pixels from m − 0.5 to m + 0.5 px out, so on a rim or a kink, where the tone changes
fast with the radius, a perfectly round shading spreads too. This script splits each byte
image into its *radial profile* (the mean over pixels in bins of 0.05 px of radius, a
function of the radius alone) and the *angular residual* (the bytes minus the profile: what
is not round), and prints, per landform, for the ring that exceeds the allowance most (at
most 6 DN, or the exact integral's spread on that ring + 3 DN), its spread, the profile's
spread on it and the residual's; and the worst residual over all rings, for the default
(``obscurance run``) and the exact integral (``--method horizon --horizon-algorithm
exact``), as a Markdown table.
"""

from __future__ import annotations

import sys
import tempfile
from pathlib import Path

import numpy as np
import rasterio
from rasterio.transform import from_origin

from obscurance import MethodOptions, WriteOptions, obscurance_file

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))
from conftest import write_dem  # noqa: E402
from landforms import cone, crater, gaussian_hill  # noqa: E402
from test_default_isotropy import (LANDFORMS, SPREAD_ALWAYS, SPREAD_OVER_EXACT,  # noqa: E402
                                   RING_FROM, ring_spread)

EXACT = MethodOptions(method="horizon", horizon_algorithm="exact")
MORE = {"hill 20 px": lambda: gaussian_hill(512, 5.0, 60.0),
        "crater 20 px": lambda: crater(512, 10.0, 15.0, 2.0),
        "cone 20 px": lambda: cone(512, 10.0, 30.0)}
#: Radius bins of the radial profile, in pixels.
BIN = 0.05


def byte_output(folder: Path, dem: np.ndarray, method: MethodOptions) -> np.ndarray:
    """The byte output of ``obscurance run`` on a DEM of 10 m pixels (as the tests)."""
    src = write_dem(folder / "dem.tif", dem.astype(np.float32),
                    transform=from_origin(500000.0, 5200000.0, 10.0, 10.0))
    out = folder / "out.tif"
    obscurance_file(str(src), str(out), method, WriteOptions(dtype="uint8", overwrite=True))
    with rasterio.open(out) as f:
        return f.read(1).astype(np.float64)


def radial_profile(dn: np.ndarray) -> np.ndarray:
    """Each pixel's value replaced by the mean over its radius bin (about the centre pixel)."""
    n = dn.shape[0]
    offsets = np.arange(n) - n // 2
    bins = np.floor(np.hypot(offsets[:, None], offsets[None, :]) / BIN).astype(np.int64)
    sums = np.bincount(bins.ravel(), dn.ravel())
    counts = np.maximum(np.bincount(bins.ravel()), 1)
    return (sums / counts)[bins]


def main() -> None:
    print("| landform | ring (most over the allowance) | default: spread / radial / angular "
          "| exact: spread / radial / angular | worst angular ring, default | exact |")
    print("|---|---:|---:|---:|---:|---:|")
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        for name, make in {**LANDFORMS, **MORE}.items():
            dem = make()
            parts = {}
            for label, method in (("default", MethodOptions()), ("exact", EXACT)):
                dn = byte_output(folder, dem, method)
                profile = radial_profile(dn)
                parts[label] = (ring_spread(dn), ring_spread(profile),
                                ring_spread(dn - profile))
            allowed = np.maximum(SPREAD_ALWAYS, parts["exact"][0] + SPREAD_OVER_EXACT)
            k = int(np.argmax(parts["default"][0] - allowed))
            cells = [f"{parts[m][0][k]:.0f} / {parts[m][1][k]:.1f} / {parts[m][2][k]:.1f}"
                     for m in ("default", "exact")]
            worst = [f"{parts[m][2].max():.1f} DN at {RING_FROM + int(np.argmax(parts[m][2]))} px"
                     for m in ("default", "exact")]
            print(f"| {name} | {RING_FROM + k} px (allowed {allowed[k]:.0f}) | {cells[0]} | "
                  f"{cells[1]} | {worst[0]} | {worst[1]} |", flush=True)


if __name__ == "__main__":
    main()
