"""Calibrating the heuristics against the horizon integral they approximate, out of sample.

For each DEM, sample windows are read (through :mod:`obscurance.io`) and the horizon method's
W (the reference) is computed on them, together with:

* the multiscale method's terms (:func:`~obscurance.methods.multiscale.
  multiscale_features`) and its W with the current defaults;
* the spline method's depth L = Ψ − Φ for candidate piece sizes (multiples of the ground
  scale S), relative to the piece, and its W with the current defaults.

Then, over all the DEMs given:

* **fits**: the multiscale weights (non-negative least squares of ``exp(−Σ w f)`` against the
  reference, each DEM weighted equally) and the spline method's piece size, C and k relative
  to the piece (the paper's "fine-tuning");
* **leave one out**: for each DEM (or each group of DEMs, e.g. adjacent tiles of one survey),
  both are fitted on the *other* DEMs and scored on it — the out-of-sample Pearson r and mean
  absolute error that the README reports;
* **defaults**: every method's current defaults scored on each DEM (out of sample only for
  DEMs the defaults were not fitted on).

Nothing here is used at run time: the methods' defaults are constants.
"""

from __future__ import annotations

import math
import os
from dataclasses import asdict, dataclass, field

import numpy as np
from rasterio.windows import Window

from .errors import InputError
from .io.reading import DemReader, describe_dem
from .methods.multiscale import left_out_terms, multiscale_features
from .methods.spline import SplineParams, spline_depth, spline_pivots
from .params import DEFAULT_PIECE_PX, MethodOptions, resolve
from .resolvers.horizon import HORIZON
from .resolvers.multiscale import MULTISCALE
from .resolvers.spline import SPLINE
from .engine.tiling import crop_slices, global_origin, read_window
from .units import METRES_PER_UNIT

#: Candidate spline piece sizes, as multiples of the ground scale S.
PIECE_FACTORS = (0.25, 0.5, 1.0, 2.0)
#: The heuristics fitted and scored against the integral (the report's keys, in its order).
HEURISTICS = (MULTISCALE.name, SPLINE.name)
#: How DEMs are left out together: one at a time, or all DEMs of one folder at a time.
LEAVE_OUT = ("file", "folder")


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
        The reference horizon method's options (method is forced to ``horizon``); by default
        the exact march (``horizon_algorithm="exact"``), the integral the others approximate.
    band : int
    nodata : float or None
    max_pixels : int
        Pixels per DEM used in the least-squares fits (a fixed-seed subsample).
    leave_out : {"file", "folder"}
        Leave one DEM out at a time, or every DEM of one folder (adjacent tiles of one survey
        are not independent samples).
    """

    samples: int = 4
    window: int = 384
    horizon: MethodOptions = field(default_factory=lambda: MethodOptions(
        method=HORIZON.name, horizon_algorithm="exact"))
    band: int = 1
    nodata: float | None = None
    max_pixels: int = 8000
    leave_out: str = "file"


@dataclass
class DemSample:
    """What one DEM contributes: the reference and every method's inputs at sampled pixels."""

    path: str
    group: str
    scale_m: float
    terms: int
    target: np.ndarray
    multiscale: np.ndarray
    spline: np.ndarray
    defaults: dict[str, np.ndarray]
    fit_rows: np.ndarray
    #: Multiscale terms the model leaves out (weights 0, not fitted).
    left_out: tuple[int, ...] = ()


@dataclass
class Score:
    """Pearson r and mean absolute error of a method's W against the reference."""

    pearson_r: float
    mean_abs_error: float


@dataclass
class CalibrationReport:
    """The result over all DEMs (see the module docstring). Lengths relative to the piece."""

    dems: list[str]
    groups: list[str]
    scale_m: list[float]
    pixels: list[int]
    #: method -> per DEM, the current defaults' score.
    defaults: dict[str, list[Score]]
    #: method -> per DEM, the score when fitted on the other DEMs (groups).
    out_of_sample: dict[str, list[Score]]
    #: The fits on all DEMs: multiscale weights (near steps, then levels) and spline parameters.
    multiscale_weights: list[float]
    spline_fit: dict[str, float]
    #: method -> per DEM, the fits' in-sample scores (not results: fitted on that DEM too).
    in_sample: dict[str, list[Score]]

    def to_dict(self) -> dict:
        """JSON-ready."""
        return asdict(self)

    def summary(self) -> dict[str, dict[str, float]]:
        """Median and minimum r per method, out of sample and for the defaults."""
        out = {}
        for kind, table in (("out_of_sample", self.out_of_sample), ("defaults", self.defaults)):
            for method, scores in table.items():
                r = np.array([s.pearson_r for s in scores], dtype=np.float64)
                out[f"{kind}:{method}"] = {"median_r": float(np.nanmedian(r)),
                                           "min_r": float(np.nanmin(r))}
        return out


def pearson(a: np.ndarray, b: np.ndarray) -> float:
    """Pearson correlation, NaN when either side is constant."""
    if a.size < 3 or np.std(a) == 0 or np.std(b) == 0:
        return float("nan")
    return float(np.corrcoef(a, b)[0, 1])


def score(w: np.ndarray, target: np.ndarray) -> Score:
    """:class:`Score` of ``w`` against ``target``."""
    return Score(pearson(w, target), float(np.mean(np.abs(w - target))))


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


def sample_dem(path: str, options: CalibrationOptions) -> DemSample:
    """Read sample windows of one DEM and compute the reference and every method's inputs.

    Raises
    ------
    ObscuranceError
        Bad input or parameters; no valid pixel in the windows.
    """
    info = describe_dem(path, band=options.band, nodata=options.nodata)
    z_unit = options.horizon.z_unit
    horizon = resolve(MethodOptions(**{**asdict(options.horizon), "method": HORIZON.name}), info)
    multiscale = resolve(MethodOptions(method=MULTISCALE.name, z_unit=z_unit), info)
    spline = resolve(MethodOptions(method=SPLINE.name, z_unit=z_unit), info)
    scale = resolve(MethodOptions(method=HORIZON.name, z_unit=z_unit), info)
    z_m = METRES_PER_UNIT[scale.z_unit]
    cell = scale.cell
    ms_params = multiscale.method.params  # type: ignore[attr-defined]  # a MultiscaleMethod
    s_m = DEFAULT_PIECE_PX * math.sqrt(cell.dx_m * cell.dy_m)
    nx_s = max(2, round(s_m / cell.dx_m))
    ny_s = max(2, round(s_m / cell.dy_m))
    candidates = [SplineParams(max(2, round(nx_s * f)), max(2, round(ny_s * f)), 0.0, 1.0)
                  for f in PIECE_FACTORS]
    piece_m = [math.sqrt(p.piece_x * cell.dx_m * p.piece_y * cell.dy_m) for p in candidates]
    reach = max(max(3 * p.piece_x, 3 * p.piece_y) for p in candidates)
    halos = (horizon.method.halo(), multiscale.method.halo(), spline.method.halo())
    halo = (max(*(h[0] for h in halos), reach), max(*(h[1] for h in halos), reach))
    origin = global_origin(info.transform)

    target, features, depths = [], [], []
    defaults: dict[str, list[np.ndarray]] = {name: [] for name in HEURISTICS}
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
            target.append(w_h[keep].astype(np.float64))
            f = multiscale_features(dem, ms_params, valid, lattice, crop)
            features.append(f[:, keep].T)
            for name, resolution in zip(HEURISTICS, (multiscale, spline)):
                w = resolution.method.compute(dem, valid, source, lattice, crop)
                defaults[name].append(w[keep].astype(np.float64))
            per_piece = []
            for params, size in zip(candidates, piece_m):
                pivots = spline_pivots(dem, valid, params, lattice)
                per_piece.append(spline_depth(dem, valid, pivots, params, crop)[keep]
                                 * z_m / size)
            depths.append(np.stack(per_piece, axis=-1))
    if not target:
        raise InputError(f"{path}: no valid pixels in the sample windows")
    y = np.concatenate(target)
    rng = np.random.default_rng(0)
    rows = (np.sort(rng.choice(y.size, options.max_pixels, replace=False))
            if y.size > options.max_pixels else np.arange(y.size))
    group = (os.path.dirname(os.path.abspath(path)) if options.leave_out == "folder"
             else os.path.abspath(path))
    return DemSample(path=path, group=group, scale_m=s_m, terms=ms_params.terms(), target=y,
                     multiscale=np.nan_to_num(np.concatenate(features)),
                     spline=np.nan_to_num(np.concatenate(depths)),
                     defaults={k: np.concatenate(v) for k, v in defaults.items()},
                     fit_rows=rows, left_out=tuple(left_out_terms(ms_params)))


def fit_multiscale_weights(samples: list[DemSample],
                           left_out: tuple[int, ...] | list[int] = ()) -> np.ndarray:
    """Non-negative least squares of ``exp(−X w)`` against the reference, DEMs weighted
    equally; the weights of the terms ``left_out`` (indices) are 0."""
    from scipy.optimize import least_squares

    x = np.concatenate([s.multiscale[s.fit_rows] for s in samples])
    fitted = np.ones(x.shape[1], dtype=bool)
    fitted[[i for i in left_out if i < x.shape[1]]] = False
    x = x[:, fitted]
    y = np.concatenate([s.target[s.fit_rows] for s in samples])
    sw = np.sqrt(np.concatenate([np.full(s.fit_rows.size, 1.0 / s.fit_rows.size)
                                 for s in samples]))

    def residual(w: np.ndarray) -> np.ndarray:
        return (np.exp(-x @ w) - y) * sw

    fit = least_squares(residual, np.full(x.shape[1], 0.05), bounds=(0.0, np.inf))
    weights = np.zeros(fitted.size)
    weights[fitted] = fit.x
    return weights


def fit_offset_decay(depth: np.ndarray, target: np.ndarray,
                     weights: np.ndarray | None = None) -> tuple[float, float, float]:
    """Least-squares C and k of ``W = exp(-k max(L - C, 0))`` against ``target``.

    Parameters
    ----------
    depth : ndarray
        L = Ψ − Φ, 1-D (any unit; C comes out in it and k per it).
    target : ndarray
        Reference W, same shape.
    weights : ndarray, optional
        Per-sample weights of the squared errors.

    Returns
    -------
    offset, decay, sse : float
        C, k and the (weighted) sum of squared errors.
    """
    from scipy.optimize import least_squares

    spread = float(np.std(depth)) or 1.0
    sw = np.ones_like(depth) if weights is None else np.sqrt(weights)

    def residual(p: np.ndarray) -> np.ndarray:
        c, log_k = p
        return (np.exp(-math.exp(log_k) * np.maximum(depth - c, 0.0)) - target) * sw

    best = None
    for c0 in (-spread, 0.0, spread):
        for k0 in (0.3 / spread, 1.0 / spread, 3.0 / spread):
            fit = least_squares(residual, x0=[c0, math.log(k0)], method="lm", max_nfev=400)
            sse = float(np.sum(fit.fun ** 2))
            if best is None or sse < best[2]:
                best = (float(fit.x[0]), math.exp(float(fit.x[1])), sse)
    return best  # type: ignore[return-value]


def fit_spline(samples: list[DemSample]) -> dict[str, float]:
    """The piece factor, C / piece and k × piece fitting all samples best (pooled)."""
    y = np.concatenate([s.target[s.fit_rows] for s in samples])
    weights = np.concatenate([np.full(s.fit_rows.size, 1.0 / s.fit_rows.size) for s in samples])
    best = None
    for index, factor in enumerate(PIECE_FACTORS):
        x = np.concatenate([s.spline[s.fit_rows, index] for s in samples])
        c, k, sse = fit_offset_decay(x, y, weights)
        if best is None or sse < best["sse"]:
            best = {"piece_per_scale": factor, "index": index, "offset_per_piece": c,
                    "decay_times_piece": k, "sse": sse}
    return best  # type: ignore[return-value]


def _multiscale_w(sample: DemSample, weights: np.ndarray) -> np.ndarray:
    return np.exp(-sample.multiscale @ weights)


def _spline_w(sample: DemSample, fit: dict[str, float]) -> np.ndarray:
    x = sample.spline[:, int(fit["index"])]
    return np.exp(-fit["decay_times_piece"] * np.maximum(x - fit["offset_per_piece"], 0.0))


def calibrate(paths: list[str], options: CalibrationOptions) -> CalibrationReport:
    """Fit and score the heuristics against the horizon integral over several DEMs.

    Raises
    ------
    ObscuranceError
        Bad input or parameters.
    """
    if options.leave_out not in LEAVE_OUT:
        raise ValueError(f"leave_out must be one of {LEAVE_OUT}")
    samples = [sample_dem(path, options) for path in paths]
    if len({s.terms for s in samples}) != 1:
        raise InputError("the DEMs resolve to different numbers of multiscale terms")
    left_out = samples[0].left_out
    weights = fit_multiscale_weights(samples, left_out)
    spline_fit = fit_spline(samples)
    groups = sorted({s.group for s in samples})
    out_of_sample: dict[str, list[Score | None]] = {m: [None] * len(samples)
                                                    for m in HEURISTICS}
    for group in groups:
        train = [s for s in samples if s.group != group]
        if not train:
            continue
        w_fit, s_fit = fit_multiscale_weights(train, left_out), fit_spline(train)
        for i, s in enumerate(samples):
            if s.group == group:
                out_of_sample[MULTISCALE.name][i] = score(_multiscale_w(s, w_fit), s.target)
                out_of_sample[SPLINE.name][i] = score(_spline_w(s, s_fit), s.target)
    nan = Score(float("nan"), float("nan"))
    return CalibrationReport(
        dems=[s.path for s in samples], groups=[s.group for s in samples],
        scale_m=[s.scale_m for s in samples], pixels=[int(s.target.size) for s in samples],
        defaults={m: [score(s.defaults[m], s.target) for s in samples]
                  for m in HEURISTICS},
        out_of_sample={m: [v or nan for v in values] for m, values in out_of_sample.items()},
        multiscale_weights=weights.tolist(),
        spline_fit={k: float(v) for k, v in spline_fit.items()},
        in_sample={MULTISCALE.name: [score(_multiscale_w(s, weights), s.target)
                                     for s in samples],
                   SPLINE.name: [score(_spline_w(s, spline_fit), s.target) for s in samples]},
    )
