"""The GDAL settings of every dataset we open, and entering them once per thread."""

from __future__ import annotations

import contextlib
import threading
from collections.abc import Iterator
from typing import Any

import rasterio

#: GDAL settings for every dataset we open: a bounded block cache (8 MiB: rasterio passes an
#: integer GDAL_CACHEMAX to GDAL in bytes), threaded (de)compression, side-car files found by
#: probing their names rather than by listing the folder (a batch opens thousands of files in
#: folders of thousands: listing at every open would cost time quadratic in their number).
GDAL_ENV: dict[str, Any] = {"GDAL_CACHEMAX": 8 * 2 ** 20, "GDAL_NUM_THREADS": "ALL_CPUS",
                            "GDAL_PAM_ENABLED": "NO", "GDAL_DISABLE_READDIR_ON_OPEN": "TRUE"}
#: The readers of the pipeline decode on their own thread: the pipeline's workers (``--jobs``)
#: are the parallelism, and GDAL's decoding threads would compete with them for the cores.
READER_ENV: dict[str, Any] = {**GDAL_ENV, "GDAL_NUM_THREADS": "1"}
#: Writing outputs: their creation options were checked once, when the run was planned
#: (:func:`~obscurance.io.geotiff.check_creation_options`); GDAL need not parse its driver's
#: list of options again at every file created.
WRITER_ENV: dict[str, Any] = {**GDAL_ENV, "GDAL_VALIDATE_CREATION_OPTIONS": "NO"}

_current_env = threading.local()


@contextlib.contextmanager
def gdal_env(settings: dict[str, Any]) -> Iterator[None]:
    """``rasterio.Env(**settings)``, unless this thread is already inside it (entered by this
    function with the same settings): a batch makes tens of GDAL calls per tile, and each
    rasterio environment costs about 0.1 ms to enter and leave."""
    previous = getattr(_current_env, "settings", None)
    if previous is settings:
        yield
        return
    with rasterio.Env(**settings):
        _current_env.settings = settings
        try:
            yield
        finally:
            _current_env.settings = previous
