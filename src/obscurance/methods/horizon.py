r"""Horizon-based obscurance of a heightfield.

For a surface point :math:`P` with unit normal :math:`n`, the obscurance of
Zhukov et al. (as used by A. V. Smal, *Illumination model for landscapes*) is

.. math::

    W(P) = \frac{1}{\pi} \int_{\omega \cdot n > 0}
           \rho(L(P, \omega))\, (\omega \cdot n)\, d\omega,
    \qquad \rho(L) = 1 - e^{-k L},

where :math:`L` is the 3-D distance from :math:`P` to the first intersection
of the ray :math:`\omega` with the terrain (:math:`L = \infty`,
:math:`\rho = 1`, when the ray is unobstructed within the search radius).
A plane gives :math:`W = 1`; :math:`W` increases with :math:`k`; the limit
:math:`k \to 0` is the sky-view factor in the projected-solid-angle
(cosine-weighted) sense.

Discretisation
--------------
* **Azimuths.** ``directions`` azimuths :math:`\varphi_a = 2\pi a/N`,
  the first one north (towards decreasing row index), clockwise (azimuth
  :math:`\pi/2` is east, towards increasing column index).
  Ground unit vector :math:`h = (\sin\varphi, \cos\varphi)`
  (east, north).
* **Normal.** :math:`n \propto (-z_x, -z_y, 1)` from the gradient of
  ``dem * z_to_m`` in ground units (metres per metre): central
  differences, one-sided where a neighbour is nodata or outside the array,
  zero where both are missing.  Column spacing is ``dx_m[row of P]``, row
  spacing ``dy_m``.  In azimuth
  :math:`\varphi` the tangent plane has elevation tangent
  :math:`s = \nabla z \cdot h`; rays below it are excluded.
* **Elevation integral.** With :math:`t = \tan\alpha` (elevation
  :math:`\alpha`), :math:`\omega \cdot n\, d\omega \propto
  (t - s)/(1 + t^2)^2\, dt\, d\varphi`.  Per azimuth the unobstructed
  weight :math:`T(s) = \int_s^\infty (t-s)(1+t^2)^{-2} dt =
  1/2 - s\pi/4 + s\arctan(s)/2` and the obscured deficit
  :math:`D = \int (1 - \rho) (t-s)(1+t^2)^{-2} dt` are accumulated, and
  :math:`W = 1 - \sum_a D_a / \sum_a T_a` (the common factor
  :math:`1/|(-z_x,-z_y,1)|` cancels).  A plane therefore gives exactly 1.
* **Marching.** Along each azimuth the ray is sampled DDA-style: step
  :math:`k` lies exactly on the ray, one whole pixel along the dominant axis
  (ground step :math:`\ell = \min(dx/|\sin\varphi|, dy/|\cos\varphi|)`,
  ``dx = dx_m[row of P]``) and the terrain height there is the *linear*
  interpolation of the two pixels straddling the ray along the other axis
  (bilinear sampling restricted to the ray; exact for planes).  Samples
  with ground distance :math:`d_k = k\ell \le` ``radius_m`` are used.
* **Horizon records.** The running maximum elevation tangent :math:`B`
  starts at :math:`s`.  When sample :math:`k` (tangent :math:`t_k =
  h_k/d_k`, :math:`h_k` its height above :math:`P`) raises it from
  :math:`B` to :math:`t_k`, the rays with :math:`t \in (B, t_k]` first hit
  the terrain between samples :math:`k-1` and :math:`k`.  That band
  contributes :math:`e^{-kL}` times its exact (closed-form) weight, with
  :math:`L` for the ray at the band's middle angle :math:`\alpha_m`:
  :math:`L = x/\cos\alpha_m`, :math:`x` the horizontal distance where that
  ray crosses the straight terrain segment between samples :math:`k-1` and
  :math:`k` (sample :math:`-1` is :math:`P` itself, so a wall through
  :math:`P` gives :math:`L = 0`; :math:`x = d_k` if sample :math:`k-1` is
  nodata).  Bands wider than 0.1 rad are split into equal-angle pieces, each
  with its own :math:`L`.  Rays above the final maximum have
  :math:`\rho = 1`.  ``decay_per_m = 0`` is the limit :math:`k \to 0`
  (:math:`\rho = 0` for every obstructed ray).
* **Nodata and edges.** Nodata pixels (``valid == False`` or non-finite
  ``dem``) are "no terrain": a sample interpolated from one never raises the
  horizon, but marching continues past it.  Marching stops at the array
  edge (rays leaving the data are unobstructed).  :math:`W` is NaN at nodata
  pixels.
* **Precision.** Sample tangents (the far samples' distances too), the narrow-band test and
  per-band deficits are single precision (relative error ~1e-7 for a tangent, ~1e-6 for a
  deficit), the sums and the unobstructed weights double precision.

Far field: sliding-window maxima (``algorithm="pyramid"``, the default)
---------------------------------------------------------------------
The exact march above costs one sample per pixel of radius. The default keeps it for the
first ``near_px`` samples (24) and beyond takes ``per_octave`` samples (12) per octave of
distance: in octave ``o`` (from ``24 * 2**(o-1)`` to ``24 * 2**o`` steps) one sample every
``2**l`` steps, ``l = o`` (with other settings ``l = o + coarse``), read from level ``l`` of
the *far field*: at every pixel, the highest height in the window of ``2**l x 2**l`` pixels
centred there, and the positions of the leftmost, rightmost, topmost and bottommost pixels
of that height (:func:`._horizon_sampler.build_far_field`, by doubling: four reads a pixel a
level). A far sample reads the window centred on the ray's sample point (to half a pixel):
its tangent is that of the window's highest pixel at its own distance from P (of the two
extremes facing P along the two axes, the nearer for a point above P, the farther below),
and so is its distance in the bands' decay term: a band's rays meet the segment between the
points the two samples' tangents are of. The windows move with P, so the result is
shift-invariant: there is no grid of cells (a pyramid of cells anchored to the pixel grid
drew a checker of its cells). A ray costs ``24 + 12 log2(R / 24)`` samples instead of
``R``: 48 instead of 96 at the default radius, 84 instead of 800 at 800 px.

What is computed: the exact march's records and bands on a profile made of the exact
samples near P and, farther out, of the highest terrain of windows a twelfth to a
twenty-fourth of the distance wide around the ray. What it approximates:

* the horizon angle of far terrain: a far peak up to half a window beside the ray counts as
  on the ray, which raises the horizon where the ray climbs a slope obliquely (a crater's
  wall seen from inside its bowl) and lowers it a little where the terrain falls away below
  P (of a window, the highest pixel is not always the one of the largest tangent): W off
  by 1e-5 to 1e-4 on real DEMs;
* the decay term: the distance ``L`` to the first hit of each band of elevations is taken on
  the straight segment between two successive samples' points, as in the exact march, but far
  away the samples are a window apart, so ``L`` is known to a twelfth of the distance; a band
  hit at ``L`` has the deficit ``exp(-k L)``, so with the default decay (one over the piece
  size) the far bands weigh little.

Measured against the exact march (``docs/method-horizon.md``, ``tests/test_horizon_artifacts.py``,
``tests/test_horizon_pyramid.py``): p99 of |dDN| 1-2 on synthetic landforms and real DEMs
at the default radius; mean ``|dW|`` below 1e-4 and r >= 0.999. ``algorithm="exact"`` is
the exact march, the reference. The far field holds 12 bytes a pixel a level (int8
offsets; 20 beyond level 8): levels 1-2 at the default radius, 1-6 at 30 S.

Implementation: for each row and azimuth, all pixels of the row advance together one
sample at a time: the ray's elevation tangent at the sample (vectorised loops; for a far
sample, a contiguous run of the far field's row: :func:`._horizon_sampler.sample_tangents`),
then a byte per pixel where it rises above the running maximum
(vectorised), then those pixels, found 64 at a time from the bytes packed into a word: the
band of rays between the old and the new maximum is buffered, and the buffer is evaluated
in a vectorised loop. Only the rows and columns asked for (``crop``) are computed; the rest
of the array is context. Rows are spread over threads (the kernels release the GIL). Each
pixel depends only on pixels within ``ceil(radius_m)`` pixels (plus half the farthest far-field
window and one; at least the gradient's one) and on ``dx_m`` of its own
row, and is computed the same way whatever its neighbours, the thread count or the buffer
state, so windows with the halo from :func:`horizon_halo_px` reproduce the whole-array
result bit for bit.
"""

from __future__ import annotations

import math
import threading
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from collections.abc import Callable

import numpy as np
from rasterio.windows import Window

from ..units import GroundRows

__all__ = ["ALGORITHMS", "DEFAULT_NEAR_PX", "DEFAULT_PER_OCTAVE", "HorizonMethod", "HorizonParams",
           "azimuths", "far_field", "horizon_halo_px", "horizon_obscurance", "rows_on_threads",
           "sample_schedule"]

#: ``pyramid``: exact near P, sliding-window maxima far away (the default; the name is kept
#: from the anchored pyramid it replaced); ``exact``: the march with one sample per pixel all
#: the way (the reference).
ALGORITHMS = ("pyramid", "exact")
#: Exact samples before the far field takes over.
DEFAULT_NEAR_PX = 24
#: Far samples per octave of distance (``near_px / 2``: windows a twelfth to a twenty-fourth
#: of their distance wide; ``near_px / 4``, ``near_px / 8``, ...: twice, four times as wide).
DEFAULT_PER_OCTAVE = 12
#: Most rows a thread takes at a time.
_ROWS_PER_BLOCK = 8


def _near(algorithm: str, near_px: int) -> int:
    if algorithm not in ALGORITHMS:
        raise ValueError(f"unknown horizon algorithm {algorithm!r} "
                         f"(one of {', '.join(ALGORITHMS)})")
    return 0 if algorithm == "exact" else max(2, int(near_px))


def _coarse(near: int, per_octave: int) -> int:
    """Levels skipped so that an octave has ``per_octave`` samples (at least one)."""
    coarse = 0
    while near >> (2 + coarse) >= max(1, per_octave):
        coarse += 1
    return coarse


def _far_levels(radius_m: float, dx_m_min: float, dy_m: float, algorithm: str, near_px: int,
                per_octave: int) -> int:
    """The far field's highest level (0: none) at this radius."""
    from ._horizon_sampler import far_levels

    near = _near(algorithm, near_px)
    return far_levels(radius_m / min(dx_m_min, dy_m), near, _coarse(near, per_octave))


def sample_schedule(radius_m: float, dx_m_min: float, dy_m: float, algorithm: str = "pyramid",
                    near_px: int = DEFAULT_NEAR_PX,
                    per_octave: int = DEFAULT_PER_OCTAVE) -> tuple[int, int, int]:
    """``(near, coarse, levels)`` of the horizon method's samples at this radius: the exact
    samples (0: all of them), the levels skipped per octave and the far field's highest
    level (0: none), for :func:`._horizon_sampler.row_tables` and
    :func:`._horizon_sampler.build_far_field` in kernels that march the horizon's rays."""
    near = _near(algorithm, near_px)
    return (near, _coarse(near, per_octave),
            _far_levels(radius_m, dx_m_min, dy_m, algorithm, near_px, per_octave))


def horizon_halo_px(radius_m: float, dx_m_min: float, dy_m: float, algorithm: str = "pyramid",
                    near_px: int = DEFAULT_NEAR_PX,
                    per_octave: int = DEFAULT_PER_OCTAVE) -> tuple[int, int]:
    """Pixels (x, y) of context a window needs on each side so that tiled == untiled.

    Parameters
    ----------
    radius_m : float
        Search radius in metres, as passed to :func:`horizon_obscurance`.
    dx_m_min : float
        Smallest ground width of a pixel (column spacing) among the rows of
        the window, in metres.
    dy_m : float
        Ground height of a pixel (row spacing) in metres.
    algorithm : {"pyramid", "exact"}
    near_px, per_octave : int
        Exact samples and far samples per octave of the pyramid algorithm.

    Returns
    -------
    tuple of int
        ``(halo_x, halo_y)``: columns and rows of context needed on each side.
        An exact sample lies at most ``radius / spacing`` pixels from its origin along
        the ray's major axis (on a whole pixel there), and the two pixels it interpolates
        across the other axis at most ``ceil(radius / spacing)`` from it: that is the
        halo, and exactly the reach (a peak that far along an axis is sampled, one pixel
        further is not), at least the gradient's one pixel. The far field's farthest
        samples read a window of ``2**level`` pixels centred on the ray: half of it and one
        pixel more (:func:`._horizon_sampler.far_reach_px`).
    """
    if not (radius_m >= 0 and math.isfinite(radius_m) and dx_m_min > 0 and dy_m > 0):
        raise ValueError("radius_m must be finite and >= 0, cell sizes > 0")
    from ._horizon_sampler import far_reach_px

    extra = far_reach_px(_far_levels(radius_m, dx_m_min, dy_m, algorithm, near_px, per_octave))
    hx = max(1, int(math.ceil(radius_m / dx_m_min)) + extra)
    hy = max(1, int(math.ceil(radius_m / dy_m)) + extra)
    return hx, hy


def azimuths(directions: int) -> tuple[np.ndarray, np.ndarray]:
    """``(sin, cos)`` of the azimuths ``2 pi a / N`` (first north, clockwise), exact on the
    axes and, for even ``N``, exactly antipodal."""
    nd = int(directions)
    az = 2.0 * np.pi * np.arange(nd) / nd
    sin_a = np.sin(az)
    cos_a = np.cos(az)
    for v in (sin_a, cos_a):  # exact values on the axes
        v[np.abs(v) < 1e-12] = 0.0
        one = np.abs(v) > 1.0 - 1e-12
        v[one] = np.sign(v[one])
    if nd % 2 == 0:  # exact antipodal symmetry
        sin_a[nd // 2:] = -sin_a[: nd // 2]
        cos_a[nd // 2:] = -cos_a[: nd // 2]
    return sin_a, cos_a


def rows_on_threads(r0: int, r1: int, threads: int | None, job: Callable[[int, int], None],
                    name: str = "horizon") -> None:
    """``job(first, end)`` over blocks of the rows ``[r0, r1)`` on ``threads`` threads
    (default: numba's thread count): the threads take blocks of rows as they go (not a
    fixed share each), so a thread slowed by the rest of the machine does fewer instead of
    holding the others back."""
    from .._jit import numba

    n = max(1, min(int(threads or numba.get_num_threads()), r1 - r0))
    if n == 1:
        job(r0, r1)
        return
    block = max(1, min(_ROWS_PER_BLOCK, (r1 - r0) // (4 * n)))
    firsts = iter(range(r0, r1, block))
    lock = threading.Lock()

    def worker() -> None:
        while True:
            with lock:
                first = next(firsts, None)
            if first is None:
                return
            job(first, min(r1, first + block))

    with ThreadPoolExecutor(max_workers=n, thread_name_prefix=name) as pool:
        for future in [pool.submit(worker) for _ in range(n)]:
            future.result()


def far_field(z: np.ndarray, levels: int, threads: int | None = None
              ) -> tuple[np.ndarray, np.ndarray, int]:
    """:func:`._horizon_sampler.build_far_field` of ``z`` (float64, nodata = -inf) with the
    rows of each level shared by ``threads`` threads (:func:`rows_on_threads`; the values do
    not depend on them): ``(height, offset, pad)``."""
    from ._horizon_sampler import build_far_level, far_field_arrays

    height, offset = far_field_arrays(z.shape[0], z.shape[1], levels)
    for lev in range(1, levels + 1):
        def rows_of(first: int, end: int, lev: int = lev) -> None:
            build_far_level(z, lev, levels, height, offset, first, end)

        rows_on_threads(0, height.shape[1], threads, rows_of, "far-field")
    return height, offset, (1 << (levels - 1)) if levels > 0 else 0


def horizon_obscurance(dem: np.ndarray, valid: np.ndarray, dx_m: np.ndarray, dy_m: float,
                       z_to_m: float, radius_m: float, directions: int, decay_per_m: float,
                       crop: tuple[slice, slice] | None = None, origin: tuple[int, int] = (0, 0),
                       algorithm: str = "pyramid", near_px: int = DEFAULT_NEAR_PX,
                       per_octave: int = DEFAULT_PER_OCTAVE,
                       threads: int | None = None) -> np.ndarray:
    """Return W as float32 array of ``dem[crop].shape``, NaN where not valid.

    Parameters
    ----------
    dem : numpy.ndarray
        2-D elevation array (any real dtype), in units of ``1 / z_to_m`` metres.
    valid : numpy.ndarray
        2-D bool array, same shape; ``False`` marks nodata (non-finite ``dem``
        values are treated as nodata too).
    dx_m : numpy.ndarray
        1-D array of length ``dem.shape[0]``: ground width of a pixel
        (column spacing) for each row, in metres.
    dy_m : float
        Ground height of a pixel (row spacing), in metres.
    z_to_m : float
        Factor converting ``dem`` values to metres.
    radius_m : float
        Search radius in metres (ground distance).
    directions : int
        Number of azimuths, evenly spaced, first one north, clockwise.
    decay_per_m : float
        Decay ``k >= 0`` of :math:`\\rho(L) = 1 - e^{-kL}`, in 1/m.
    crop : (slice, slice), optional
        The part of ``dem`` whose W is wanted (default: all of it); the rest is context and
        is not computed.
    origin : (int, int)
        Global (row, column) of ``dem[0, 0]`` in the raster's pixel grid. The result does
        not depend on it (the far field's windows move with each pixel; kept for callers
        that pass it).
    algorithm : {"pyramid", "exact"}
        ``pyramid`` (default): exact samples near P, sliding-window maxima beyond;
        ``exact``: one sample per pixel all the way (the reference). See the module
        docstring.
    near_px, per_octave : int
        Exact samples, and far samples per octave of distance, of the pyramid algorithm.
    threads : int, optional
        Threads sharing the rows (default: numba's thread count). The result does not
        depend on it.

    Returns
    -------
    numpy.ndarray
        float32 array of ``dem[crop].shape`` with the obscurance in [0, 1]; NaN
        where not valid.

    Notes
    -----
    See the module docstring for the discretisation.  The inputs are not
    modified; the result is deterministic, independent of the number of
    threads, and depends only on data within ``radius_m`` of each pixel
    (see :func:`horizon_halo_px`).
    """
    from ._horizon_kernels import horizon_rows

    dem = np.asarray(dem)
    valid = np.asarray(valid, dtype=bool)
    if dem.ndim != 2 or valid.shape != dem.shape:
        raise ValueError("dem must be 2-D and valid must have the same shape")
    rows, cols = dem.shape
    dx = np.array(dx_m, dtype=np.float64).reshape(-1)  # a writable copy: one compiled signature
    if dx.shape[0] != rows:
        raise ValueError("dx_m must have one entry per row")
    if not (np.all(np.isfinite(dx)) and np.all(dx > 0) and math.isfinite(dy_m) and dy_m > 0):
        raise ValueError("cell sizes must be finite and > 0")
    if not (math.isfinite(radius_m) and radius_m >= 0):
        raise ValueError("radius_m must be finite and >= 0")
    if int(directions) != directions or int(directions) < 1:
        raise ValueError("directions must be a positive integer")
    if not (math.isfinite(decay_per_m) and decay_per_m >= 0):
        raise ValueError("decay_per_m must be finite and >= 0")
    if not (math.isfinite(z_to_m) and z_to_m > 0):
        raise ValueError("z_to_m must be finite and > 0")
    near = _near(algorithm, near_px)
    if crop is None:
        crop = (slice(0, rows), slice(0, cols))
    (r0, r1, _), (c0, c1, _) = crop[0].indices(rows), crop[1].indices(cols)
    r1, c1 = max(r0, r1), max(c0, c1)
    out = np.empty((r1 - r0, c1 - c0), np.float32)
    if out.size == 0:
        return out

    # float64 working copy in DEM units (z_to_m is applied to the tangents)
    z = np.array(dem, dtype=np.float64)  # a new array
    z[~(valid & np.isfinite(z))] = -np.inf

    sin_a, cos_a = azimuths(int(directions))
    coarse = _coarse(near, per_octave)
    levels = _far_levels(radius_m, float(dx.min()), float(dy_m), algorithm, near_px, per_octave)
    far = far_field(z, levels, threads)
    def rows_of(row_first: int, row_end: int) -> None:
        horizon_rows(z, float(z_to_m), dx, float(dy_m), float(radius_m), sin_a, cos_a,
                     float(decay_per_m), near, coarse, far, r0, row_first, row_end,
                     c0, c1, out)

    rows_on_threads(r0, r1, threads, rows_of, "horizon")
    return out


# ---------------------------------------------------------------- the adapter for the tiler
@dataclass(frozen=True)
class HorizonParams:
    """Parameters of the horizon method, in metres.

    Attributes
    ----------
    directions : int
        Azimuths (>= 1).
    radius_m : float
        Search radius on the ground.
    decay_per_m : float
        k of ρ(L) = 1 − exp(−k L), L the 3-D distance to the terrain, per metre.
    z_to_m : float
        Metres per DEM vertical unit.
    algorithm : str
        ``pyramid`` (exact near each pixel, sliding-window maxima far away; the default)
        or ``exact`` (one sample per pixel of radius: the reference), see
        :mod:`obscurance.methods.horizon`.
    """

    directions: int
    radius_m: float
    decay_per_m: float
    z_to_m: float
    algorithm: str = "pyramid"

    def __post_init__(self) -> None:
        if self.directions < 1:
            raise ValueError("at least one direction")
        if not (self.radius_m > 0 and np.isfinite(self.radius_m)):
            raise ValueError("the radius must be positive")
        if not (self.decay_per_m >= 0 and np.isfinite(self.decay_per_m)):
            raise ValueError("decay must be a finite number >= 0")
        if self.algorithm not in ("pyramid", "exact"):
            raise ValueError("the horizon algorithm is pyramid or exact")


@dataclass(frozen=True)
class HorizonMethod:
    """The obscurance integral by horizon marching (:func:`horizon_obscurance`).

    ``rows`` gives each raster row's ground pixel width (geographic rasters narrow towards the
    poles); ``halo_px`` covers the radius (and the far field's farthest windows) for the narrowest
    pixel of the raster. Only the kept pixels (``crop``) are computed.
    """

    params: HorizonParams
    rows: GroundRows
    halo_px: tuple[int, int]
    name: str = "horizon"
    product: str = "obscurance"
    @property
    def bytes_per_pixel(self) -> float:
        """Bytes per read pixel: the DEM as read (float32) and its mask (5 B), the float64
        copy (8 B), the float32 result (4 B), 7 B of temporaries, and 12 B per level of the
        far field (a float32 maximum and four int8 offset pairs; 20 B beyond level 8), with
        5 % for its margin: levels 1-2 at the default radius (49 B), 1-5 at 800 px (87 B),
        1-6 at 30 S (100 B)."""
        p = self.params
        if p.algorithm == "exact":
            return 24.0
        from ._horizon_sampler import far_field_bytes_per_pixel, far_levels

        near = _near(p.algorithm, DEFAULT_NEAR_PX)
        reach = max(self.halo_px)  # (the radius in pixels and a little more: an upper bound)
        levels = far_levels(reach, near, _coarse(near, DEFAULT_PER_OCTAVE))
        return 24.0 + 1.05 * far_field_bytes_per_pixel(levels)

    #: one window's rows are spread over threads (see :func:`horizon_obscurance`)
    threaded: bool = True

    def halo(self) -> tuple[int, int]:
        return self.halo_px

    def lattice(self) -> tuple[int, int]:
        return 1, 1

    def compute(self, dem: np.ndarray, valid: np.ndarray, window: Window,
                lattice_origin: tuple[int, int],
                crop: tuple[slice, slice] | None = None) -> np.ndarray:
        p = self.params
        dx = self.rows.dx_at(int(window.row_off) + np.arange(dem.shape[0]))
        return horizon_obscurance(dem, valid, dx, self.rows.dy_m, p.z_to_m, p.radius_m,
                                  p.directions, p.decay_per_m, crop=crop,
                                  origin=lattice_origin, algorithm=p.algorithm)

    def metadata(self) -> dict[str, str]:
        p = self.params
        return {"OBSCURANCE_METHOD": "horizon",
                "OBSCURANCE_DIRECTIONS": str(p.directions),
                "OBSCURANCE_RADIUS_M": f"{p.radius_m:.10g}",
                "OBSCURANCE_DECAY_PER_M": f"{p.decay_per_m:.10g}",
                "OBSCURANCE_HORIZON_ALGORITHM": p.algorithm}
