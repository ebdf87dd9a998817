"""The exception hierarchy. Every error a user can cause is an :class:`ObscuranceError`.

The CLI maps these to a one-line message and a non-zero exit status; the library raises
them so that callers of the Python API can catch one base class.
"""

from __future__ import annotations


class ObscuranceError(Exception):
    """Base class of all errors this package raises on bad input or environment."""


class InputError(ObscuranceError):
    """The input raster is missing, unreadable, or unsuitable (no CRS, rotated, ...)."""


class ParameterError(ObscuranceError):
    """A parameter cannot be parsed or is out of range for this raster."""


class OutputError(ObscuranceError):
    """The output cannot be written (exists without overwrite, folder missing, ...)."""


class BandError(InputError, ParameterError):
    """``--band`` names a band the input does not have (a bad option value for this input)."""
