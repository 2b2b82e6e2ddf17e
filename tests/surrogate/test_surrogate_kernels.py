"""Kernels (gradients, PSD, cloning) and the closed-form leave-one-group-out formula."""
from __future__ import annotations

import numpy as np
import pytest
from sklearn.base import clone
from sklearn.gaussian_process import GaussianProcessRegressor
from sklearn.gaussian_process.kernels import _approx_fprime

from surrogate.kernels import TREATMENTS, build_kernel, design_width
from surrogate.validation import leave_group_out, q2


def _design(treatment: str, n: int = 14, seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    codes = rng.integers(0, 3, n)
    cat = np.eye(3)[codes] if treatment == "onehot" else codes[:, None]
    return np.column_stack([rng.random((n, 2)), cat])


@pytest.mark.parametrize("treatment", TREATMENTS)
def test_gradient_psd_and_clone(treatment):
    k = build_kernel(2, [3], treatment)
    X = _design(treatment)
    assert X.shape[1] == design_width(2, [3], treatment)
    k = k.clone_with_theta(k.theta + np.random.default_rng(1).normal(0, 0.3, k.theta.size))
    K, G = k(X, eval_gradient=True)
    numeric = _approx_fprime(k.theta, lambda th: k.clone_with_theta(th)(X), 1e-7)
    np.testing.assert_allclose(G, numeric, atol=1e-5)
    assert np.linalg.eigvalsh(K).min() > 0
    np.testing.assert_allclose(np.diag(K), k.diag(X))
    assert clone(k) == k
    assert k.bounds.shape == (k.theta.size, 2)


def test_exchangeable_correlation_between_levels():
    k = build_kernel(1, [2], "exchangeable").k1
    k = k.clone_with_theta(np.log([2.0, 0.3, 0.4]))  # variance, length scale, rho
    X = np.array([[0.5, 0.0], [0.5, 1.0]])
    K = k(X)
    assert K[0, 1] / K[0, 0] == pytest.approx(0.4)


def test_closed_form_leave_group_out_equals_refit():
    rng = np.random.default_rng(4)
    X = np.repeat(rng.random((9, 2)), 2, axis=0)  # 9 designs x 2 replicates
    y = np.sin(3 * X[:, 0]) + X[:, 1] + rng.normal(0, 0.1, len(X))
    groups = np.repeat(np.arange(9), 2)
    kernel = build_kernel(2, [], "exchangeable")
    fitted = GaussianProcessRegressor(kernel, alpha=1e-10, random_state=0).fit(X, y).kernel_
    full = GaussianProcessRegressor(fitted, alpha=1e-10, optimizer=None).fit(X, y)
    mean, var = leave_group_out(full.L_, y, groups)
    for g in range(9):
        held = groups == g
        gp = GaussianProcessRegressor(fitted, alpha=1e-10, optimizer=None).fit(X[~held], y[~held])
        m, s = gp.predict(X[held], return_std=True)  # sklearn's std includes the white noise
        np.testing.assert_allclose(mean[held], m, rtol=1e-7, atol=1e-9)
        np.testing.assert_allclose(var[held], s**2, rtol=1e-6)


def test_q2_definition():
    y = np.array([1.0, 2.0, 3.0, 4.0])
    assert q2(y, y) == 1.0
    assert q2(y, np.full(4, 2.5)) == 0.0
    assert np.isnan(q2(np.ones(3), np.ones(3)))
