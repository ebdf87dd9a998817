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

import importlib

__version__ = "0.1.0"

#: the public names, loaded from their modules on first use (PEP 562): importing the package
#: loads no numpy, so that the command line can set up numpy's BLAS before it loads (see
#: :mod:`obscurance.cli`)
_EXPORTS = {
    "MethodOptions": "params",
    "MultiscaleParams": "methods.multiscale",
    "ObscuranceError": "errors",
    "SplineParams": "methods.spline",
    "WriteOptions": "api",
    "multiscale_obscurance": "methods.multiscale",
    "obscurance_file": "api",
    "spline_obscurance": "methods.spline",
}

__all__ = sorted(_EXPORTS) + ["__version__"]


def __getattr__(name: str):  # noqa: ANN202 - any of the exported objects
    module = _EXPORTS.get(name)
    if module is None:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    value = getattr(importlib.import_module(f".{module}", __name__), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_EXPORTS))
