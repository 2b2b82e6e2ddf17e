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
(test functions), :mod:`~surrogate.compare` (the comparison below).

Choice of the categorical treatment
-----------------------------------
Three treatments of ``loading_mode`` are implemented (:mod:`surrogate.kernels`):
``onehot`` (one-hot columns with their own length scales inside the Matern),
``exchangeable`` (Matern(x) × [1 if same mode else ρ], ρ learned) and ``additive``
(shared Matern + an independent Matern per mode). ``python -m surrogate.compare
--seeds 10 [--designs 14]`` compares them on synthetic 2-input data, 10 datasets per cell,
2 replicates per design, noise std 0.1 (function range ≈ ±1.5). Grouped 5-fold CV with
hyper-parameter refits; NLPD = mean negative log predictive density of held-out runs (lower
is better); cov = coverage of the latent 95 % band of the full-data fit over held-out
noiseless truth::

                      8 designs/mode (32 runs)            14 designs/mode (56 runs)
    scenario    treatment     CV Q²   NLPD   cov           CV Q²   NLPD   cov
    shift       onehot        0.941  -0.235  0.97          0.969  -0.539  0.94
    (shared)    exchangeable  0.948  -0.294  0.97          0.971  -0.554  0.94
                additive      0.949  -0.330  0.95          0.975  -0.581  0.94
    shift +     onehot        0.941  -0.099  0.95          0.966  -0.374  0.96
    wiggle      exchangeable  0.941  -0.118  0.94          0.966  -0.363  0.95
                additive      0.928  +0.138  0.95          0.968  -0.341  0.94
    independent onehot        0.133   1.235  0.90          0.689   0.083  0.98
    (nothing    exchangeable  0.130   1.236  0.90          0.687   0.397  0.98
    shared)     additive      0.145   1.433  0.82          0.706   0.327  0.94

Default: **exchangeable**. With shared structure (what two rotation directions of one drum
are expected to have) at the budget of a study (~30 runs) it is second only to ``additive``
on a pure shift and best on shift + wiggle, and it never fails: ``additive`` (2d + 3
hyper-parameters) is worse than both others on NLPD when the modes differ in shape
(+0.14 vs −0.12) and over-confident with no shared structure at 32 runs (truth coverage
0.82). ``onehot`` is within noise of ``exchangeable`` almost everywhere (its 0.08 vs 0.40
NLPD with independent modes at 56 runs is one of the 10 datasets, 1.4 vs 4.5; the other
nine agree within 0.03) but ties the modes' correlation to the Matern distance, whereas
the exchangeable ρ is directly the learned correlation between modes (``mode_correlation_``)
and costs the fewest hyper-parameters (d + 3). Choose ``treatment="additive"`` for larger
designs with strongly shared structure.
"""
from .gp import DEFAULT_TREATMENT, GPSurrogate
from .io import load

__all__ = ["GPSurrogate", "load", "DEFAULT_TREATMENT"]
