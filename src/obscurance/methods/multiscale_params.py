"""The multiscale method's parameters, constants and geometry (:mod:`.multiscale`).

The levels' surfaces: level 0 (pieces of S) is the bicubic Hermite patch through its pieces'
tapered planes (values and slopes), as the paper's spline; every later level (by default the
one of 2 S) is the cubic B-spline of the tapered pivots of the pieces of the level before
(half its size), seen at its own distance. The Hermite patch through pivots a piece apart
is bound to their lattice (its gradient, and with it the tilt terms, changes with where the
relief lies on it); the B-spline of the same pivots is C2 and smooths them by a further
(n² / 3)^½ per axis, so on the finer lattice it is nearly free of it
(docs/method-default.md).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .spline import FILL_PASSES, SplineParams
from .tapered_planes import TAPS, WIDE_TAPS

#: Default number of levels (base × 1, 2).
DEFAULT_LEVELS = 2
#: Default smallest piece, relative to the ground scale S (so the largest is 2 S).
DEFAULT_BASE_PER_SCALE = 1.0
#: Default near-field steps, relative to the ground scale S (2, 4, 8 px for S = 32 px).
DEFAULT_NEAR_PER_SCALE = (1.0 / 16.0, 1.0 / 8.0, 1.0 / 4.0)
#: Terms per level: the share it newly hides, its depth D, D's squared sine Q, the tilt
#: where P lies below Ψ, and where P lies above Ψ the share Ψ's tangent plane hides seen
#: :data:`FAR_DISTANCE` pieces away (tan β = L / r + ∇L · e, 0 on a crest high above Ψ).
LEVEL_TERMS = ("hidden", "depth", "depth_sine2", "tilt_below", "far_above")
#: Near steps before this one look along the axes only (none: 4 directions are not isotropic).
NEAR_AXES_ONLY = 0
#: A level's reach in the pieces of its lattice: its patch's pivots (the Hermite patch one
#: piece away, the B-spline two), two rounds of filling missing pivots from their
#: neighbours, the tapered planes' neighbours.
PIECES_OF_HALO = 1 + FILL_PASSES + len(TAPS) // 2
SMOOTH_PIECES_OF_HALO = 2 + FILL_PASSES + len(WIDE_TAPS) // 2
#: Levels from this one on are smooth: the cubic B-spline of the pivots of the level before.
SMOOTH_FROM = 1
#: A level's surface is seen from P at this many of its pieces.
DISTANCE = 0.4
#: Where P lies above a level's surface, the term that stands for its tilt sees the
#: surface's tangent plane at this many of its pieces (a crest high above Ψ sees over it;
#: the tilt |∇L|² itself darkened convex crests, steeply across them:
#: docs/method-default.md).
FAR_DISTANCE = 1.0
#: The directions (row step, column step): the grid's axes and diagonals.
DIRECTIONS = ((0, 1), (1, 1), (1, 0), (1, -1), (0, -1), (-1, -1), (-1, 0), (-1, 1))
#: The directions (indices into :data:`DIRECTIONS`) the levels look along: all eight (a few
#: operations each). The second half is the first half's opposites (index + 4).
LEVEL_DIRECTIONS = (0, 1, 2, 3, 4, 5, 6, 7)
#: Default weights, near steps first, then the levels smallest first: fitted to the horizon
#: integral with its defaults on the real DEMs of the project's test data (README,
#: "Calibration"; ``obscurance calibrate`` refits and scores them leave-one-DEM-out).
DEFAULT_WEIGHTS: tuple[float, ...] = (
    1.096, 0.8954, 0.958,
    0.1509, 0.02323, 0.0, 0.0, 0.0,
    0.0, 0.0001695, 0.0, 0.0703, 0.2941,
)
#: Terms the default leaves out, (level, name): weights 0, not fitted by calibration. The
#: smallest level's tilt drew the piece lattice into rings; the 2 S level's newly hidden
#: share had a weight of 3e-4 (its running maxima are then not computed at all: it is the
#: last level) (docs/method-default.md).
LEFT_OUT_TERMS = ((0, "tilt_below"), (0, "far_above"), (1, "hidden"))


def left_out_terms(params: MultiscaleParams) -> list[int]:
    """Indices into the weights of :data:`LEFT_OUT_TERMS` (those of levels that exist)."""
    return [len(params.near_x) + len(LEVEL_TERMS) * level + LEVEL_TERMS.index(name)
            for level, name in LEFT_OUT_TERMS if level < params.levels]


def near_offsets(params: MultiscaleParams) -> tuple[np.ndarray, np.ndarray]:
    """Pixel offsets (columns, rows), shape (near steps, directions), of the near field's
    neighbours: along the axes at the step, along the diagonals at the step over √2 (rounded,
    at least 1 px), so that every direction looks about as far on the ground."""
    off_x = np.zeros((len(params.near_x), len(DIRECTIONS)), dtype=np.int64)
    off_y = np.zeros_like(off_x)
    for j, (step_x, step_y) in enumerate(zip(params.near_x, params.near_y)):
        for k, (d_row, d_col) in enumerate(DIRECTIONS):
            diagonal = d_row != 0 and d_col != 0
            off_x[j, k] = d_col * (max(1, round(step_x / math.sqrt(2.0))) if diagonal else step_x)
            off_y[j, k] = d_row * (max(1, round(step_y / math.sqrt(2.0))) if diagonal else step_y)
    return off_x, off_y


def near_steps(scale_x: float, scale_y: float) -> tuple[tuple[int, ...], tuple[int, ...]]:
    """The default near-field steps in pixels per axis for a ground scale of
    ``scale_x`` × ``scale_y`` pixels (at least one pixel each)."""
    return (tuple(max(1, round(scale_x * f)) for f in DEFAULT_NEAR_PER_SCALE),
            tuple(max(1, round(scale_y * f)) for f in DEFAULT_NEAR_PER_SCALE))


@dataclass(frozen=True)
class MultiscaleParams:
    """Parameters of the multiscale method, in pixels and DEM vertical units.

    Attributes
    ----------
    base_x, base_y : int
        The smallest piece in pixels (>= 2); level l's piece is ``base * 2**l``.
    levels : int
        Number of piece sizes (>= 1).
    pixel_x, pixel_y : float
        Ground size of a pixel in the DEM's vertical unit (for slopes and relative depths).
    near_x, near_y : tuple of int
        The near-field steps in pixels along each axis (>= 1, as many in each).
    weights : tuple of float
        One weight per near step, then per level (smallest first) one per
        :data:`LEVEL_TERMS` (>= 0).
    """

    base_x: int
    base_y: int
    levels: int
    pixel_x: float
    pixel_y: float
    near_x: tuple[int, ...] = (2, 4, 8)
    near_y: tuple[int, ...] = (2, 4, 8)
    weights: tuple[float, ...] = DEFAULT_WEIGHTS

    def __post_init__(self) -> None:
        if self.base_x < 2 or self.base_y < 2:
            raise ValueError("pieces must be at least 2 pixels on each side")
        if self.levels < 1:
            raise ValueError("at least one piece size")
        for name in ("pixel_x", "pixel_y"):
            value = getattr(self, name)
            if not (value > 0 and np.isfinite(value)):
                raise ValueError(f"{name} must be positive")
        if len(self.near_x) != len(self.near_y) or not all(
                int(v) == v and v >= 1 for v in self.near_x + self.near_y):
            raise ValueError("near steps must be whole pixels >= 1, as many along each axis")
        weights = np.asarray(self.weights, dtype=np.float64)
        if weights.shape != (self.terms(),):
            raise ValueError(f"weights must be {self.terms()} numbers (one per near step, "
                             f"then {len(LEVEL_TERMS)} per level)")
        if not (np.all(np.isfinite(weights)) and np.all(weights >= 0)):
            raise ValueError("weights must be finite numbers >= 0")

    def terms(self) -> int:
        """Number of terms (and weights): the near steps, then the levels' terms."""
        return len(self.near_x) + len(LEVEL_TERMS) * self.levels

    def pieces(self) -> list[SplineParams]:
        """The spline sub-methods (C = 0, k unused), smallest first."""
        return [SplineParams(self.base_x << i, self.base_y << i, 0.0, 0.0)
                for i in range(self.levels)]

    def lattice_of(self, level: int) -> int:
        """The level whose pieces' pivots level ``level``'s surface goes through: its own
        (a Hermite patch) before :data:`SMOOTH_FROM`, the level before from there on (their
        cubic B-spline)."""
        return level - 1 if level >= SMOOTH_FROM and level > 0 else level

    def is_smooth(self, level: int) -> bool:
        """Whether level ``level``'s surface is the B-spline of a finer level's pivots."""
        return self.lattice_of(level) != level

    def taps(self, level: int) -> tuple[float, ...]:
        """The taper of level ``level``'s pivots: :data:`~.tapered_planes.WIDE_TAPS` for a
        smooth level, else :data:`~.tapered_planes.TAPS`."""
        return WIDE_TAPS if self.is_smooth(level) else TAPS

    def piece_sizes(self) -> list[float]:
        """Ground edge of each piece (geometric mean of its sides) in the DEM's vertical unit."""
        return [float(np.sqrt(p.piece_x * self.pixel_x * p.piece_y * self.pixel_y))
                for p in self.pieces()]

    def direction_cosines(self) -> tuple[np.ndarray, np.ndarray]:
        """Ground unit vectors (x along columns, y along rows) of :data:`DIRECTIONS`."""
        ex = np.array([dc * self.pixel_x for _, dc in DIRECTIONS])
        ey = np.array([dr * self.pixel_y for dr, _ in DIRECTIONS])
        length = np.hypot(ex, ey)
        return ex / length, ey / length


def multiscale_halo(params: MultiscaleParams) -> tuple[int, int]:
    """Context (x, y) in pixels: the levels' reach in the pieces of their lattices (a Hermite
    level four of its pieces: its patch, two rounds of filling pivots and the taper's one
    piece beside each; a smooth level five of the pieces it goes through: the B-spline's
    pivots two away), or the largest near step if that is further (either covers ∇Φ's one
    pixel too; its wide taper two pieces beside each). By default six pieces of S (6 S)."""
    pieces = params.pieces()
    reach_x = reach_y = 0
    for level in range(params.levels):
        lattice = pieces[params.lattice_of(level)]
        count = SMOOTH_PIECES_OF_HALO if params.is_smooth(level) else PIECES_OF_HALO
        reach_x = max(reach_x, count * lattice.piece_x)
        reach_y = max(reach_y, count * lattice.piece_y)
    return max(reach_x, max(params.near_x) + 1), max(reach_y, max(params.near_y) + 1)


def multiscale_lattice(params: MultiscaleParams) -> tuple[int, int]:
    """The period (x, y) of read windows: the largest piece whose pivots are computed (a
    multiple of every such piece)."""
    largest = params.pieces()[max(params.lattice_of(level) for level in range(params.levels))]
    return largest.piece_x, largest.piece_y
