"""drumopt.surrogate — Gaussian-process surrogate of a table of DEM runs.

Knows nothing of the DEM: the input is a pandas DataFrame, one row per run (replicates with
different seeds are rows with equal design values)::

    from surrogate import GPSurrogate
    model = GPSurrogate(inputs={"barrel_ratio": (0.3, 0.95), "helical_angle": (8, 30)},
                        categorical={"loading_mode": ["ejection", "pushing"]},
                        outputs=["loading_rate", "axial_velocity"], seed=0).fit(runs_df)
    model.predict(df)        # <output>_mean, <output>_std (latent mean), <output>_pred_std (one run)
    model.validation         # leave-one-design-out Q², RMSE, z mean/spread, 95 % coverage
    model.plot_slice("barrel_ratio", fixed={"helical_angle": 15}); model.plot_parity()
    model.save("dir"); GPSurrogate.load("dir")

Per output, one sklearn ``GaussianProcessRegressor``: inputs scaled to the unit box by their
bounds, targets standardised, anisotropic Matern ν = 2.5 (length scales 0.05–50 of each
input's range), a learned white-noise term (the replicate scatter), restarts of the
marginal-likelihood search seeded by ``seed``. Validation is the exact closed-form
leave-one-design-out of the fitted GP (hyper-parameters fixed; see :mod:`surrogate.validation`).

Modules: :mod:`~surrogate.gp` (the estimator), :mod:`~surrogate.kernels` (projection and
exchangeable kernels, the treatments), :mod:`~surrogate.data` (checks and encoding),
:mod:`~surrogate.validation`, :mod:`~surrogate.plots`, :mod:`~surrogate.io` (save/load),
:mod:`~surrogate.cli` (``drumopt surrogate fit|query|show``), :mod:`~surrogate.synthetic`
(test functions with known truth, as ``sklearn.datasets``; the comparisons that use them are
``benchmarks/surrogate_compare.py`` and ``benchmarks/interval_coverage.py``).

The categorical ``loading_mode`` is one of three treatments (:mod:`surrogate.kernels`);
the default, ``exchangeable``, and the measured comparison behind it are in
``docs/surrogate.md`` ("The loading mode in the kernel").
"""
from .gp import DEFAULT_TREATMENT, GPSurrogate
load = GPSurrogate.load

__all__ = ["GPSurrogate", "load", "DEFAULT_TREATMENT"]
