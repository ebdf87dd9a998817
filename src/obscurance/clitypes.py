"""Option types of the command line that check a value before anything runs: a bad value is a
usage error naming the option (exit status 2), never a traceback."""

from __future__ import annotations

import math

import click

from .errors import ParameterError
from .params import VERTICAL_UNITS
from .units import parse_length, parse_rate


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
