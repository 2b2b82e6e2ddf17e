"""Kernels of the surrogate: column projection, an exchangeable categorical kernel, builders.

The GP design matrix has the continuous inputs scaled to the unit box first, then the
categorical inputs, either as integer codes (one column each, used by
:class:`CategoricalKernel`) or one-hot (one column per level, for the ``onehot``
treatment). All kernels here are sklearn :class:`~sklearn.gaussian_process.kernels.Kernel`
subclasses with analytic hyper-parameter gradients, so they work with
:class:`~sklearn.gaussian_process.GaussianProcessRegressor`'s optimiser unchanged.

Treatments of a categorical input ``c`` (x = scaled continuous inputs):

``onehot``
    ``s² Matern([x, onehot(c)]) + noise``: the one-hot columns get their own learned length
    scales; the two modes are one function seen at a learned "distance" apart.
``exchangeable``
    ``s² Matern(x) · E(c, c') + noise`` with ``E = 1`` for equal levels and ``ρ`` otherwise
    (a coregionalisation matrix with equal variances): modes share the length scales, the
    correlation ``ρ`` between them is learned.
``additive``
    ``s₀² Matern₀(x) + Σ_c s_c² Matern_c(x) · δ(c, c') + noise``: a shared function plus an
    independent function per level, each with its own variance and length scales (a mode
    shift is the limit of long mode-specific length scales).

Fidelities (``fidelities = L > 1``; a column of integer codes 0 … L−1, cheapest first): the
signal is a sum of one component per level, ``Σ_s k_s(x, c) · w_s(t) w_s(t')``, each ``k_s`` a
signal of the treatment above and ``w_s(t) = 0`` below level ``s``, ``1`` at ``s`` and a learned
scale above (:class:`FidelityScale`). With two levels that is Kennedy & O'Hagan's (2000)
auto-regressive model, ``f_high = ρ f_low + δ``; with more it is a triangular linear model of
coregionalisation that contains their chain. The noise is learned per level.
"""
from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np
from sklearn.gaussian_process.kernels import (
    ConstantKernel,
    DotProduct,
    Hyperparameter,
    Kernel,
    Matern,
    Product,
    Sum,
    WhiteKernel,
)

TREATMENTS = ("onehot", "exchangeable", "additive")
"""Implemented treatments of categorical inputs (see the module docstring)."""


class Projected(Kernel):
    """Apply ``kernel`` to the columns ``dims`` of X only (an "active dimensions" wrapper).

    ``name`` labels the component in summaries (e.g. ``"shared"``).
    """

    def __init__(self, kernel: Kernel, dims: Sequence[int], name: str = ""):
        self.kernel = kernel
        self.dims = dims
        self.name = name

    def get_params(self, deep: bool = True) -> dict:
        params = {"kernel": self.kernel, "dims": self.dims, "name": self.name}
        if deep:
            params.update(("kernel__" + k, v) for k, v in self.kernel.get_params().items())
        return params

    @property
    def hyperparameters(self) -> list[Hyperparameter]:
        return [
            Hyperparameter("kernel__" + h.name, h.value_type, h.bounds, h.n_elements, h.fixed)
            for h in self.kernel.hyperparameters
        ]

    @property
    def theta(self) -> np.ndarray:
        return self.kernel.theta

    @theta.setter
    def theta(self, theta: np.ndarray) -> None:
        self.kernel.theta = theta

    @property
    def bounds(self) -> np.ndarray:
        return self.kernel.bounds

    def _take(self, X):
        return None if X is None else np.asarray(X, dtype=float)[:, list(self.dims)]

    def __call__(self, X, Y=None, eval_gradient: bool = False):
        return self.kernel(self._take(X), self._take(Y), eval_gradient=eval_gradient)

    def diag(self, X) -> np.ndarray:
        return self.kernel.diag(self._take(X))

    def is_stationary(self) -> bool:
        return self.kernel.is_stationary()

    @property
    def requires_vector_input(self) -> bool:
        return True

    def __eq__(self, other) -> bool:
        return (
            type(self) is type(other)
            and self.kernel == other.kernel
            and tuple(self.dims) == tuple(other.dims)
            and self.name == other.name
        )

    def __repr__(self) -> str:
        label = f"{self.name}: " if self.name else ""
        return f"{label}{self.kernel!r} on dims {list(self.dims)}"


class CategoricalKernel(Kernel):
    """Exchangeable kernel on an integer-coded column: ``1`` if the levels are equal, else ``ρ``.

    ``correlation`` (ρ, dimensionless, 0 ≤ ρ < 1) is optimised in log space within
    ``correlation_bounds``; ``correlation_bounds="fixed"`` with ``correlation=0`` gives the
    Kronecker delta used by the ``additive`` treatment. PSD for any number of levels.
    """

    def __init__(
        self,
        column: int,
        correlation: float = 0.5,
        correlation_bounds: tuple[float, float] | str = (1e-3, 0.999),
    ):
        self.column = column
        self.correlation = correlation
        self.correlation_bounds = correlation_bounds

    @property
    def hyperparameter_correlation(self) -> Hyperparameter:
        return Hyperparameter("correlation", "numeric", self.correlation_bounds)

    def _codes(self, X) -> np.ndarray:
        return np.asarray(X, dtype=float)[:, self.column]

    def __call__(self, X, Y=None, eval_gradient: bool = False):
        a = self._codes(X)
        if Y is not None and eval_gradient:
            raise ValueError("Gradient can only be evaluated when Y is None.")
        b = a if Y is None else self._codes(Y)
        same = a[:, None] == b[None, :]
        K = np.where(same, 1.0, float(self.correlation))
        if not eval_gradient:
            return K
        if self.hyperparameter_correlation.fixed:
            return K, np.empty((a.size, a.size, 0))
        # d K / d log(rho) = rho off the level-diagonal
        return K, np.where(same, 0.0, float(self.correlation))[:, :, None]

    def diag(self, X) -> np.ndarray:
        return np.ones(np.asarray(X).shape[0])

    def is_stationary(self) -> bool:
        return True

    @property
    def requires_vector_input(self) -> bool:
        return True

    def __repr__(self) -> str:
        if self.hyperparameter_correlation.fixed and self.correlation == 0:
            return f"Delta(col={self.column})"
        return f"Exchangeable(col={self.column}, rho={self.correlation:.3g})"


class _RankOne(Kernel):
    """``w(a) w(b)`` for a per-row weight ``w`` read from the integer-coded column ``column``
    (subclasses give :meth:`_weights` and, with hyper-parameters, :meth:`_weight_gradient`)."""

    def _weights(self, X) -> np.ndarray:
        raise NotImplementedError

    def _weight_gradient(self, X) -> np.ndarray:
        """d w / d theta per row, shape (n, n_theta)."""
        return np.empty((np.asarray(X).shape[0], 0))

    def __call__(self, X, Y=None, eval_gradient: bool = False):
        a = self._weights(X)
        if Y is not None and eval_gradient:
            raise ValueError("Gradient can only be evaluated when Y is None.")
        b = a if Y is None else self._weights(Y)
        K = np.outer(a, b)
        if not eval_gradient:
            return K
        dw = self._weight_gradient(X)
        # d K_ik = dw_i a_k + a_i dw_k
        return K, dw[:, None, :] * a[None, :, None] + a[:, None, None] * dw[None, :, :]

    def diag(self, X) -> np.ndarray:
        return self._weights(X) ** 2

    def is_stationary(self) -> bool:
        return False

    @property
    def requires_vector_input(self) -> bool:
        return True


class LevelIndicator(_RankOne):
    """``1`` where both rows have level ``level`` in the integer-coded column ``column``, else 0.

    No hyper-parameters; multiplied into a :class:`WhiteKernel` it gives one level its own
    noise."""

    def __init__(self, column: int, level: int):
        self.column = column
        self.level = level

    def _weights(self, X) -> np.ndarray:
        return (np.asarray(X, dtype=float)[:, self.column] == self.level).astype(float)

    def __repr__(self) -> str:
        return f"Level(col={self.column}, ={self.level})"


class FidelityScale(_RankOne):
    """Rank-one kernel ``w(t) w(t')`` on the integer-coded fidelity column ``column``.

    ``w(t)`` is 0 for ``t < start``, 1 at ``t = start`` and ``scales[t − start − 1]`` above
    (dimensionless, learned in log space within ``scale_bounds``): the weight with which the
    component that enters at level ``start`` appears at each higher level."""

    def __init__(self, column: int, start: int, scales: Sequence[float] | np.ndarray,
                 scale_bounds: tuple[float, float] | str = (1e-2, 1e2)):
        self.column = column
        self.start = start
        self.scales = scales
        self.scale_bounds = scale_bounds

    @property
    def hyperparameter_scales(self) -> Hyperparameter:
        return Hyperparameter("scales", "numeric", self.scale_bounds, len(np.atleast_1d(self.scales)))

    def _levels(self, X) -> np.ndarray:
        return np.asarray(X, dtype=float)[:, self.column].astype(int)

    def _weights(self, X) -> np.ndarray:
        t = self._levels(X)
        s = np.atleast_1d(np.asarray(self.scales, dtype=float))
        table = np.concatenate([np.zeros(self.start), [1.0], s])
        w = table[np.clip(t, 0, table.size - 1)]
        w[t >= table.size] = 0.0
        return w

    def _weight_gradient(self, X) -> np.ndarray:
        if self.hyperparameter_scales.fixed:
            return np.empty((np.asarray(X).shape[0], 0))
        s = np.atleast_1d(np.asarray(self.scales, dtype=float))
        t = self._levels(X)
        # d w / d log s_j = s_j on the rows of level start + 1 + j
        return (t[:, None] == self.start + 1 + np.arange(s.size)[None, :]) * s[None, :]

    def __repr__(self) -> str:
        s = ", ".join(f"{v:.3g}" for v in np.atleast_1d(self.scales))
        return f"FidelityScale(col={self.column}, from {self.start}, scales=[{s}])"


def _matern(n: int, length_scale_bounds: tuple[float, float]) -> Matern:
    lo, hi = length_scale_bounds
    start = float(np.clip(0.5, lo, hi))
    return Matern(length_scale=np.full(n, start), length_scale_bounds=(lo, hi), nu=2.5)


def _amplitude(bounds: tuple[float, float], value: float = 1.0) -> ConstantKernel:
    return ConstantKernel(float(np.clip(value, *bounds)), constant_value_bounds=bounds)


def _signal(n_continuous: int, levels: Sequence[int], treatment: str,
            length_scale_bounds: tuple[float, float], variance_bounds: tuple[float, float],
            amplitude: float = 1.0) -> Kernel:
    """The signal kernel (no noise) of one treatment, its variance ``amplitude`` at the start
    (normalised units); see the module docstring."""
    cont = list(range(n_continuous))
    if not levels:
        return _amplitude(variance_bounds, amplitude) * Projected(
            _matern(n_continuous, length_scale_bounds), cont, "matern")
    if treatment == "onehot":
        width = n_continuous + int(sum(levels))
        return _amplitude(variance_bounds, amplitude) * Projected(
            _matern(width, length_scale_bounds), list(range(width)), "matern")
    if treatment == "exchangeable":
        signal: Kernel = Projected(_matern(n_continuous, length_scale_bounds), cont, "matern")
        for j in range(len(levels)):
            signal = Product(signal, CategoricalKernel(n_continuous + j))
        return _amplitude(variance_bounds, amplitude) * signal
    # additive: shared + one independent function per level of each categorical
    signal = _amplitude(variance_bounds, amplitude) * Projected(
        _matern(n_continuous, length_scale_bounds), cont, "shared")
    for j in range(len(levels)):
        specific = Projected(_matern(n_continuous, length_scale_bounds), cont, f"specific{j}")
        delta = CategoricalKernel(n_continuous + j, 0.0, "fixed")
        signal = Sum(signal, _amplitude(variance_bounds, 0.3 * amplitude) * Product(specific, delta))
    return signal


def build_kernel(
    n_continuous: int,
    levels: Sequence[int],
    treatment: str,
    *,
    length_scale_bounds: tuple[float, float] = (0.05, 50.0),
    variance_bounds: tuple[float, float] = (1e-5, 1e2),
    noise_bounds: tuple[float, float] = (1e-8, 2.0),
    fidelities: int = 1,
    start: Mapping | None = None,
    trend_column: int | None = None,
) -> Sum:
    """Return ``signal + noise`` for the design matrix layout of :func:`design_width`.

    ``levels`` holds the number of levels of each categorical input, ``fidelities`` the
    number of fidelity levels (the last column of the design matrix when > 1). Length scales
    are in unit-box units; variances and noise in units of the normalised target (variance
    1). The result is always a ``Sum`` whose ``k1`` is the signal and ``k2`` the noise.

    ``trend_column`` adds a linear trend in that column to the signal (a prior mean with a
    learned slope, marginalised: ``s² x x′``), its slope correlated across the levels of each
    categorical by a learned ρ (shared with no categorical, or with ``onehot``).

    ``start`` (several fidelities only) sets the first point of the hyper-parameter search:
    ``signal`` (a fitted signal kernel of the lowest level, used as its component), ``scales``
    (the weight of that component at each higher level), ``variances`` (each higher level's
    own component) and ``noise`` (per level), all in normalised units.
    """
    if treatment not in TREATMENTS:
        raise ValueError(f"treatment must be one of {list(TREATMENTS)}, got {treatment!r}")
    noise_start = float(np.clip(0.1, *noise_bounds))
    if trend_column is not None:
        base = build_kernel(n_continuous, levels, treatment, length_scale_bounds=length_scale_bounds,
                            variance_bounds=variance_bounds, noise_bounds=noise_bounds,
                            fidelities=fidelities, start=start)
        trend: Kernel = Projected(DotProduct(sigma_0=0.0, sigma_0_bounds="fixed"), [trend_column], "trend")
        if treatment != "onehot":
            for j in range(len(levels)):
                trend = Product(trend, CategoricalKernel(n_continuous + j))
        return Sum(Sum(base.k1, _amplitude(variance_bounds, 0.3) * trend), base.k2)
    if fidelities <= 1:
        return Sum(_signal(n_continuous, levels, treatment, length_scale_bounds, variance_bounds),
                   WhiteKernel(noise_start, noise_level_bounds=noise_bounds))
    col = design_width(n_continuous, levels, treatment)
    start = dict(start or {})
    scales = np.clip(np.asarray(start.get("scales", np.ones(fidelities - 1)), float), 1e-2, 1e2)
    variances = start.get("variances", [0.3] * (fidelities - 1))
    noises = np.clip(np.asarray(start.get("noise", [noise_start] * fidelities), float), *noise_bounds)
    signal = noise = None
    for s in range(fidelities):
        if s == fidelities - 1:
            weights: Kernel = LevelIndicator(col, s)
        else:
            weights = FidelityScale(col, s, scales if s == 0 else np.ones(fidelities - s - 1))
        if s == 0 and start.get("signal") is not None:
            own_signal = start["signal"].clone_with_theta(start["signal"].theta)
        else:
            amp = 1.0 if s == 0 else float(variances[s - 1])
            own_signal = _signal(n_continuous, levels, treatment, length_scale_bounds, variance_bounds, amp)
        part = Product(own_signal, weights)
        own = Product(WhiteKernel(float(noises[s]), noise_level_bounds=noise_bounds), LevelIndicator(col, s))
        signal = part if signal is None else Sum(signal, part)
        noise = own if noise is None else Sum(noise, own)
    return Sum(signal, noise)


def design_width(n_continuous: int, levels: Sequence[int], treatment: str, fidelities: int = 1) -> int:
    """Number of columns of the GP design matrix (the fidelity code last, when > 1 level)."""
    width = n_continuous + (int(sum(levels)) if treatment == "onehot" else len(levels))
    return width + (1 if fidelities > 1 else 0)


def walk(kernel: Kernel):
    """Yield every sub-kernel of ``kernel`` (depth first, including itself)."""
    yield kernel
    for attr in ("k1", "k2", "kernel"):
        sub = getattr(kernel, attr, None)
        if isinstance(sub, Kernel):
            yield from walk(sub)


def matern_components(kernel: Kernel) -> list[tuple[str, np.ndarray]]:
    """``(name, length scales)`` of each projected Matern in ``kernel`` (unit-box units)."""
    out = []
    for k in walk(kernel):
        if isinstance(k, Projected) and isinstance(k.kernel, Matern):
            out.append((k.name, np.atleast_1d(np.asarray(k.kernel.length_scale, dtype=float))))
    return out
