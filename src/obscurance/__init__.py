"""obscurance: obscurance relief shading for DEM GeoTIFFs.

Public API
----------
On arrays (pure functions, no I/O):

* :func:`multiscale_obscurance` with :class:`MultiscaleParams` — the default method: the
  paper's spline surfaces at several piece sizes, calibrated against the integral;
* :func:`spline_obscurance` with :class:`SplineParams` — the paper's O(N) heuristic.

File to file (what ``obscurance run`` does):

* :func:`obscurance_file` with :class:`MethodOptions` and :class:`WriteOptions`.

Errors derive from :class:`ObscuranceError`.
"""

__version__ = "0.1.0"

from .api import WriteOptions, obscurance_file  # noqa: E402
from .errors import ObscuranceError  # noqa: E402
from .methods.multiscale import MultiscaleParams, multiscale_obscurance  # noqa: E402
from .methods.spline import SplineParams, spline_obscurance  # noqa: E402
from .params import MethodOptions  # noqa: E402

__all__ = ["MethodOptions", "MultiscaleParams", "ObscuranceError", "SplineParams",
           "WriteOptions", "__version__", "multiscale_obscurance", "obscurance_file",
           "spline_obscurance"]
