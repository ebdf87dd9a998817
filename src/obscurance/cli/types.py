"""Option types of the command line that check a value before anything runs: a bad value is a
usage error naming the option (exit status 2), never a traceback."""

from __future__ import annotations

import math
import re

import click

from ..errors import ParameterError
from ..params import VERTICAL_UNITS
from ..engine.pipeline import MIN_MEMORY_LIMIT
from ..units import parse_length, parse_rate


class LengthParam(click.ParamType):
    """A length with an optional unit (``500m``, ``32px``): checked here, resolved later."""

    name = "LENGTH"

    def __init__(self, units: tuple[str, ...], positive: bool = True):
        self.units = units
        self.positive = positive

    def convert(self, value, param, ctx):  # noqa: ANN001
        if value is None:
            return None
        try:
            q = parse_length(str(value), self.units)
        except ParameterError as exc:
            self.fail(str(exc), param, ctx)
        if self.positive and not q.value > 0:
            self.fail(f"{value!r}: must be positive", param, ctx)
        return str(value)


class RateParam(click.ParamType):
    """A rate per length (``0.05/m``): checked here, resolved later."""

    name = "RATE"

    def convert(self, value, param, ctx):  # noqa: ANN001
        if value is None:
            return None
        try:
            q = parse_rate(str(value), VERTICAL_UNITS)
        except ParameterError as exc:
            self.fail(str(exc), param, ctx)
        if q.value < 0:
            self.fail(f"{value!r}: must not be negative", param, ctx)
        return str(value)


class WeightParam(click.ParamType):
    """A finite, non-negative number."""

    name = "WEIGHT"

    def convert(self, value, param, ctx):  # noqa: ANN001
        if isinstance(value, float):
            number = value
        else:
            try:
                number = float(value)
            except (TypeError, ValueError):
                self.fail(f"{value!r} is not a number", param, ctx)
        if not (math.isfinite(number) and number >= 0):
            self.fail(f"{value!r}: must be a finite, non-negative number", param, ctx)
        return number


class ZFactorParam(click.ParamType):
    """A finite, positive number (a vertical exaggeration)."""

    name = "FACTOR"

    def convert(self, value, param, ctx):  # noqa: ANN001
        try:
            number = float(value)
        except (TypeError, ValueError):
            self.fail(f"{value!r} is not a number", param, ctx)
        if not (math.isfinite(number) and number > 0):
            self.fail(f"{value!r}: must be a finite, positive number", param, ctx)
        return number


_SIZE_RE = re.compile(r"^\s*(\d+(?:\.\d*)?(?:e\+?\d+)?)\s*([kmgt]?i?b?)?\s*$", re.I)
_SIZE_FACTORS = {"": 2 ** 20, "k": 2 ** 10, "m": 2 ** 20, "g": 2 ** 30, "t": 2 ** 40}
#: Largest --memory-limit taken literally (1 PiB: beyond, nothing changes).
MAX_MEMORY_LIMIT = 2 ** 50
#: Most --directions (beyond, the horizon method's cost grows for no visible gain).
MAX_DIRECTIONS = 1024


class MemoryParam(click.ParamType):
    """A memory size: ``512MB``, ``2G``; a bare number is MiB. At least
    :data:`~obscurance.engine.pipeline.MIN_MEMORY_LIMIT`."""

    name = "SIZE"

    def convert(self, value, param, ctx):  # noqa: ANN001 - click's signature
        if isinstance(value, int):
            return value
        match = _SIZE_RE.match(str(value))
        if not match:
            self.fail(f"{value!r} is not a memory size (try 512MB or 2GB)", param, ctx)
        unit = (match.group(2) or "").lower()[:1]
        size = float(match.group(1)) * _SIZE_FACTORS[unit]
        if not math.isfinite(size):  # 1e309GB: an overflow, not a size
            self.fail(f"{value!r} is not a finite memory size (try 512MB or 2GB)", param, ctx)
        if not size >= MIN_MEMORY_LIMIT:
            self.fail(f"{value!r} is too little to work in (at least "
                      f"{MIN_MEMORY_LIMIT // 2 ** 20}MB)", param, ctx)
        return int(min(size, MAX_MEMORY_LIMIT))


class CreationOption(click.ParamType):
    """A GDAL creation option ``NAME=VALUE``."""

    name = "NAME=VALUE"

    def convert(self, value, param, ctx):  # noqa: ANN001
        if isinstance(value, tuple):
            return value
        name, sep, val = str(value).partition("=")
        if not sep or not name.strip():
            self.fail(f"{value!r} is not NAME=VALUE", param, ctx)
        return name.strip().upper(), val.strip()


class NodataParam(click.ParamType):
    """Nodata values: a number (``0``, ``nan``, ``-3.4e38``) or several, comma-separated
    (``0,-32767``); a tuple of floats."""

    name = "VALUE[,VALUE...]"

    def convert(self, value, param, ctx):  # noqa: ANN001
        if isinstance(value, tuple):
            return value
        if isinstance(value, (int, float)):
            return (float(value),)
        parts = [part.strip() for part in str(value).split(",")]
        try:
            return tuple(float(part) for part in parts)
        except (TypeError, ValueError):
            self.fail(f"{value!r} is not a number (or numbers separated by commas)", param,
                      ctx)


class CrsParam(click.ParamType):
    """A CRS as GDAL reads one (``EPSG:26910``, WKT, a PROJ string): checked here."""

    name = "CRS"

    def convert(self, value, param, ctx):  # noqa: ANN001
        from ..io.inputchecks import check_crs

        try:
            check_crs(str(value))
        except ParameterError as exc:
            self.fail(str(exc).split(": ", 1)[-1], param, ctx)
        return str(value)


class LightParam(click.ParamType):
    """A light ``AZIMUTH,ALTITUDE[,INTENSITY]`` in degrees (checked when resolved)."""

    name = "AZ,ALT[,I]"

    def convert(self, value, param, ctx):  # noqa: ANN001
        return str(value)
