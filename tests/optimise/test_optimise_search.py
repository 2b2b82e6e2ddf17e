"""optimise.search on a closed-form 'surrogate' whose optimum is known exactly."""
from __future__ import annotations

import numpy as np
import optuna
import pandas as pd
import pytest

from optimise.search import Bound, constraint_values, pareto_front, recommend, utility
from optimise.storage import open_storage
from studies.evaluators import BumpEvaluator

BOUNDS = {"barrel_ratio": (0.3, 0.95), "helical_angle": (8.0, 30.0)}


class ExactModel:
    """predict() = the analytic truth, with a constant latent std (and noise) per output."""

    def __init__(self, std: float = 1.0, noise: float = 1.0) -> None:
        self.std, self.noise = std, noise
        self.calls = 0

    def predict(self, df: pd.DataFrame) -> pd.DataFrame:
        self.calls += 1
        rows = [BumpEvaluator.truth(r.barrel_ratio, r.helical_angle, r.loading_mode)
                for r in df.itertuples()]
        out = pd.DataFrame(index=df.index)
        for o in ("loading_rate", "axial_velocity"):
            scale = 1.0 if o == "loading_rate" else 0.01
            out[f"{o}_mean"] = [r[o] for r in rows]
            out[f"{o}_std"] = self.std * scale
            out[f"{o}_pred_std"] = np.hypot(self.std, self.noise) * scale
        return out


@pytest.mark.parametrize("mode", ["ejection", "pushing"])
def test_recommend_finds_known_optimum(mode: str) -> None:
    opt = BumpEvaluator.optimum(mode)
    (c,) = recommend(ExactModel(), BOUNDS, {"loading_mode": mode}, n_trials=60, seed=3)
    assert c.design["barrel_ratio"] == pytest.approx(opt["barrel_ratio"], abs=2e-3)
    assert c.design["helical_angle"] == pytest.approx(opt["helical_angle"], abs=0.1)
    assert c.predicted["loading_rate_mean"] == pytest.approx(opt["loading_rate"], abs=1e-3)
    assert c.group == {"loading_mode": mode} and c.feasible


def test_recommend_is_deterministic_and_top_k_distinct() -> None:
    a = recommend(ExactModel(), BOUNDS, {"loading_mode": "ejection"}, n_trials=40, seed=1, top_k=3)
    b = recommend(ExactModel(), BOUNDS, {"loading_mode": "ejection"}, n_trials=40, seed=1, top_k=3)
    assert [x.design for x in a] == [x.design for x in b]
    assert len(a) == 3
    assert a[0].utility >= a[1].utility >= a[2].utility
    for i in range(3):
        for j in range(i):
            d = max(abs(a[i].design[k] - a[j].design[k]) / (hi - lo) for k, (lo, hi) in BOUNDS.items())
            assert d >= 0.05


def test_minimize_direction() -> None:
    (c,) = recommend(ExactModel(), BOUNDS, {"loading_mode": "ejection"}, n_trials=40, seed=0,
                     direction="minimize")
    # the bump's lowest loading rate is at a corner, far from the optimum
    opt = BumpEvaluator.optimum("ejection")
    assert c.predicted["loading_rate_mean"] < opt["loading_rate"] - 30


def test_acquisitions() -> None:
    pred = pd.DataFrame({"y_mean": [1.0, 2.0, 3.0], "y_std": [2.0, 0.0, 0.1]})
    assert list(utility(pred, "y", acquisition="mean")) == [1.0, 2.0, 3.0]
    assert list(utility(pred, "y", acquisition="ucb", kappa=2)) == pytest.approx([5.0, 2.0, 3.2])
    ei = utility(pred, "y", acquisition="ei", incumbent=2.5)
    assert ei[1] == 0.0                     # no uncertainty, below the incumbent
    assert ei[2] == pytest.approx(0.5, abs=1e-3)  # 0.5 above it, small std
    assert ei[0] > 0.1                      # big std, below it: still worth a look
    assert list(utility(pred, "y", direction="minimize")) == [-1.0, -2.0, -3.0]


def test_ucb_prefers_uncertain_region() -> None:
    class Uncertain(ExactModel):
        def predict(self, df):  # noqa: ANN001
            out = super().predict(df)
            out["loading_rate_std"] = 40.0 * (df["helical_angle"].to_numpy() > 27)
            return out

    m = Uncertain()
    (mean,) = recommend(m, BOUNDS, {"loading_mode": "ejection"}, n_trials=40, seed=0)
    (ucb,) = recommend(m, BOUNDS, {"loading_mode": "ejection"}, n_trials=40, seed=0,
                       acquisition="ucb", kappa=2.0)
    assert mean.design["helical_angle"] == pytest.approx(18.0, abs=0.2)
    assert ucb.design["helical_angle"] > 27


def test_constraint_respected() -> None:
    cons = [Bound("axial_velocity", min=0.45)]
    (c,) = recommend(ExactModel(), BOUNDS, {"loading_mode": "ejection"}, n_trials=80, seed=2,
                     constraints=cons)
    assert c.feasible
    assert c.predicted["axial_velocity_mean"] >= 0.45 - 1e-6
    # the constraint binds: the unconstrained optimum has a lower axial velocity
    free = BumpEvaluator.truth(0.55, 18.0, "ejection")["axial_velocity"]
    assert free < 0.45
    assert c.predicted["axial_velocity_mean"] == pytest.approx(0.45, abs=0.01)
    v = constraint_values(pd.DataFrame({"a_mean": [0.0, 5.0]}), [Bound("a", min=1.0, max=4.0)])
    assert v.tolist() == [[1.0, -4.0], [-4.0, 1.0]]


def test_pareto_front_is_non_dominated() -> None:
    f = pareto_front(ExactModel(), BOUNDS, {"loading_mode": "ejection"}, n_trials=200,
                     population=20, seed=0)
    assert len(f) >= 5
    lr, av = f["loading_rate_mean"].to_numpy(), f["axial_velocity_mean"].to_numpy()
    for i in range(len(f)):
        dominated = (lr >= lr[i]) & (av >= av[i]) & ((lr > lr[i]) | (av > av[i]))
        assert not dominated.any()
    # sorted by loading rate (best first) and trading off: axial velocity rises as it falls
    assert np.all(np.diff(lr) <= 0)
    assert av[-1] > av[0]
    # the loading-rate end of the front is close to the single-objective optimum
    assert lr[0] > BumpEvaluator.optimum("ejection")["loading_rate"] - 3


def test_journal_storage_keeps_studies(tmp_path) -> None:  # noqa: ANN001
    path = tmp_path / "opt.journal"
    st = open_storage(f"journal:{path}")
    recommend(ExactModel(), BOUNDS, {"loading_mode": "pushing"}, n_trials=30, seed=0,
              storage=st.storage, study_name="iter01-pushing")
    st.flush()
    # a fresh reader sees the study, all its trials, complete
    from optuna.storages import JournalStorage
    from optuna.storages.journal import JournalFileBackend

    study = optuna.load_study(study_name="iter01-pushing",
                              storage=JournalStorage(JournalFileBackend(str(path))))
    assert len(study.trials) == 31  # 30 + 1 polished
    assert study.best_value == pytest.approx(BumpEvaluator.optimum("pushing")["loading_rate"], abs=1e-3)
    assert study.user_attrs["group"] == {"loading_mode": "pushing"}
    # searching again under the same name replaces the study (resume repeats it exactly)
    st2 = open_storage(f"journal:{path}")
    recommend(ExactModel(), BOUNDS, {"loading_mode": "pushing"}, n_trials=30, seed=0,
              storage=st2.storage, study_name="iter01-pushing")
    st2.flush()
    names = optuna.get_all_study_names(JournalStorage(JournalFileBackend(str(path))))
    assert names == ["iter01-pushing"]


def test_database_url_storage(tmp_path) -> None:  # noqa: ANN001
    url = f"sqlite:///{tmp_path / 'opt.db'}"
    for _ in range(2):  # the second pass replaces the study
        st = open_storage(url)
        recommend(ExactModel(), BOUNDS, {"loading_mode": "ejection"}, n_trials=20, seed=0,
                  storage=st.storage, study_name="iter01-ejection")
        st.flush()
    assert optuna.get_all_study_names(url) == ["iter01-ejection"]
    study = optuna.load_study(study_name="iter01-ejection", storage=url)
    assert len(study.trials) == 21 and study.user_attrs["acquisition"] == "mean"
