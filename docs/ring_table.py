"""Print the ring-by-ring table of docs/method-default.md ("Ring spread, ring by ring").

A developer tool. Run from the repository root::

    PYTHONPATH=src:tests python docs/ring_table.py

For each round landform of ``tests/landforms.py`` (512² px of 10 m; those of
``tests/test_default_isotropy.py`` and three 20 px across), the default's bytes from the numpy
reference (:func:`~obscurance.methods.multiscale.multiscale_features` with the default
weights, on the lattice of ``obscurance run``'s files: pieces 16 px off in x), the exact
integral's from ``obscurance run --method horizon --horizon-algorithm exact``; per landform
the most uneven ring (p98 − p2 of the bytes, from 12 px out) and the worst excess over the
ring-by-ring allowance (6 DN, or the integral's spread on that ring + 3 DN where larger).
"""

from __future__ import annotations

import sys
import tempfile
from pathlib import Path

import numpy as np

from obscurance.encoding import encode_with_statistics
from obscurance.engine.tiling import global_origin
from obscurance.methods.multiscale import MultiscaleParams, multiscale_features

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))
sys.path.insert(0, str(ROOT / "docs"))
from ring_decomposition import EXACT, MORE, byte_output  # noqa: E402
from test_default_isotropy import (LANDFORMS, RING_FROM, SPREAD_ALWAYS,  # noqa: E402
                                   SPREAD_OVER_EXACT, ring_spread)
from rasterio.transform import from_origin  # noqa: E402

#: The default's parameters for 10 m pixels (S = 32 px) and the lattice of the files.
PARAMS = MultiscaleParams(32, 32, 2, 10.0, 10.0)
ORIGIN = global_origin(from_origin(500000.0, 5200000.0, 10.0, 10.0))


def default_bytes(dem: np.ndarray) -> np.ndarray:
    """The default's bytes by the numpy reference (the float32 heights the files hold)."""
    features = multiscale_features(dem.astype(np.float32).astype(np.float64), PARAMS,
                                   None, ORIGIN)
    w = np.exp(-np.einsum("t,t...->...", np.asarray(PARAMS.weights), features))
    return encode_with_statistics(w.astype(np.float32), "uint8")[0].astype(np.float64)


def main() -> None:
    print("| landform | default, most uneven ring | worst excess over the allowance |")
    print("|---|---:|---:|")
    with tempfile.TemporaryDirectory() as tmp:
        for name, make in {**LANDFORMS, **MORE}.items():
            dem = make()
            default = ring_spread(default_bytes(dem))
            exact = ring_spread(byte_output(Path(tmp), dem, EXACT))
            allowed = np.maximum(SPREAD_ALWAYS, exact + SPREAD_OVER_EXACT)
            k = int(np.argmax(default - allowed))
            print(f"| {name} | {default.max():.0f} DN | {default[k] - allowed[k]:+.0f} DN at "
                  f"{RING_FROM + k} px |", flush=True)


if __name__ == "__main__":
    main()
