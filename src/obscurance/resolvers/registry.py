"""The methods by name: what each takes and how it is resolved.

A method is registered once (:func:`register`) with a :class:`MethodEntry`: its name (the
``--method`` choice), a one-clause summary (``--method``'s help), its adapter class (the
:class:`~obscurance.methods.Method` the engine runs), its default piece as a multiple of the
ground scale S, the method options it takes beyond the shared ones, and its resolver, which
turns the user's :class:`MethodOptions` (text with units) into the adapter in pixels and z
units, with the report's lines. :func:`obscurance.params.resolve`, ``--method``'s choices,
default and help, the option table (:mod:`obscurance.optiontable`), the QGIS plugin's method
choices and calibration ask the registry.

Adding a method: its array code and adapter in :mod:`obscurance.methods`, and one module in
:mod:`obscurance.resolvers` that resolves it and registers it (imported by that package).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from ..errors import ParameterError
from ..io.reading import DemInfo
from ..units import GroundCell

__all__ = ["DEFAULT_METHOD", "METHOD_OPTIONS", "SHARED_OPTIONS", "MethodEntry", "MethodOptions",
           "MethodScale", "Resolver", "method_entries", "method_entry", "method_names",
           "method_option_users", "register"]

#: The method run when none is named (registered by :mod:`obscurance.resolvers.multiscale`).
DEFAULT_METHOD = "multiscale"

#: Every method option (flag, :class:`MethodOptions` field), in the option table's order.
METHOD_OPTIONS: tuple[tuple[str, str], ...] = (
    ("--piece-size", "piece_size"), ("--offset", "offset"), ("--decay", "decay"),
    ("--directions", "directions"), ("--radius", "radius"),
    ("--horizon-algorithm", "horizon_algorithm"), ("--z-unit", "z_unit"),
    ("--z-factor", "z_factor"))
#: The options every method takes: the ground scale S and the heights, which
#: :func:`obscurance.params.resolve` resolves before the method's own resolver runs.
SHARED_OPTIONS = ("--piece-size", "--z-unit", "--z-factor")


@dataclass(frozen=True)
class MethodOptions:
    """A method's parameters as the user wrote them (None = default).

    Attributes
    ----------
    method : str
        A registered method's name (:func:`method_names`): ``multiscale`` (the default),
        ``spline`` or ``horizon``.
    piece_size : str, optional
        e.g. ``32px``, ``500m``, ``1600ft``, ``0.01deg``; a bare number is pixels.
    offset : str, optional
        C, e.g. ``-2m``; a bare number is in the DEM's vertical unit.
    decay : str, optional
        k, e.g. ``0.05/m``; a bare number is per DEM vertical unit.
    z_unit : str, optional
        ``m``, ``ft`` or ``us-ft``: overrides the vertical unit the file declares.
    directions : int, optional
        Horizon method: azimuths.
    radius : str, optional
        Horizon method: search radius, e.g. ``100m``, ``0.01deg``; a bare number is pixels.
    horizon_algorithm : str, optional
        Horizon method: ``pyramid`` (default) or ``exact``.
    z_factor : float, optional
        Vertical exaggeration: the heights are multiplied by it as they are read, before
        anything is computed (see :func:`~obscurance.io.inputchecks.with_z_factor`).
    """

    method: str = DEFAULT_METHOD
    piece_size: str | None = None
    offset: str | None = None
    decay: str | None = None
    z_unit: str | None = None
    directions: int | None = None
    radius: str | None = None
    horizon_algorithm: str | None = None
    z_factor: float | None = None


@dataclass(frozen=True)
class MethodScale:
    """The raster a method is resolved for and the piece on it, in pixels.

    Attributes
    ----------
    info : DemInfo
    cell : GroundCell
        The ground size of a pixel.
    z_unit : str
        The DEM's vertical unit.
    piece_x, piece_y : int
        ``--piece-size`` in pixels, or the default: S times the method's
        :attr:`MethodEntry.piece_per_scale`.
    """

    info: DemInfo
    cell: GroundCell
    z_unit: str
    piece_x: int
    piece_y: int

    @property
    def piece_m(self) -> float:
        """The piece's ground size in metres (the geometric mean of its two sides)."""
        return math.sqrt(self.piece_x * self.cell.dx_m * self.piece_y * self.cell.dy_m)


#: ``resolver(options, scale) -> (method, report lines)``; raises ParameterError.
Resolver = Callable[[MethodOptions, MethodScale], tuple[Any, list[str]]]


@dataclass(frozen=True)
class MethodEntry:
    """A registered method.

    Attributes
    ----------
    name : str
        The ``--method`` choice (also the adapter's ``name``).
    summary : str
        What it is, one clause (``--method``'s help).
    adapter : type
        The :class:`~obscurance.methods.Method` class its resolver builds.
    resolve : callable
        ``resolve(options, scale) -> (method, report lines)``; raises ParameterError.
    piece_per_scale : float
        The default piece as a multiple of the ground scale S.
    options : tuple of str
        The flags of :data:`METHOD_OPTIONS` it takes besides :data:`SHARED_OPTIONS`; the
        others are refused before it is resolved (:mod:`obscurance.optiontable`).
    kernels : tuple of str
        The compiled kernel modules its ``compute`` runs (compiled in a separate process
        before a first run: :mod:`obscurance.precompile`).
    """

    name: str
    summary: str
    adapter: type
    resolve: Resolver
    piece_per_scale: float = 1.0
    options: tuple[str, ...] = ()
    kernels: tuple[str, ...] = ()

    def takes(self, flag: str) -> bool:
        """Whether this method takes the option ``flag`` (e.g. ``--radius``)."""
        return flag in SHARED_OPTIONS or flag in self.options


_ENTRIES: dict[str, MethodEntry] = {}


def register(entry: MethodEntry) -> MethodEntry:
    """Add ``entry``; its place is the order of ``--method``'s choices and the table's columns.

    Raises
    ------
    ValueError
        A name registered twice, or an option that is no method option.
    """
    if entry.name in _ENTRIES:
        raise ValueError(f"method {entry.name!r} is registered twice")
    known = {flag for flag, _ in METHOD_OPTIONS}
    unknown = [flag for flag in entry.options if flag not in known]
    if unknown:
        raise ValueError(f"method {entry.name!r}: {', '.join(unknown)} is no method option "
                         "(add it to METHOD_OPTIONS and MethodOptions)")
    _ENTRIES[entry.name] = entry
    return entry


def method_names() -> tuple[str, ...]:
    """The registered methods' names, in the order they were registered."""
    return tuple(_ENTRIES)


def method_entries() -> tuple[MethodEntry, ...]:
    """The registered methods, in the order they were registered."""
    return tuple(_ENTRIES.values())


def method_entry(name: str) -> MethodEntry:
    """The method registered as ``name``.

    Raises
    ------
    ParameterError
        No such method.
    """
    entry = _ENTRIES.get(name)
    if entry is None:
        raise ParameterError(f"unknown method {name!r}; use one of {', '.join(_ENTRIES)}")
    return entry


def method_option_users() -> dict[str, tuple[str, ...]]:
    """Which methods take each method option (flag -> names, in the registry's order)."""
    return {flag: tuple(e.name for e in _ENTRIES.values() if e.takes(flag))
            for flag, _ in METHOD_OPTIONS}
