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
"""
from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from sklearn.gaussian_process.kernels import (
    ConstantKernel,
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


def _matern(n: int, length_scale_bounds: tuple[float, float]) -> Matern:
    lo, hi = length_scale_bounds
    start = float(np.clip(0.5, lo, hi))
    return Matern(length_scale=np.full(n, start), length_scale_bounds=(lo, hi), nu=2.5)


def _amplitude(bounds: tuple[float, float], value: float = 1.0) -> ConstantKernel:
    return ConstantKernel(float(np.clip(value, *bounds)), constant_value_bounds=bounds)


def build_kernel(
    n_continuous: int,
    levels: Sequence[int],
    treatment: str,
    *,
    length_scale_bounds: tuple[float, float] = (0.05, 50.0),
    variance_bounds: tuple[float, float] = (1e-5, 1e2),
    noise_bounds: tuple[float, float] = (1e-8, 2.0),
) -> Sum:
    """Return ``signal + WhiteKernel`` for the design matrix layout of :func:`design_width`.

    ``levels`` holds the number of levels of each categorical input. Length scales are in
    unit-box units; variances and noise in units of the normalised target (variance 1).
    The result is always a ``Sum`` whose ``k1`` is the signal and ``k2`` the noise.
    """
    if treatment not in TREATMENTS:
        raise ValueError(f"treatment must be one of {list(TREATMENTS)}, got {treatment!r}")
    cont = list(range(n_continuous))
    noise = WhiteKernel(float(np.clip(0.1, *noise_bounds)), noise_level_bounds=noise_bounds)
    if not levels:
        signal = _amplitude(variance_bounds) * Projected(
            _matern(n_continuous, length_scale_bounds), cont, "matern"
        )
        return Sum(signal, noise)
    if treatment == "onehot":
        width = n_continuous + int(sum(levels))
        signal = _amplitude(variance_bounds) * Projected(
            _matern(width, length_scale_bounds), list(range(width)), "matern"
        )
        return Sum(signal, noise)
    if treatment == "exchangeable":
        signal: Kernel = Projected(_matern(n_continuous, length_scale_bounds), cont, "matern")
        for j in range(len(levels)):
            signal = Product(signal, CategoricalKernel(n_continuous + j))
        return Sum(_amplitude(variance_bounds) * signal, noise)
    # additive: shared + one independent function per level of each categorical
    signal = _amplitude(variance_bounds) * Projected(
        _matern(n_continuous, length_scale_bounds), cont, "shared"
    )
    for j in range(len(levels)):
        specific = Projected(_matern(n_continuous, length_scale_bounds), cont, f"specific{j}")
        delta = CategoricalKernel(n_continuous + j, 0.0, "fixed")
        signal = Sum(signal, _amplitude(variance_bounds, 0.3) * Product(specific, delta))
    return Sum(signal, noise)


def design_width(n_continuous: int, levels: Sequence[int], treatment: str) -> int:
    """Number of columns of the GP design matrix."""
    if treatment == "onehot":
        return n_continuous + int(sum(levels))
    return n_continuous + len(levels)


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
