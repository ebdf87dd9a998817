"""Calibrating the spline heuristic against the horizon integral it approximates.

For each DEM, sample windows are read (through :mod:`obscurance.io`), the horizon method's W
is computed on them, and the spline method's piece size, C and k are fitted to it:

* for each candidate piece size (multiples of the ground scale S, the default piece), the
  depth L = Ψ − Φ is computed once;
* C and k are then fitted by least squares of ``exp(-k max(L - C, 0))`` against the horizon W
  (:func:`fit_offset_decay`);
* the piece size with the smallest squared error wins.

Reported per DEM: the fitted parameters in map units and relative to S (``piece / S``,
``C / S``, ``k * S``, which is how the defaults are expressed), the Pearson correlation r and
the mean absolute error, for the fitted parameters and for the current defaults.

The multiscale method (:mod:`obscurance.methods.multiscale`) is fitted too: its weights κ
(relative depths) and β (tilts) by least squares (:func:`fit_multiscale_weights`), its pieces
at their defaults. ``methods`` reports r and MAE of every method's defaults.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field

import numpy as np
from rasterio.windows import Window

from .errors import InputError
from .io import DemReader, describe_dem
from .methods.multiscale import multiscale_terms
from .methods.spline import SplineParams, spline_depth, spline_pivots
from .params import MethodOptions, resolve
from .tiling import crop_slices, global_origin, read_window
from .units import METRES_PER_UNIT

#: Candidate piece sizes, as multiples of the ground scale S.
PIECE_FACTORS = (0.5, 0.75, 1.0, 1.5, 2.0, 3.0)


@dataclass(frozen=True)
class CalibrationOptions:
    """What to sample and how to compute the reference.

    Attributes
    ----------
    samples : int
        Sample windows per DEM.
    window : int
        Edge of a sample window in pixels.
    horizon : MethodOptions
        The reference horizon method's options (method is forced to ``horizon``).
    band : int
    nodata : float or None
    max_pixels : int
        Pixels per DEM used in the least-squares fit (a fixed-seed subsample).
    """

    samples: int = 4
    window: int = 384
    horizon: MethodOptions = field(default_factory=lambda: MethodOptions(method="horizon"))
    band: int = 1
    nodata: float | None = None
    max_pixels: int = 60000


@dataclass
class DemCalibration:
    """The result for one DEM (all lengths in metres, k per metre)."""

    path: str
    pixel_m: float
    scale_m: float
    horizon: dict
    piece_m: float
    piece_px: tuple[int, int]
    offset_m: float
    decay_per_m: float
    piece_per_scale: float
    offset_per_scale: float
    decay_times_scale: float
    pearson_r: float
    mean_abs_error: float
    default_pearson_r: float
    default_mean_abs_error: float
    pixels: int
    candidates: list[dict] = field(default_factory=list)
    #: Every method's defaults against the horizon: name -> {pearson_r, mean_abs_error}.
    methods: dict = field(default_factory=dict)
    #: The multiscale method fitted: weights, r, MAE, pieces (px, m), κ / s_i per metre.
    multiscale: dict = field(default_factory=dict)

    def to_dict(self) -> dict:
        """JSON-ready."""
        return asdict(self)


def fit_offset_decay(depth: np.ndarray, target: np.ndarray) -> tuple[float, float, float]:
    """Least-squares C and k of ``W = exp(-k max(L - C, 0))`` against ``target``.

    Parameters
    ----------
    depth : ndarray
        L = Ψ − Φ (metres), 1-D.
    target : ndarray
        Reference W, same shape.

    Returns
    -------
    offset, decay, sse : float
        C (m), k (1/m) and the sum of squared errors.
    """
    from scipy.optimize import least_squares

    spread = float(np.std(depth)) or 1.0

    def residual(p: np.ndarray) -> np.ndarray:
        c, log_k = p
        return np.exp(-math.exp(log_k) * np.maximum(depth - c, 0.0)) - target

    best = None
    for c0 in (-spread, 0.0, spread):
        for k0 in (0.3 / spread, 1.0 / spread, 3.0 / spread):
            fit = least_squares(residual, x0=[c0, math.log(k0)], method="lm", max_nfev=400)
            sse = float(np.sum(fit.fun ** 2))
            if best is None or sse < best[2]:
                best = (float(fit.x[0]), math.exp(float(fit.x[1])), sse)
    return best  # type: ignore[return-value]


def fit_multiscale_weights(depth_sum: np.ndarray, tilt_sum: np.ndarray, target: np.ndarray
                           ) -> tuple[float, float, float]:
    """Least-squares κ and β of ``W = exp(-κ A - β B)`` against ``target``.

    Parameters
    ----------
    depth_sum, tilt_sum : ndarray
        A = Σ max(L_i, 0) / s_i and B = Σ T_i (:func:`~obscurance.methods.multiscale.
        multiscale_terms`), 1-D.
    target : ndarray
        Reference W, same shape.

    Returns
    -------
    depth_weight, tilt_weight, sse : float
    """
    from scipy.optimize import least_squares

    def residual(p: np.ndarray) -> np.ndarray:
        return np.exp(-math.exp(p[0]) * depth_sum - math.exp(p[1]) * tilt_sum) - target

    fit = least_squares(residual, x0=[math.log(0.2), math.log(0.07)], method="lm",
                        max_nfev=400)
    return math.exp(float(fit.x[0])), math.exp(float(fit.x[1])), float(np.sum(fit.fun ** 2))


def _pearson(a: np.ndarray, b: np.ndarray) -> float:
    if a.size < 3 or np.std(a) == 0 or np.std(b) == 0:
        return float("nan")
    return float(np.corrcoef(a, b)[0, 1])


def sample_windows(width: int, height: int, samples: int, size: int) -> list[Window]:
    """Up to ``samples`` windows of ``size`` px spread evenly over the raster (deterministic)."""
    size_x, size_y = min(size, width), min(size, height)
    per_axis = max(1, math.ceil(math.sqrt(samples)))
    xs = np.linspace(0, width - size_x, per_axis).round().astype(int)
    ys = np.linspace(0, height - size_y, per_axis).round().astype(int)
    windows = [Window(int(x), int(y), size_x, size_y) for y in ys for x in xs]
    seen, unique = set(), []
    for w in windows:
        key = (w.col_off, w.row_off)
        if key not in seen:
            seen.add(key)
            unique.append(w)
    return unique[:samples] if len(unique) > samples else unique


def calibrate_dem(path: str, options: CalibrationOptions) -> DemCalibration:
    """Fit the spline method to the horizon method on sample windows of one DEM.

    Raises
    ------
    ObscuranceError
        Bad input or parameters.
    """
    info = describe_dem(path, band=options.band, nodata=options.nodata)
    horizon = resolve(MethodOptions(**{**asdict(options.horizon), "method": "horizon"}), info)
    default = resolve(MethodOptions(z_unit=options.horizon.z_unit), info)
    multiscale = resolve(MethodOptions(method="multiscale", z_unit=options.horizon.z_unit,
                                       piece_size=None), info)
    ms_params = multiscale.method.params
    z_m = METRES_PER_UNIT[default.z_unit]
    base = default.method.params
    cell = default.cell
    scale_m = math.sqrt(base.piece_x * cell.dx_m * base.piece_y * cell.dy_m)
    origin = global_origin(info.transform)
    candidates = []
    for factor in PIECE_FACTORS:
        nx = max(2, round(base.piece_x * factor))
        ny = max(2, round(base.piece_y * factor))
        candidates.append(SplineParams(nx, ny, 0.0, 1.0))
    reach = max(max(3 * p.piece_x, 3 * p.piece_y) for p in candidates)
    halo = tuple(max(a, reach, b) for a, b in zip(horizon.method.halo(),
                                                  multiscale.method.halo()))

    reference, depths, defaults = [], [[] for _ in candidates], []
    ms_depth, ms_tilt = [], []
    with DemReader(info) as reader:
        for window in sample_windows(info.width, info.height, options.samples, options.window):
            source = read_window(window, halo, (1, 1), origin)
            dem, valid = reader.read(source)
            lattice = (origin[0] + int(source.row_off), origin[1] + int(source.col_off))
            crop = crop_slices(window, source)
            w_h = horizon.method.compute(dem, valid, source, lattice, crop)
            keep = np.isfinite(w_h)
            if not keep.any():
                continue
            reference.append(w_h[keep])
            defaults.append(default.method.compute(dem, valid, source, lattice, crop)[keep])
            a, b = multiscale_terms(dem, ms_params, valid, lattice, crop)
            ms_depth.append(a[keep])
            ms_tilt.append(b[keep])
            for i, params in enumerate(candidates):
                pivots = spline_pivots(dem, valid, params, lattice)
                depths[i].append(spline_depth(dem, valid, pivots, params, crop)[keep] * z_m)
    if not reference:
        raise InputError(f"{path}: no valid pixels in the sample windows")
    target = np.concatenate(reference).astype(np.float64)
    default_w = np.concatenate(defaults).astype(np.float64)
    rng = np.random.default_rng(0)
    pick = (rng.choice(target.size, options.max_pixels, replace=False)
            if target.size > options.max_pixels else np.arange(target.size))

    results = []
    for params, parts in zip(candidates, depths):
        depth = np.concatenate(parts).astype(np.float64)
        c, k, sse = fit_offset_decay(depth[pick], target[pick])
        w = np.exp(-k * np.maximum(depth - c, 0.0))
        results.append(dict(piece_px=(params.piece_x, params.piece_y),
                            piece_m=math.sqrt(params.piece_x * cell.dx_m * params.piece_y
                                              * cell.dy_m),
                            offset_m=c, decay_per_m=k, sse=sse,
                            pearson_r=_pearson(w, target),
                            mean_abs_error=float(np.mean(np.abs(w - target)))))
    best = min(results, key=lambda r: r["sse"])

    a, b = np.concatenate(ms_depth), np.concatenate(ms_tilt)
    ms_default = np.exp(-ms_params.depth_weight * a - ms_params.tilt_weight * b).astype(np.float32)
    ms_default = ms_default.astype(np.float64)
    kappa, beta, _ = fit_multiscale_weights(a[pick], b[pick], target[pick])
    ms_fit = np.exp(-kappa * a - beta * b)
    sizes_m = [size * z_m for size in ms_params.piece_sizes()]
    ms_result = dict(
        pieces_px=[(p.piece_x, p.piece_y) for p in ms_params.pieces()], pieces_m=sizes_m,
        depth_weight=kappa, tilt_weight=beta, depth_decay_per_m=[kappa / s for s in sizes_m],
        pearson_r=_pearson(ms_fit, target),
        mean_abs_error=float(np.mean(np.abs(ms_fit - target))),
        default_depth_weight=ms_params.depth_weight,
        default_tilt_weight=ms_params.tilt_weight)
    methods = {
        "spline": dict(pearson_r=_pearson(default_w, target),
                       mean_abs_error=float(np.mean(np.abs(default_w - target)))),
        "multiscale": dict(pearson_r=_pearson(ms_default, target),
                           mean_abs_error=float(np.mean(np.abs(ms_default - target)))),
    }
    p = horizon.method.params
    return DemCalibration(
        path=path, pixel_m=math.sqrt(cell.dx_m * cell.dy_m), scale_m=scale_m,
        horizon=dict(directions=p.directions, radius_m=p.radius_m, decay_per_m=p.decay_per_m),
        piece_m=best["piece_m"], piece_px=best["piece_px"], offset_m=best["offset_m"],
        decay_per_m=best["decay_per_m"], piece_per_scale=best["piece_m"] / scale_m,
        offset_per_scale=best["offset_m"] / scale_m,
        decay_times_scale=best["decay_per_m"] * scale_m,
        pearson_r=best["pearson_r"], mean_abs_error=best["mean_abs_error"],
        default_pearson_r=_pearson(default_w, target),
        default_mean_abs_error=float(np.mean(np.abs(default_w - target))),
        pixels=int(target.size), candidates=results, methods=methods, multiscale=ms_result)


def summarise(results: list[DemCalibration]) -> dict[str, float]:
    """Median dimensionless parameters over DEMs: the suggested defaults."""
    return {
        "piece_per_scale": float(np.median([r.piece_per_scale for r in results])),
        "offset_per_scale": float(np.median([r.offset_per_scale for r in results])),
        "decay_times_scale": float(np.median([r.decay_times_scale for r in results])),
        "multiscale_depth_weight": float(np.median([r.multiscale["depth_weight"]
                                                    for r in results])),
        "multiscale_tilt_weight": float(np.median([r.multiscale["tilt_weight"]
                                                   for r in results])),
    }

