"""`GPSurrogate`: one Gaussian-process regressor per output over a table of DEM runs."""
from __future__ import annotations

import contextlib
import html
import warnings
from collections.abc import Mapping, Sequence

import numpy as np
import pandas as pd
from scipy.linalg import solve_triangular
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


INTERVAL_CALIBRATIONS = ("t", "cv", "none")
"""Interval calibrations of :class:`GPSurrogate` (the first is the default)."""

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
    interval_calibration : {"t", "cv", "none"}
        The fitted hyper-parameters are point estimates; with the few designs of a DEM study
        the plain GP interval is over-confident (measured in ``docs/surrogate.md``). ``"t"``
        (default): the latent standard deviation is multiplied by t(ν)/z at 95 %, ν = designs
        − fitted hyper-parameters (:func:`surrogate.validation.student_t_scale`). ``"cv"``:
        by the factor (>= 1) that makes the held-out design means of a 5-fold refit
        consistent (:func:`surrogate.validation.consistency_scale`; 6 fits instead of 1, more
        conservative with few designs). ``"none"``: the plain GP interval.

    Fitted attributes
    -----------------
    estimators_, kernels_, noise_std_, signal_std_, mode_correlation_, log_marginal_likelihood_
        Per output: the sklearn regressor, its fitted kernel, the noise standard deviation of one
        run (output units), the prior standard deviation of the latent function, the latent
        correlation between levels of the categorical input (box centre) and the log marginal
        likelihood.
    interval_scale_
        Per output: the factor applied to the latent standard deviation (1 with
        ``interval_calibration="none"``).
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

    def _resolve_config(self, df: pd.DataFrame) -> None:
        inputs = _data.parse_inputs(self.inputs)
        cats = _data.parse_categorical(self.categorical)
        outputs = _data.parse_outputs(self.outputs)
        names = list(inputs) + list(cats) + outputs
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
        self.bounds_ = bounds
        self.categories_ = categories
        self.outputs_ = outputs

    # ------------------------------------------------------------------ fitting
    @property
    def _onehot(self) -> bool:
        return self.treatment == "onehot"

    def _encode(self, df: pd.DataFrame) -> np.ndarray:
        return _data.encode(df, self.bounds_, self.categories_, self._onehot)

    def fit(self, runs, y=None) -> GPSurrogate:
        """Fit one GP per output to ``runs`` (a DataFrame, one row per DEM run); returns self.

        ``y`` is ignored (sklearn signature); the outputs are columns of ``runs``.
        """
        self._check_params()
        df = _data.as_frame(runs)
        self._resolve_config(df)
        _data.check_bounds(df, self.bounds_, self.out_of_bounds, "in the training runs")
        design_cols = list(self.bounds_) + list(self.categories_)
        X_all = self._encode(df)
        designs_all = _data.design_groups(df, design_cols)
        groups_all = designs_all if self.cv == "design" else np.arange(len(df))
        n_dims = len(design_cols)
        levels = [len(v) for v in self.categories_.values()]
        self.estimators_: dict[str, GaussianProcessRegressor] = {}
        self.kernels_, self.noise_std_, self.signal_std_ = {}, {}, {}
        self.y_mean_, self.y_scale_, self.log_marginal_likelihood_ = {}, {}, {}
        self.mode_correlation_, self.train_index_, self.fit_warnings_ = {}, {}, {}
        self.interval_scale_ = {}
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
            mean, scale = float(y.mean()), float(y.std())
            yn = (y - mean) / scale
            kernel = build_kernel(
                len(self.bounds_),
                levels,
                self.treatment,
                length_scale_bounds=tuple(self.length_scale_bounds),
                noise_bounds=tuple(self.noise_bounds),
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
            self.fit_warnings_[out] = [str(w.message) for w in caught if issubclass(w.category, ConvergenceWarning)]
            for w in caught:
                if not issubclass(w.category, ConvergenceWarning):
                    warnings.warn_explicit(w.message, w.category, w.filename, w.lineno)
            k = gpr.kernel_
            self.estimators_[out] = gpr
            self.kernels_[out] = k
            self.y_mean_[out], self.y_scale_[out] = mean, scale
            self.noise_std_[out] = float(np.sqrt(k.k2.noise_level) * scale)
            self.log_marginal_likelihood_[out] = float(gpr.log_marginal_likelihood_value_)
            self.train_index_[out] = df.index[mask]
            self.signal_std_[out] = float(np.sqrt(k.k1.diag(self._centre_point()).mean()) * scale)
            self.mode_correlation_[out] = self._mode_correlation(k.k1)
            if self.interval_calibration == "t":
                self.interval_scale_[out] = student_t_scale(n_designs, len(gpr.kernel_.theta))
            elif self.interval_calibration == "cv":
                self.interval_scale_[out] = self._cv_scale(sub, out, designs)
            else:
                self.interval_scale_[out] = 1.0
            # (m, v): closed-form leave-one-design-out mean and predictive variance
            noise_n = float(k.k2.noise_level)
            part = sub[design_cols].copy()
            part.insert(0, "output", out)
            part["design"] = designs
            part["y"] = y
            part["loo_mean"] = m * scale + mean
            part["loo_pred_std"] = np.sqrt(v) * scale
            part["loo_std"] = np.sqrt(np.maximum(v - noise_n, 0.0)) * scale
            part["z"] = (part["y"] - part["loo_mean"]) / part["loo_pred_std"]
            loo_parts.append(part)
        self.loo_ = pd.concat(loo_parts)
        self.validation_ = validation_table(self.loo_, list(self.categories_))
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
            noise.append(np.full(n.size, part.noise_std_[out] ** 2) / n)
        if not residual:
            return 1.0
        return consistency_scale(np.concatenate(residual), np.concatenate(latent), np.concatenate(noise))

    def _centre_point(self) -> np.ndarray:
        """Design row at the box centre (first level of each categorical)."""
        row = {n: (lo + hi) / 2 for n, (lo, hi) in self.bounds_.items()}
        row.update({n: lev[0] for n, lev in self.categories_.items()})
        return self._encode(pd.DataFrame([row]))

    def _mode_correlation(self, signal) -> float | None:
        """Mean latent correlation between different levels of the first categorical, at the centre."""
        if not self.categories_:
            return None
        name, levels = next(iter(self.categories_.items()))
        if len(levels) < 2:
            return None
        base = {n: (lo + hi) / 2 for n, (lo, hi) in self.bounds_.items()}
        base.update({n: lev[0] for n, lev in self.categories_.items()})
        rows = pd.DataFrame([{**base, name: lev} for lev in levels])
        K = signal(self._encode(rows))
        d = np.sqrt(np.diag(K))
        C = K / np.outer(d, d)
        off = C[~np.eye(len(levels), dtype=bool)]
        return float(off.mean())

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
        pred_var = var + k.k2.noise_level
        return mean * scale + self.y_mean_[out], np.sqrt(var) * scale, np.sqrt(pred_var) * scale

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
            comps = matern_components(self.kernels_[out])
            if comps:
                ls = comps[0][1][: len(ranges)] * ranges
                row.update({f"ls[{n}]": float(val) for n, val in zip(self.bounds_, ls)})
            row.update({"q2_loo": v["q2"], "rmse_loo": v["rmse"], "coverage_95": v["coverage_95"]})
            row["interval_scale"] = self.interval_scale_[out]
            row["log_marginal_likelihood"] = self.log_marginal_likelihood_[out]
            rows.append(row)
        return pd.DataFrame(rows).set_index("output")

    def _describe(self) -> str:
        inputs = ", ".join(f"{n} ∈ [{lo:g}, {hi:g}]" for n, (lo, hi) in self.bounds_.items())
        cats = ", ".join(f"{n} ∈ {list(v)}" for n, v in self.categories_.items()) or "none"
        return f"inputs: {inputs}; categorical: {cats}; treatment: {self.treatment}"

    def _repr_html_(self) -> str:
        try:
            check_is_fitted(self, "estimators_")
        except Exception:
            return f"<pre>{html.escape(repr(self))} (not fitted)</pre>"
        return (
            f"<b>GPSurrogate</b> <small>{html.escape(self._describe())}</small>"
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
    try:
        model = cls(**params)
        model._check_params()
    except (TypeError, ValueError) as exc:
        raise bad(f"{where}: invalid parameters ({exc})") from None
    model.bounds_ = dec(doc.get("bounds"), where)
    model.categories_ = dec(doc.get("categories"), where)
    model.outputs_ = list(doc.get("outputs") or [])
    if not isinstance(model.bounds_, dict) or not isinstance(model.categories_, dict) or not model.outputs_:
        raise bad(f"{where}: bounds, categories and outputs are required")
    for name in _io.FITTED_SCALARS:
        value = dec(fitted.get(name), where)
        if not isinstance(value, dict) or set(value) != set(model.outputs_):
            raise bad(f"{where}: fitted {name} must have one entry per output")
        setattr(model, name, value)
    gps = doc.get("gps") or {}
    model.estimators_, model.kernels_, model.train_index_ = {}, {}, {}
    width = design_width(len(model.bounds_), [len(v) for v in model.categories_.values()],
                         model.treatment)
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
