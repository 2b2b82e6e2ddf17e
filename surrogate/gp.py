"""`GPSurrogate`: one Gaussian-process regressor per output over a table of DEM runs."""
from __future__ import annotations

import contextlib
import html
import warnings
from collections.abc import Mapping, Sequence

import numpy as np
import pandas as pd
from scipy.linalg import solve_triangular
from scipy.stats import qmc
from sklearn.base import BaseEstimator
from sklearn.exceptions import ConvergenceWarning
from sklearn.gaussian_process import GaussianProcessRegressor
from sklearn.utils.validation import check_is_fitted
from threadpoolctl import threadpool_limits

from . import data as _data
from . import io as _io
from .kernels import TREATMENTS, build_kernel, design_width, matern_components
from .validation import consistency_scale, leave_group_out, q2, student_t_scale, validation_table

SINGLE_THREAD_BELOW = 1500
"""Below this many training rows BLAS runs single-threaded: on the small matrices of a DEM
study, thread start-up costs ~10x the work (measured 32x32 solves: 35 µs vs 310 µs)."""


def _blas_limit(n: int):
    return threadpool_limits(1, user_api="blas") if n < SINGLE_THREAD_BELOW else contextlib.nullcontext()


PRIOR_MEANS = ("constant", "screw_conveyor", "auto")
"""Prior means of :class:`GPSurrogate` (see its ``prior_mean`` parameter)."""

INTERVAL_CALIBRATIONS = ("auto", "t", "cv", "none")
"""Interval calibrations of :class:`GPSurrogate` (the first is the default)."""


def _resolved_calibration(value: str, several_fidelities: bool) -> str:
    """``interval_calibration`` with ``"auto"`` resolved: ``"cv"`` for several fidelities, else ``"t"``."""
    return value if value != "auto" else "cv" if several_fidelities else "t"

SCREW_INPUTS = ("barrel_ratio", "helical_angle")
"""The inputs the screw-conveyor prior mean is a function of (Dg/Dy, degrees)."""

DEFAULT_TREATMENT = "exchangeable"
"""Default categorical treatment, chosen by cross-validation (see the package docstring)."""


class GPSurrogate(BaseEstimator):
    """Gaussian-process surrogate of DEM outputs over continuous and categorical inputs.

    Parameters
    ----------
    inputs : mapping name -> (low, high), or list of names
        Continuous inputs and their bounds (input units); a name without bounds takes the
        training data's range. Inputs are scaled to the unit box by these bounds.
    categorical : mapping name -> levels, list of names, or None
        Categorical inputs (e.g. ``{"loading_mode": ["ejection", "pushing"]}``); levels
        ``None`` are taken from the data (sorted).
    outputs : list of str
        Numeric columns to model, one GP each.
    seed : int or None
        Seeds the restarts of the hyper-parameter search (output ``i`` uses ``seed + i``).
    treatment : {"exchangeable", "additive", "onehot"}
        How categorical inputs enter the kernel (see :mod:`surrogate.kernels`).
    n_restarts : int
        Random restarts of the marginal-likelihood optimisation (besides the default start).
    length_scale_bounds : (float, float)
        Bounds of the Matern length scales, in unit-box units (fractions of each input's range).
    noise_bounds : (float, float)
        Bounds of the noise variance, in units of the output's variance.
    missing : {"error", "drop"}
        NaN in an output: raise naming column and rows, or drop those rows for that output only.
    out_of_bounds : {"warn", "error", "ignore"}
        Inputs outside their bounds (in training or prediction data).
    cv : {"design", "row"}
        Validation blocks: leave one design (all its replicates) out, or one row.
    interval_calibration : {"auto", "t", "cv", "none"}
        The fitted hyper-parameters are point estimates; with the few designs of a DEM study
        the plain GP interval is over-confident (measured in ``docs/surrogate.md``). ``"auto"``
        (default): ``"t"`` for one fidelity, ``"cv"`` with ``fidelity`` (where the Student-t
        factor counts the cheap designs and covers too little). ``"t"``: the latent standard
        deviation is multiplied by t(ν)/z at 95 %, ν = designs
        − fitted hyper-parameters (:func:`surrogate.validation.student_t_scale`). ``"cv"``:
        by the factor (>= 1) that makes the held-out design means of a 5-fold refit
        consistent (:func:`surrogate.validation.consistency_scale`; 6 fits instead of 1, more
        conservative with few designs). ``"none"``: the plain GP interval.
    prior_mean : {"constant", "screw_conveyor", "auto"}
        ``"constant"`` (default): the GP's mean is the data's mean. ``"screw_conveyor"``: a
        linear trend in the screw conveyor's fill, ``log ψ`` with ψ ∝ 1 / ((1 − (Dg/Dy)²) tan α)
        (the throughput ψ = 4·D·B·v·k_s / [π (Dy² − Dg²) · π Dy tan α · n] of a helical
        conveyor at fixed drum, haulage and speed), its slope learned per categorical level
        (correlated by a learned ρ) as part of the kernel, so its uncertainty is in every
        interval. Needs the inputs ``barrel_ratio`` (Dg/Dy) and ``helical_angle`` (degrees).
        ``"auto"``: per output, whichever of the two has the higher leave-one-design-out Q²
        within each loading mode (averaged over the modes; both are in ``prior_q2_``).
    fidelity : mapping {column: levels} or None
        Runs of several fidelities (e.g. ``{"preset": ["smoke", "lab", "paper"]}``, levels
        cheapest first) in one model: the fidelity is an input of the GP, the correlation
        between levels is learned (:mod:`surrogate.kernels`, Kennedy & O'Hagan's
        auto-regressive model), the noise is learned per level, and a prediction frame without
        that column is predicted at the highest level.

    Fitted attributes
    -----------------
    estimators_, kernels_, noise_std_, signal_std_, mode_correlation_, log_marginal_likelihood_
        Per output: the sklearn regressor, its fitted kernel, the noise standard deviation of one
        run (output units), the prior standard deviation of the latent function, the latent
        correlation between levels of the categorical input (box centre) and the log marginal
        likelihood.
    level_mean_
        Per output: each fidelity level's mean, on which its runs are centred (None without
        ``fidelity``; ``y_mean_`` is then the highest level's).
    interval_calibration_, interval_scale_
        The calibration used (``"auto"`` resolved) and, per output, the factor applied to the
        latent standard deviation (1 with ``interval_calibration="none"``).
    prior_mean_, prior_q2_
        Per output: the prior mean used, and the leave-one-design-out Q² of each one fitted.
    fidelity_correlation_, fidelity_noise_std_
        Per output and fidelity level: the correlation, over the design box, of its predicted
        mean with the highest level's (1: the same trends up to scale and offset), and the noise
        standard deviation of one run (output units); None without ``fidelity``.
        ``noise_std_`` is the highest level's.
    bounds_, categories_, outputs_
        The resolved configuration.
    validation_ (also ``validation``), loo_
        Leave-one-design-out metrics per output and mode, and the held-out prediction per row.
    training_data_, versions_
        The runs the model was fitted on (relevant columns) and library versions at fit time.
    """

    def __init__(
        self,
        inputs: Mapping[str, tuple[float, float]] | Sequence[str] | None = None,
        categorical: Mapping[str, Sequence] | Sequence[str] | None = None,
        outputs: Sequence[str] | None = None,
        *,
        seed: int | None = 0,
        treatment: str = DEFAULT_TREATMENT,
        n_restarts: int = 5,
        length_scale_bounds: tuple[float, float] = (0.05, 50.0),
        noise_bounds: tuple[float, float] = (1e-8, 2.0),
        missing: str = "error",
        out_of_bounds: str = "warn",
        cv: str = "design",
        interval_calibration: str = INTERVAL_CALIBRATIONS[0],
        fidelity: Mapping[str, Sequence] | None = None,
        prior_mean: str = PRIOR_MEANS[0],
    ):
        self.inputs = inputs
        self.categorical = categorical
        self.outputs = outputs
        self.seed = seed
        self.treatment = treatment
        self.n_restarts = n_restarts
        self.length_scale_bounds = length_scale_bounds
        self.noise_bounds = noise_bounds
        self.missing = missing
        self.out_of_bounds = out_of_bounds
        self.cv = cv
        self.interval_calibration = interval_calibration
        self.fidelity = fidelity
        self.prior_mean = prior_mean

    # ------------------------------------------------------------------ parameters
    def _check_params(self) -> None:
        def choice(name: str, allowed: Sequence[str]) -> None:
            value = getattr(self, name)
            if value not in allowed:
                raise ValueError(f"{name} must be one of {list(allowed)}, got {value!r}")

        choice("treatment", TREATMENTS)
        choice("missing", ("error", "drop"))
        choice("out_of_bounds", ("warn", "error", "ignore"))
        choice("cv", ("design", "row"))
        choice("interval_calibration", INTERVAL_CALIBRATIONS)
        choice("prior_mean", PRIOR_MEANS)
        if not isinstance(self.n_restarts, (int, np.integer)) or self.n_restarts < 0:
            raise ValueError(f"n_restarts must be an integer >= 0, got {self.n_restarts!r}")
        if self.seed is not None and not isinstance(self.seed, (int, np.integer)):
            raise ValueError(f"seed must be an integer or None, got {self.seed!r}")
        for name in ("length_scale_bounds", "noise_bounds"):
            b = getattr(self, name)
            try:
                lo, hi = (float(v) for v in b)
            except (TypeError, ValueError):
                raise ValueError(f"{name} must be a pair (low, high), got {b!r}") from None
            if not (0 < lo < hi < np.inf):
                raise ValueError(f"{name} must satisfy 0 < low < high < inf, got {b!r}")
        self._parse_fidelity()

    def _parse_fidelity(self) -> tuple[str, list] | None:
        """``(column, levels cheapest first)`` of the ``fidelity`` parameter, or None."""
        f = self.fidelity
        if f is None:
            return None
        if not isinstance(f, Mapping) or len(f) != 1:
            raise ValueError("fidelity must be None or one {column: [levels, cheapest first]}, "
                             f"e.g. {{'preset': ['smoke', 'paper']}}, got {f!r}")
        (name, levels), = f.items()
        if isinstance(levels, str) or not isinstance(levels, Sequence) or len(levels) == 0 \
                or len(set(levels)) != len(levels):
            raise ValueError(f"fidelity[{name!r}] must be a non-empty list of distinct levels, "
                             f"cheapest first, got {levels!r}")
        return str(name), list(levels)

    @property
    def _n_fidelities(self) -> int:
        return len(self.fidelity_[1]) if getattr(self, "fidelity_", None) else 1

    def _resolve_config(self, df: pd.DataFrame) -> None:
        inputs = _data.parse_inputs(self.inputs)
        cats = _data.parse_categorical(self.categorical)
        outputs = _data.parse_outputs(self.outputs)
        fidelity = self._parse_fidelity()
        names = list(inputs) + list(cats) + outputs + ([fidelity[0]] if fidelity else [])
        dup = sorted({n for n in names if names.count(n) > 1})
        if dup:
            raise ValueError(f"column {dup[0]!r} is used more than once among inputs/categorical/outputs")
        _data.require_columns(df, list(inputs), "a continuous input")
        _data.require_columns(df, list(cats), "a categorical input")
        _data.require_columns(df, outputs, "an output")
        bounds: dict[str, tuple[float, float]] = {}
        for name, b in inputs.items():
            x = _data.numeric_column(df, name, "input")
            if b is None:
                if x.size == 0 or x.min() == x.max():
                    raise ValueError(f"input {name!r}: give bounds, the data do not span a range")
                b = (float(x.min()), float(x.max()))
            bounds[name] = b
        categories: dict[str, list] = {}
        for name, levels in cats.items():
            col = df[name]
            if col.isna().any():
                raise ValueError(
                    f"categorical input {name!r} has missing values in rows "
                    f"{_data.rows_text(df.index[col.isna().to_numpy()])}"
                )
            categories[name] = sorted(pd.unique(col).tolist(), key=str) if levels is None else levels
        if fidelity is not None:
            _data.require_columns(df, [fidelity[0]], "the fidelity")
            _data.category_codes(df, fidelity[0], fidelity[1], "fidelity")
        if self.prior_mean != "constant":
            missing = [n for n in SCREW_INPUTS if n not in bounds]
            if missing:
                raise ValueError(f"prior_mean={self.prior_mean!r} needs the continuous inputs "
                                 f"{list(SCREW_INPUTS)} (Dg/Dy and the helical angle in degrees); "
                                 f"{missing} are not inputs ({list(bounds)})")
            lo = {n: bounds[n][0] for n in SCREW_INPUTS}
            hi = {n: bounds[n][1] for n in SCREW_INPUTS}
            if not (0 < lo["barrel_ratio"] and hi["barrel_ratio"] < 1 and 0 < lo["helical_angle"] and hi["helical_angle"] < 90):
                raise ValueError("prior_mean: barrel_ratio must lie in (0, 1) and helical_angle in (0, 90) "
                                 f"degrees, got bounds {bounds['barrel_ratio']} and {bounds['helical_angle']}")
        self.bounds_ = bounds
        self.categories_ = categories
        self.outputs_ = outputs
        self.fidelity_ = fidelity

    # ------------------------------------------------------------------ fitting
    @property
    def _onehot(self) -> bool:
        return self.treatment == "onehot"

    def _encode(self, df: pd.DataFrame) -> np.ndarray:
        X = _data.encode(df, self.bounds_, self.categories_, self._onehot, self.fidelity_)
        if self.prior_mean == "constant":
            return X
        return np.column_stack([X, self._screw_feature(df)])

    def _screw_feature(self, df: pd.DataFrame) -> np.ndarray:
        """``log ψ`` of the screw conveyor, up to a constant, scaled to the design box (0 at the
        box's lowest fill, 1 at its highest), so the trend's slope is in data units per box."""
        def log_fill(r, a):
            return -np.log((1.0 - np.asarray(r, float) ** 2) * np.tan(np.radians(np.asarray(a, float))))

        (r0, r1), (a0, a1) = self.bounds_["barrel_ratio"], self.bounds_["helical_angle"]
        f = log_fill(_data.numeric_column(df, "barrel_ratio", "input"),
                     _data.numeric_column(df, "helical_angle", "input"))
        f_lo, f_hi = log_fill(r0, a1), log_fill(r1, a0)
        return (f - f_lo) / (f_hi - f_lo)

    def fit(self, runs, y=None) -> GPSurrogate:
        """Fit one GP per output to ``runs`` (a DataFrame, one row per DEM run); returns self.

        ``y`` is ignored (sklearn signature); the outputs are columns of ``runs``.
        """
        self._check_params()
        df = _data.as_frame(runs)
        self._resolve_config(df)
        _data.check_bounds(df, self.bounds_, self.out_of_bounds, "in the training runs")
        design_cols = list(self.bounds_) + list(self.categories_) + ([self.fidelity_[0]] if self.fidelity_ else [])
        X_all = self._encode(df)
        designs_all = _data.design_groups(df, design_cols)
        groups_all = designs_all if self.cv == "design" else np.arange(len(df))
        n_dims = len(design_cols)
        levels = [len(v) for v in self.categories_.values()]
        self.estimators_: dict[str, GaussianProcessRegressor] = {}
        self.kernels_, self.noise_std_, self.signal_std_ = {}, {}, {}
        self.y_mean_, self.y_scale_, self.log_marginal_likelihood_, self.level_mean_ = {}, {}, {}, {}
        self.mode_correlation_, self.train_index_, self.fit_warnings_ = {}, {}, {}
        self.interval_scale_, self.fidelity_correlation_, self.fidelity_noise_std_ = {}, {}, {}
        self.prior_mean_, self.prior_q2_ = {}, {}
        self.interval_calibration_ = _resolved_calibration(self.interval_calibration, bool(self.fidelity_))
        loo_parts = []
        for i, out in enumerate(self.outputs_):
            y_all = _data.numeric_column(df, out, "output", allow_nan=True)
            mask = np.isfinite(y_all)
            if not mask.all() and self.missing == "error":
                raise ValueError(
                    f"output {out!r} has missing (NaN) values in rows {_data.rows_text(df.index[~mask])}; "
                    "remove those rows or pass missing='drop' to drop them for this output"
                )
            n = int(mask.sum())
            if n < n_dims + 1:
                raise ValueError(
                    f"output {out!r}: only {n} usable rows; a GP over {n_dims} inputs "
                    f"{design_cols} needs at least {n_dims + 1} (inputs + 1)"
                )
            y = y_all[mask]
            if np.ptp(y) == 0:
                raise ValueError(
                    f"output {out!r} is constant ({y[0]:g}) over all {n} rows; nothing to model, "
                    "remove it from outputs"
                )
            X, groups, designs = X_all[mask], groups_all[mask], designs_all[mask]
            sub = df.loc[mask]
            n_designs = int(np.unique(designs).size)
            if n_designs < n_dims + 1:
                warnings.warn(
                    f"output {out!r}: only {n_designs} distinct designs for {n_dims} inputs; "
                    "the fit is poorly determined",
                    UserWarning,
                    stacklevel=2,
                )
            for name, lev in self.categories_.items():
                absent = [v for v in lev if not (sub[name] == v).any()]
                if absent:
                    warnings.warn(
                        f"output {out!r}: no runs with {name} in {absent}; predictions there rest on the prior",
                        UserWarning,
                        stacklevel=2,
                    )
            offset = self._level_offsets(out, X, y)
            if offset is None:
                mean, scale = float(y.mean()), float(y.std())
                row_mean = mean
            else:
                mean, row_mean = offset[-1], np.asarray(offset)[X[:, -1].astype(int)]
                scale = float((y - row_mean).std())
            yn = (y - row_mean) / scale
            start = self._fidelity_start(X, yn, levels, i) if self._n_fidelities > 1 else None
            priors = {"auto": ["constant", "screw_conveyor"]}.get(self.prior_mean, [self.prior_mean])
            fits = {}
            for prior in priors:
                kernel = build_kernel(
                    len(self.bounds_),
                    levels,
                    self.treatment,
                    length_scale_bounds=tuple(self.length_scale_bounds),
                    noise_bounds=tuple(self.noise_bounds),
                    fidelities=self._n_fidelities,
                    start=start,
                    trend_column=X.shape[1] - 1 if prior == "screw_conveyor" else None,
                )
                gpr = GaussianProcessRegressor(
                    kernel=kernel,
                    alpha=1e-10,
                    normalize_y=False,
                    n_restarts_optimizer=int(self.n_restarts),
                    random_state=None if self.seed is None else int(self.seed) + i,
                )
                with warnings.catch_warnings(record=True) as caught, _blas_limit(n):
                    warnings.simplefilter("always", ConvergenceWarning)
                    gpr.fit(X, yn)
                    m, v = leave_group_out(gpr.L_, yn, groups)
                fits[prior] = (gpr, m, v, caught, self._selection_q2(sub, y, m * scale + row_mean))
            chosen = max(fits, key=lambda pr: fits[pr][4]) if len(fits) > 1 else priors[0]
            gpr, m, v, caught, _ = fits[chosen]
            self.prior_mean_[out] = chosen
            self.prior_q2_[out] = {pr: float(f[4]) for pr, f in fits.items()}
            self.fit_warnings_[out] = [str(w.message) for w in caught if issubclass(w.category, ConvergenceWarning)]
            for w in caught:
                if not issubclass(w.category, ConvergenceWarning):
                    warnings.warn_explicit(w.message, w.category, w.filename, w.lineno)
            k = gpr.kernel_
            self.estimators_[out] = gpr
            self.kernels_[out] = k
            self.y_mean_[out], self.y_scale_[out], self.level_mean_[out] = mean, scale, offset
            centre = self._centre_point()
            self.noise_std_[out] = float(np.sqrt(k.k2.diag(centre)[0]) * scale)
            self.log_marginal_likelihood_[out] = float(gpr.log_marginal_likelihood_value_)
            self.train_index_[out] = df.index[mask]
            self.signal_std_[out] = float(np.sqrt(k.k1.diag(centre).mean()) * scale)
            self.mode_correlation_[out] = self._mode_correlation(k.k1)
            self.fidelity_correlation_[out], self.fidelity_noise_std_[out] = self._fidelity_terms(gpr, scale)
            if self.interval_calibration_ == "t":
                self.interval_scale_[out] = student_t_scale(n_designs, len(gpr.kernel_.theta))
            elif self.interval_calibration_ == "cv":
                self.interval_scale_[out] = self._cv_scale(sub, out, designs)
            else:
                self.interval_scale_[out] = 1.0
            # (m, v): closed-form leave-one-design-out mean and predictive variance
            noise_n = k.k2.diag(X)  # per row: each fidelity has its own noise
            part = sub[design_cols].copy()
            part.insert(0, "output", out)
            part["design"] = designs
            part["y"] = y
            part["loo_mean"] = m * scale + row_mean
            part["loo_pred_std"] = np.sqrt(v) * scale
            part["loo_std"] = np.sqrt(np.maximum(v - noise_n, 0.0)) * scale
            part["z"] = (part["y"] - part["loo_mean"]) / part["loo_pred_std"]
            loo_parts.append(part)
        self.loo_ = pd.concat(loo_parts)
        self.validation_ = validation_table(self.loo_, list(self.categories_)
                                            + ([self.fidelity_[0]] if self.fidelity_ else []))
        keep = design_cols + [c for c in self.outputs_]
        extra = [c for c in ("seed", "replicate") if c in df.columns and c not in keep]
        self.training_data_ = df[keep + extra].copy()
        self.n_features_in_ = n_dims
        self.feature_names_in_ = np.array(design_cols, dtype=object)
        self.versions_ = _io.library_versions()
        return self

    CV_FOLDS = 5

    def _cv_scale(self, sub: pd.DataFrame, out: str, designs: np.ndarray) -> float:
        """``interval_calibration="cv"``: refit on all but a fold of designs, predict its design
        means, and return the :func:`consistency_scale` of those residuals."""
        ids = np.unique(designs)
        np.random.default_rng(0 if self.seed is None else int(self.seed)).shuffle(ids)
        folds = np.array_split(ids, min(self.CV_FOLDS, ids.size))
        params = {**self.get_params(), "outputs": [out], "interval_calibration": "none",
                  "out_of_bounds": "ignore", "inputs": dict(self.bounds_),
                  "categorical": {k: list(v) for k, v in self.categories_.items()}}
        residual, latent, noise = [], [], []
        for fold in folds:
            test = np.isin(designs, fold)
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                try:
                    part = GPSurrogate(**params).fit(sub.loc[~test])
                except ValueError:  # too few rows or a constant output without this fold
                    continue
            held = sub.loc[test].assign(_design=designs[test])
            first = held.groupby("_design", sort=False).head(1)
            p = part.predict(first)
            g = held.groupby("_design", sort=False)[out]
            n = g.size().loc[first["_design"]].to_numpy()
            residual.append(g.mean().loc[first["_design"]].to_numpy() - p[f"{out}_mean"].to_numpy())
            latent.append(p[f"{out}_std"].to_numpy() ** 2)
            noise.append((p[f"{out}_pred_std"].to_numpy() ** 2 - latent[-1]) / n)  # each row's level
        if not residual:
            return 1.0
        return consistency_scale(np.concatenate(residual), np.concatenate(latent), np.concatenate(noise))

    def _centre_row(self) -> dict:
        """The design at the box centre, first level of each categorical (a dict of inputs)."""
        row = {n: (lo + hi) / 2 for n, (lo, hi) in self.bounds_.items()}
        row.update({n: lev[0] for n, lev in self.categories_.items()})
        return row

    def _centre_point(self) -> np.ndarray:
        """:meth:`_centre_row`, encoded."""
        return self._encode(pd.DataFrame([self._centre_row()]))

    def _mode_correlation(self, signal) -> float | None:
        """Mean latent correlation between different levels of the first categorical, at the centre."""
        if not self.categories_:
            return None
        name, levels = next(iter(self.categories_.items()))
        if len(levels) < 2:
            return None
        base = self._centre_row()
        rows = pd.DataFrame([{**base, name: lev} for lev in levels])
        K = signal(self._encode(rows))
        d = np.sqrt(np.diag(K))
        C = K / np.outer(d, d)
        off = C[~np.eye(len(levels), dtype=bool)]
        return float(off.mean())

    def _selection_q2(self, sub: pd.DataFrame, y: np.ndarray, loo: np.ndarray) -> float:
        """Leave-one-design-out Q² that chooses the prior mean: within each level of the first
        categorical (the mode gap would dominate a pooled Q²), averaged; at the highest
        fidelity when there are several."""
        keep = np.ones(len(y), dtype=bool)
        if self.fidelity_ and self._n_fidelities > 1:
            keep = (sub[self.fidelity_[0]] == self.fidelity_[1][-1]).to_numpy()
        if not self.categories_:
            return q2(y[keep], loo[keep])
        col = sub[next(iter(self.categories_))].to_numpy()
        values = [q2(y[keep & (col == lev)], loo[keep & (col == lev)]) for lev in pd.unique(col[keep])]
        values = [v for v in values if np.isfinite(v)]
        return float(np.mean(values)) if values else q2(y[keep], loo[keep])

    def _level_offsets(self, out: str, X: np.ndarray, y: np.ndarray) -> list[float] | None:
        """Per fidelity level, the mean of its runs (None with one fidelity).

        Each level's targets are centred on their own mean before the GP sees them, so an
        offset between fidelities is not mistaken for a lack of correlation (Kennedy &
        O'Hagan's model has a regression term per level; this is its constant, plugged in)."""
        if self._n_fidelities < 2:
            return None
        codes = X[:, -1].astype(int)
        name, levels = self.fidelity_
        absent = [lev for i, lev in enumerate(levels) if not (codes == i).any()]
        if absent:
            raise ValueError(f"output {out!r}: no runs at fidelity {name} = {absent}; every level "
                             "of the fidelity needs runs (or leave it out of fidelity)")
        return [float(y[codes == i].mean()) for i in range(len(levels))]

    def _fidelity_start(self, X: np.ndarray, yn: np.ndarray, levels: list[int], i: int) -> dict:
        """A first point for the multi-fidelity likelihood search, from the levels one by one.

        The lowest level is fitted alone; each higher level's weight on it is the regression of
        that level's (centred) runs on the low fit's mean there (with a constant and a linear
        trend beside it), its own variance what the weighted low level leaves. Joint fits from a default start often stop at a worse optimum that calls the
        few expensive runs noise (measured on Forrester's function: 5 of 8 seeds)."""
        codes = X[:, -1].astype(int)
        low = codes == 0
        first = build_kernel(len(self.bounds_), levels, self.treatment,
                             length_scale_bounds=tuple(self.length_scale_bounds),
                             noise_bounds=tuple(self.noise_bounds))
        gpr = GaussianProcessRegressor(kernel=first, alpha=1e-10, normalize_y=False,
                                       n_restarts_optimizer=int(self.n_restarts),
                                       random_state=None if self.seed is None else int(self.seed) + i)
        with warnings.catch_warnings(), _blas_limit(int(low.sum())):
            warnings.simplefilter("ignore")
            gpr.fit(X[low, :-1], yn[low])
            mu = gpr.predict(X[:, :-1])
        scales, variances = [], []
        n_cont = len(self.bounds_)
        for t in range(1, self._n_fidelities):
            at = codes == t
            a, b = mu[at], yn[at]
            # the weight from a regression that also carries a constant and a linear trend in
            # the inputs (a trend between levels must not bias it); the level's own variance is
            # what the weighted low level leaves, trend included
            H = np.column_stack([a, np.ones(at.sum()), X[at, :n_cont]])
            coef = np.linalg.lstsq(H, b, rcond=None)[0] if at.sum() > H.shape[1] else [a @ b / max(a @ a, 1e-12)]
            rho = float(coef[0])
            scales.append(rho if rho > 0 else 1e-2)
            variances.append(float(max(np.var(b - scales[-1] * a), 1e-3)))
        noise = float(gpr.kernel_.k2.noise_level)
        return {"signal": gpr.kernel_.k1, "scales": scales, "variances": variances,
                "noise": [noise] * self._n_fidelities}

    def _fidelity_terms(self, gpr: GaussianProcessRegressor, scale: float) -> tuple[dict | None, dict | None]:
        """Per fidelity level: how its predicted trends follow the highest level's, and its noise.

        The correlation is Pearson's, over 256 Sobol points of the design box (each level of the
        first categorical in turn, then averaged), between the predicted mean at that level and at
        the highest: 1 when the cheap level's trends are the expensive level's up to scale and
        offset. (The kernel's own correlation at a point counts a learned offset or slope between
        levels as unexplained, so it reads low where the cheap runs determine the shape.)"""
        if not self.fidelity_:
            return None, None
        name, levels = self.fidelity_
        u = qmc.Sobol(len(self.bounds_), scramble=False).random(256)
        base = pd.DataFrame({n: lo + u[:, j] * (hi - lo) for j, (n, (lo, hi)) in enumerate(self.bounds_.items())})
        for n, lev in self.categories_.items():
            base[n] = lev[0]
        modes = [None]
        if self.categories_:
            first, modes = next(iter(self.categories_.items()))
        corr = np.zeros(len(levels))
        for mode in modes:
            frame = base if mode is None else base.assign(**{first: mode})
            means = [gpr.kernel_.k1(self._encode(frame.assign(**{name: lev})), gpr.X_train_) @ gpr.alpha_
                     for lev in levels]
            corr += [np.corrcoef(m, means[-1])[0, 1] if np.std(m) > 0 else 0.0 for m in means]
        corr /= len(modes)
        X = self._encode(pd.DataFrame([{**self._centre_row(), name: lev} for lev in levels]))  # noise: per level only
        noise = np.sqrt(gpr.kernel_.k2.diag(X)) * scale
        return ({lev: float(c) for lev, c in zip(levels, corr)},
                {lev: float(v) for lev, v in zip(levels, noise)})

    # ------------------------------------------------------------------ prediction
    @property
    def validation(self) -> pd.DataFrame:
        """Leave-one-design-out metrics per output and mode (see :mod:`surrogate.validation`)."""
        check_is_fitted(self, "validation_")
        return self.validation_

    def _latent(self, out: str, X: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        gpr = self.estimators_[out]
        k = gpr.kernel_
        with _blas_limit(len(gpr.X_train_)):
            Ks = k.k1(X, gpr.X_train_)
            mean = Ks @ gpr.alpha_
            V = solve_triangular(gpr.L_, Ks.T, lower=True, check_finite=False)
            var = np.maximum(k.k1.diag(X) - np.einsum("ij,ij->j", V, V), 0.0)
        scale = self.y_scale_[out]
        var = var * self.interval_scale_[out] ** 2
        pred_var = var + k.k2.diag(X)
        offset = self.level_mean_[out]
        centre = self.y_mean_[out] if offset is None else np.asarray(offset)[X[:, -1].astype(int)]
        return mean * scale + centre, np.sqrt(var) * scale, np.sqrt(pred_var) * scale

    def _prepare(self, data, out_of_bounds: str | None) -> tuple[pd.DataFrame, np.ndarray]:
        check_is_fitted(self, "estimators_")
        df = _data.as_frame(data)
        for name in self.bounds_:
            if name not in df.columns:
                raise ValueError(f"prediction frame has no column {name!r} (a continuous input); columns are {list(df.columns)}")
        for name, levels in self.categories_.items():
            if name not in df.columns:
                raise ValueError(
                    f"prediction frame has no column {name!r} (a categorical input, one of {list(levels)})"
                )
        policy = self.out_of_bounds if out_of_bounds is None else out_of_bounds
        if policy not in ("warn", "error", "ignore"):
            raise ValueError(f"out_of_bounds must be one of ['warn', 'error', 'ignore'], got {policy!r}")
        _data.check_bounds(df, self.bounds_, policy, "when predicting")
        return df, self._encode(df)

    def predict(self, data, out_of_bounds: str | None = None) -> pd.DataFrame:
        """Predict every output at the rows of ``data`` (DataFrame or mapping of columns).

        Returns a DataFrame on the same index with, per output, ``<output>_mean`` (latent mean),
        ``<output>_std`` (standard deviation of the latent mean, i.e. of the average over many
        seeds) and ``<output>_pred_std`` (standard deviation of one new noisy run), output units.
        ``out_of_bounds`` overrides the estimator's policy for this call.
        """
        df, X = self._prepare(data, out_of_bounds)
        cols = {}
        for out in self.outputs_:
            m, s, p = self._latent(out, X)
            cols[f"{out}_mean"], cols[f"{out}_std"], cols[f"{out}_pred_std"] = m, s, p
        return pd.DataFrame(cols, index=df.index)

    def predict_cov(self, data, output: str, out_of_bounds: str | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Latent mean and covariance of ``output`` at the rows of ``data`` (output units; the
        covariance scaled as ``<output>_std`` is, by the interval calibration), e.g. to ask
        whether one design is predicted better than another beyond the model's uncertainty."""
        if output not in getattr(self, "outputs_", []):
            raise ValueError(f"output {output!r} is not modelled; outputs are {getattr(self, 'outputs_', [])}")
        df, X = self._prepare(data, out_of_bounds)
        gpr = self.estimators_[output]
        k = gpr.kernel_
        with _blas_limit(len(gpr.X_train_)):
            Ks = k.k1(X, gpr.X_train_)
            V = solve_triangular(gpr.L_, Ks.T, lower=True, check_finite=False)
            cov = k.k1(X) - V.T @ V
        mean = self._latent(output, X)[0]
        scale = self.y_scale_[output] * self.interval_scale_[output]
        return mean, cov * scale ** 2

    def score(self, data, y=None, output: str | None = None) -> float:
        """Q² of the latent mean against the output columns of ``data``.

        One output's Q² if ``output`` is given, else the mean over outputs (rows with NaN in an
        output are skipped for it).
        """
        df, X = self._prepare(data, None)
        outs = self.outputs_ if output is None else [output]
        values = []
        for out in outs:
            if out not in self.outputs_:
                raise ValueError(f"output {out!r} is not modelled; outputs are {self.outputs_}")
            _data.require_columns(df, [out], "an output to score")
            yt = _data.numeric_column(df, out, "output", allow_nan=True)
            ok = np.isfinite(yt)
            values.append(q2(yt[ok], self._latent(out, X[ok])[0]))
        return float(np.mean(values))

    # ------------------------------------------------------------------ reporting
    def summary(self) -> pd.DataFrame:
        """One row per output: data, noise, signal, mode correlation, length scales, LOO metrics.

        Length scales (``ls[<input>]``) are of the shared/main Matern, in input units.
        """
        check_is_fitted(self, "estimators_")
        rows = []
        ranges = np.array([hi - lo for lo, hi in self.bounds_.values()])
        for out in self.outputs_:
            v = self.validation_.loc[(out, "all")]
            row = {
                "output": out,
                "n_runs": int(v["n_runs"]),
                "n_designs": int(v["n_designs"]),
                "noise_std": self.noise_std_[out],
                "signal_std": self.signal_std_[out],
            }
            if self.categories_:
                row["mode_correlation"] = self.mode_correlation_[out]
            if self.fidelity_:
                row.update({f"fidelity_correlation[{lev}]": c
                            for lev, c in self.fidelity_correlation_[out].items()})
            comps = matern_components(self.kernels_[out])
            if comps:
                ls = comps[0][1][: len(ranges)] * ranges
                row.update({f"ls[{n}]": float(val) for n, val in zip(self.bounds_, ls)})
            row.update({"q2_loo": v["q2"], "rmse_loo": v["rmse"], "coverage_95": v["coverage_95"]})
            row["interval_scale"] = self.interval_scale_[out]
            row["log_marginal_likelihood"] = self.log_marginal_likelihood_[out]
            rows.append(row)
        return pd.DataFrame(rows).set_index("output")

    def describe(self) -> str:
        """One line: the inputs with their bounds, the categories, the treatment and the fidelity."""
        inputs = ", ".join(f"{n} ∈ [{lo:g}, {hi:g}]" for n, (lo, hi) in self.bounds_.items())
        cats = ", ".join(f"{n} ∈ {list(v)}" for n, v in self.categories_.items()) or "none"
        fid = f"; fidelity {self.fidelity_[0]} ∈ {self.fidelity_[1]}" if self.fidelity_ else ""
        return f"inputs: {inputs}; categorical: {cats}; treatment: {self.treatment}{fid}"

    def _repr_html_(self) -> str:
        try:
            check_is_fitted(self, "estimators_")
        except Exception:
            return f"<pre>{html.escape(repr(self))} (not fitted)</pre>"
        return (
            f"<b>GPSurrogate</b> <small>{html.escape(self.describe())}</small>"
            f"{self.summary().to_html(float_format='{:.4g}'.format)}"
            f"<b>Validation</b> <small>(leave-one-{self.cv}-out, closed form)</small>"
            f"{self.validation_.to_html(float_format='{:.4g}'.format)}"
        )

    def _repr_mimebundle_(self, **kwargs) -> dict[str, str]:
        return {"text/plain": repr(self), "text/html": self._repr_html_()}

    # ------------------------------------------------------------------ plots and files
    def plot_slice(self, input: str, fixed: Mapping | None = None, **kwargs):
        """Figure of each output against ``input``, every mode, 95 % bands and nearby data."""
        from .plots import plot_slice

        return plot_slice(self, input, fixed=fixed, **kwargs)

    def plot_parity(self, **kwargs):
        """Figure of leave-one-design-out predictions against observations with 95 % bars."""
        from .plots import plot_parity

        return plot_parity(self, **kwargs)

    def save(self, path) -> None:
        """Save to ``path``: a directory (``model.npz`` + readable extras) or a ``.npz`` file (no pickle)."""
        _io.save(self, path)

    @classmethod
    def load(cls, path) -> GPSurrogate:
        """Load a model saved by :meth:`save`; runs no code from the file (old pickles are refused).

        Warns if the scikit-learn version differs from the one the model was fitted with."""
        doc, arrays, target = _io.read(path)
        try:
            model = _rebuild(cls, doc, arrays, str(target))
        except _io.SurrogateFileError:
            raise
        except (KeyError, TypeError, ValueError, AttributeError, IndexError) as exc:
            raise _io.SurrogateFileError(f"{target} is not a valid drumopt surrogate file "
                                         f"({type(exc).__name__}: {exc})") from None
        saved = model.versions_ if isinstance(model.versions_, dict) else {}
        now = _io.library_versions()
        if saved.get("scikit-learn") != now["scikit-learn"]:
            warnings.warn(
                f"{target} was fitted with scikit-learn {saved.get('scikit-learn')}, this is "
                f"{now['scikit-learn']}; predictions may differ — refit if in doubt",
                UserWarning,
                stacklevel=2,
            )
        return model


def _rebuild(cls: type[GPSurrogate], doc: dict, arrays: dict[str, np.ndarray], where: str) -> GPSurrogate:
    """The estimator from a saved document (:func:`surrogate.io.read`): each GP refitted with
    ``optimizer=None`` on its saved kernel and data, so predictions are bit-identical."""
    from sklearn.gaussian_process.kernels import Kernel

    dec, bad = _io.decode, _io.SurrogateFileError
    params = dec(doc.get("params"), where)
    if not isinstance(params, dict):
        raise bad(f"{where}: params must be a table")
    fitted = dict(doc.get("fitted") or {})
    if doc.get("format_version") == 2:
        # saved before interval calibration (0.4.x): load it as it predicted, uncalibrated
        params.setdefault("interval_calibration", "none")
        fitted.setdefault("interval_scale_", _io.encode({out: 1.0 for out in doc.get("outputs") or []}))
    # saved before fidelities and prior means (format 3, drumopt 0.5.0): one fidelity, a constant mean
    outs = doc.get("outputs") or []
    for name in ("fidelity_correlation_", "fidelity_noise_std_", "level_mean_", "prior_q2_"):
        fitted.setdefault(name, _io.encode({out: None for out in outs}))
    fitted.setdefault("prior_mean_", _io.encode({out: "constant" for out in outs}))
    try:
        model = cls(**params)
        model._check_params()
    except (TypeError, ValueError) as exc:
        raise bad(f"{where}: invalid parameters ({exc})") from None
    model.bounds_ = dec(doc.get("bounds"), where)
    model.categories_ = dec(doc.get("categories"), where)
    model.outputs_ = list(doc.get("outputs") or [])
    model.interval_calibration_ = _resolved_calibration(model.interval_calibration, bool(model.fidelity))
    if not isinstance(model.bounds_, dict) or not isinstance(model.categories_, dict) or not model.outputs_:
        raise bad(f"{where}: bounds, categories and outputs are required")
    for name in _io.FITTED_SCALARS:
        value = dec(fitted.get(name), where)
        if not isinstance(value, dict) or set(value) != set(model.outputs_):
            raise bad(f"{where}: fitted {name} must have one entry per output")
        setattr(model, name, value)
    gps = doc.get("gps") or {}
    model.estimators_, model.kernels_, model.train_index_ = {}, {}, {}
    model.fidelity_ = model._parse_fidelity()
    width = design_width(len(model.bounds_), [len(v) for v in model.categories_.values()],
                         model.treatment, model._n_fidelities) + (model.prior_mean != "constant")
    for out in model.outputs_:
        g = gps.get(out)
        if not isinstance(g, dict) or not isinstance(g.get("index"), int):
            raise bad(f"{where}: no GP for output {out!r}")
        i = g["index"]
        X = _io.array_entry(arrays, f"gp{i}.X", where)
        y = _io.array_entry(arrays, f"gp{i}.y", where)
        if X.dtype != np.float64 or y.dtype != np.float64 or X.ndim != 2 or y.shape != (len(X),) \
                or X.shape[1] != width or len(X) < 1:
            raise bad(f"{where}: GP of {out!r}: training arrays of shape {X.shape}, "
                      f"{y.shape} (expected (n, {width}) and (n,))")
        kernel = dec(g.get("kernel"), where)
        if not isinstance(kernel, Kernel) or not hasattr(kernel, "k1") or not hasattr(kernel, "k2"):
            raise bad(f"{where}: GP of {out!r}: the kernel must be signal + noise")
        alpha = dec(g.get("alpha"), where)
        if not isinstance(alpha, float):
            raise bad(f"{where}: GP of {out!r}: alpha must be a number")
        gpr = GaussianProcessRegressor(kernel=kernel, alpha=alpha, normalize_y=False,
                                       optimizer=None,
                                       n_restarts_optimizer=int(g.get("n_restarts_optimizer", 0)),
                                       random_state=dec(g.get("random_state"), where))
        try:
            with warnings.catch_warnings(), _blas_limit(len(X)):
                warnings.simplefilter("ignore")
                gpr.fit(X, y)
        except (ValueError, np.linalg.LinAlgError, TypeError) as exc:
            raise bad(f"{where}: GP of {out!r} cannot be rebuilt ({exc})") from None
        # as fitted: the prior kernel and optimiser of the original (get_params() equal)
        prior = dec(g.get("prior_kernel"), where) if g.get("prior_kernel") is not None else kernel
        if not isinstance(prior, Kernel):
            raise bad(f"{where}: GP of {out!r}: prior_kernel is not a kernel")
        gpr.kernel, gpr.optimizer = prior, "fmin_l_bfgs_b"
        gpr.log_marginal_likelihood_value_ = float(g.get("log_marginal_likelihood"))
        model.estimators_[out] = gpr
        model.kernels_[out] = gpr.kernel_
        model.train_index_[out] = dec(g.get("train_index"), where)
    frames = doc.get("frames") or {}
    for name in ("training_data_", "loo_", "validation_"):
        setattr(model, name, _io.frame_from_arrays(frames.get(name), name, arrays, where))
    model.n_features_in_ = len(model.bounds_) + len(model.categories_)
    model.feature_names_in_ = np.array(list(doc.get("feature_names") or []), dtype=object)
    model.versions_ = dec(doc.get("versions"), where) or {}
    return model
