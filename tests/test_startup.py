"""What a command loads: numba's BLAS probe (all of scipy.linalg) is skipped for our kernels,
and scipy.linalg stays importable for the code that needs it (the calibration's fits)."""

import subprocess
import sys

SCRIPT = """
import sys
import numpy as np
from obscurance.methods.multiscale import MultiscaleParams, multiscale_obscurance
from obscurance.encoding import encode_with_statistics
w = multiscale_obscurance(np.zeros((40, 40), np.float32), MultiscaleParams(2, 2, 2, 1.0, 1.0,
                          weights=((0.1,) * 4,) * 2))
encode_with_statistics(w, "uint8")
assert float(np.nanmin(w)) == 1.0, "a plane is fully open"
assert "scipy.linalg" not in sys.modules, "numba's BLAS probe imported scipy.linalg"
from scipy.optimize import least_squares
assert least_squares(lambda x: x - 3.0, [0.0]).x[0] == 3.0
print("ok")
"""


def test_kernels_load_without_scipy_linalg_which_stays_importable():
    proc = subprocess.run([sys.executable, "-c", SCRIPT], capture_output=True, text=True,
                          timeout=300)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.strip() == "ok"
