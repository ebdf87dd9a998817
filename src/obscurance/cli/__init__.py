"""The command line (as ``rasterio.rio``): the ``obscurance`` group and ``rio obscurance`` in
:mod:`obscurance.cli.main`, the shared option groups in :mod:`obscurance.cli.options`, the
option types in :mod:`obscurance.cli.types`, one module per command (:mod:`~obscurance.cli.run`,
:mod:`~obscurance.cli.batch`, :mod:`~obscurance.cli.sky`, :mod:`~obscurance.cli.calibrate`,
:mod:`~obscurance.cli.qgis`, :mod:`~obscurance.cli.warmup`).

``main`` is re-exported here: installed console scripts import it from this package.
"""

from typing import Any

from .main import main

__all__ = ["main", "rio_obscurance"]  # noqa: F822 - made on first use (__getattr__)


def __getattr__(name: str) -> Any:
    """``rio_obscurance``, made by :mod:`.main` when rasterio's CLI first asks for it (so
    ``obscurance --version`` loads no command)."""
    if name != "rio_obscurance":
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    import importlib

    # the submodule (``from . import main`` would give the function ``main`` re-exported here)
    return getattr(importlib.import_module(".main", __name__), name)
