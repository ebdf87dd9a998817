"""What describing an input checks beyond what it reads: GDAL's complaints while a file is
opened (a truncated header), a TIFF's signature, a CRS the user gives, and the vertical
exaggeration folded into a band's scale (used by :mod:`obscurance.io.reading`)."""

from __future__ import annotations

import contextlib
import logging
from collections.abc import Iterator
from dataclasses import replace
from ..errors import ParameterError
from .deminfo import DemInfo


class _Messages(logging.Handler):
    """Collects GDAL's warnings and errors (rasterio logs them) while a file is opened."""

    def __init__(self) -> None:
        super().__init__(logging.WARNING)
        self.lines: list[str] = []

    def emit(self, record: logging.LogRecord) -> None:
        text = record.getMessage()
        self.lines.append(text.split(": ", 1)[-1] if text.startswith("CPLE_") else text)


@contextlib.contextmanager
def gdal_messages() -> Iterator[list[str]]:
    """The list GDAL's warnings and errors are added to while the block runs."""
    handler = _Messages()
    logger = logging.getLogger("rasterio._env")
    logger.addHandler(handler)
    try:
        yield handler.lines
    finally:
        logger.removeHandler(handler)


def damaged_header(messages: list[str]) -> str | None:
    """GDAL's first complaint about reading a header (a truncated download), if any."""
    for message in messages:
        lowered = message.lower()
        if "io error" in lowered or "cannot read" in lowered or "truncat" in lowered:
            return message
    return None


def check_crs(crs: str) -> str:
    """The WKT of a CRS a user gave (``EPSG:26910``, WKT, PROJ), as rasterio reads it.

    Raises
    ------
    ParameterError
    """
    from rasterio.crs import CRS
    from rasterio.errors import CRSError

    try:
        return CRS.from_user_input(crs).to_wkt()
    except (CRSError, ValueError) as exc:
        raise ParameterError(f"--crs {crs}: not a CRS ({str(exc).splitlines()[0]})") from None


def has_tiff_signature(path: str) -> bool:
    """Whether the file starts as a TIFF does (so GDAL's failing to read it means damage)."""
    try:
        with open(path, "rb") as handle:
            return handle.read(4) in (b"II*\x00", b"MM\x00*", b"II+\x00", b"MM\x00+")
    except OSError:
        return False


def with_z_factor(info: DemInfo, z_factor: float | None) -> DemInfo:
    """``info`` whose heights are multiplied by ``z_factor`` as they are read (a vertical
    exaggeration, as ``gdaldem -z``): folded into the band's scale and offset, so that every
    read (windows, elevation bounds, statistics) sees the multiplied heights."""
    if z_factor is None or z_factor == 1.0:
        return info
    return replace(info, scale=info.scale * float(z_factor),
                   offset=info.offset * float(z_factor))
