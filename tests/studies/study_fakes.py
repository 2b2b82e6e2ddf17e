"""A stand-in with GPSurrogate's API (used where the real surrogate is not the subject)."""
from __future__ import annotations

import pickle
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
from sklearn.gaussian_process import GaussianProcessRegressor
from sklearn.gaussian_process.kernels import ConstantKernel, Matern, WhiteKernel


class FakeSurrogate:
    """One scikit-learn GP per (group, output) on inputs scaled to [0, 1]."""

    def __init__(self, inputs: dict[str, tuple[float, float]],
                 categorical: dict[str, list[str]] | None = None,
                 outputs: list[str] | None = None, seed: int = 0, **options: Any) -> None:
        self.inputs = dict(inputs)
        self.categorical = dict(categorical or {})
        self.outputs = list(outputs or ["loading_rate", "axial_velocity"])
        self.seed = seed
        self.models: dict[tuple, tuple[GaussianProcessRegressor, float, float]] = {}
        self.data: pd.DataFrame | None = None

    def _x(self, df: pd.DataFrame) -> np.ndarray:
        lo = np.array([b[0] for b in self.inputs.values()])
        hi = np.array([b[1] for b in self.inputs.values()])
        return (df[list(self.inputs)].to_numpy(float) - lo) / (hi - lo)

    def _groups(self, df: pd.DataFrame):
        keys = list(self.categorical)
        if not keys:
            yield (), df
            return
        for g, sub in df.groupby(keys, sort=False):
            yield (g if isinstance(g, tuple) else (g,)), sub

    def fit(self, df: pd.DataFrame) -> "FakeSurrogate":
        self.data = df.copy()
        for g, sub in self._groups(df):
            for out in self.outputs:
                y = sub[out].to_numpy(float)
                mu, sd = float(y.mean()), float(y.std() or 1.0)
                k = ConstantKernel(1.0) * Matern([0.3] * len(self.inputs), nu=2.5,
                                                 length_scale_bounds=(0.05, 10)) \
                    + WhiteKernel(0.01, (1e-6, 1.0))
                gp = GaussianProcessRegressor(k, normalize_y=False, random_state=self.seed,
                                              n_restarts_optimizer=2)
                gp.fit(self._x(sub), (y - mu) / sd)
                self.models[(g, out)] = (gp, mu, sd)
        return self

    def predict(self, df: pd.DataFrame) -> pd.DataFrame:
        res = pd.DataFrame(index=df.index)
        for out in self.outputs:
            for c in ("mean", "std", "pred_std"):
                res[f"{out}_{c}"] = np.nan
        for g, sub in self._groups(df):
            X = self._x(sub)
            for out in self.outputs:
                gp, mu, sd = self.models[(g, out)]
                m, s = gp.predict(X, return_std=True)
                noise = float(gp.kernel_.k2.noise_level)
                lat = np.sqrt(np.maximum(s ** 2 - noise, 1e-12))
                res.loc[sub.index, f"{out}_mean"] = mu + sd * m
                res.loc[sub.index, f"{out}_std"] = sd * lat
                res.loc[sub.index, f"{out}_pred_std"] = sd * s
        return res

    @property
    def validation(self) -> pd.DataFrame:
        return pd.DataFrame({"output": self.outputs, "q2": [np.nan] * len(self.outputs)})

    def save(self, path: str | Path) -> None:
        Path(path).write_bytes(pickle.dumps(self))

    @classmethod
    def load(cls, path: str | Path) -> "FakeSurrogate":
        return pickle.loads(Path(path).read_bytes())
