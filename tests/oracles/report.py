"""Print the horizon method's differences from the quadrature oracle at the points of
``tests/test_oracle_horizon.py``, and the oracle's own error estimate: the figures of
docs/testing.md. Run from the repository: ``python tests/oracles/report.py``."""

from __future__ import annotations

import sys
from pathlib import Path


TESTS = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(TESTS))

import test_oracle_horizon as t  # noqa: E402
from oracles.quadrature import reference_error_estimate, reference_obscurance  # noqa: E402


def main() -> None:
    print("| case | point | reference W | its error estimate | exact - ref | pyramid - ref |")
    print("|---|---|---|---|---|---|")
    for name in sorted(t.CASES):
        make, points, radius, decay = t.CASES[name]
        dem, dx, dy = make()
        ref = reference_obscurance(dem, dx, dy, points, radius, decay, **t.REF)
        est = reference_error_estimate(dem, dx, dy, points, radius, decay, **t.REF)
        exact = t.horizon(dem, dx, dy, radius, decay, "exact", points)
        pyramid = t.horizon(dem, dx, dy, radius, decay, "pyramid", points)
        for i, p in enumerate(points):
            print(f"| {name} | {p} | {ref[i]:.4f} | {est[i]:.1e} | {exact[i] - ref[i]:+.1e} | "
                  f"{pyramid[i] - ref[i]:+.1e} |")
    print(f"\ntolerances: exact {t.TOL_EXACT}, pyramid {t.TOL_PYRAMID}; "
          "(a pyramid closer to the exact march keeps within its tolerance)")


if __name__ == "__main__":
    main()
