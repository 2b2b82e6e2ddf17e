"""Studies with several fidelities (issue #20 item 3, first part): `[[fidelities]]` in the TOML,
a nested design of experiments that spends most runs cheap, one surrogate over every level,
confirmations at the level the study answers for, budgets in runs and stated core-seconds.
On the analytic evaluator, whose cheap level ("low") has its optimum elsewhere."""
from __future__ import annotations

import copy
import hashlib
import json
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

import studies
from studies.cli import main as drumopt
from studies.config import StudyConfigError, canonical_json, load_config, parse_config
from studies.evaluators import BumpEvaluator
from studies.runner import run_study

pytest.importorskip("surrogate", reason="the GP surrogate package is needed end to end")

STUDY = Path(studies.__file__).parent / "ci_fidelity.toml"


def _noiseless(preset: str, br: float, ha: float, mode: str) -> float:
    f = BumpEvaluator.cheap_truth if preset == "low" else BumpEvaluator.truth
    return f(br, ha, mode)["loading_rate"]


@pytest.fixture(scope="module")
def study(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("fid") / "ci_fidelity"
    assert drumopt(["study", "run", str(STUDY), "--out", str(out), "--quiet"]) == 0
    return out


def test_the_shipped_two_fidelity_study_finds_the_expensive_optimum(study: Path) -> None:
    recs = pd.read_csv(study / "recommendations.csv").set_index("group")
    grid_b, grid_h = np.meshgrid(np.linspace(0.33, 0.95, 63), np.linspace(8.0, 30.0, 45))
    for mode in ("ejection", "pushing"):
        r, opt = recs.loc[mode], BumpEvaluator.optimum(mode)
        assert r["status"] == "converged" and bool(r["agreement"])
        # the same stated tolerance as the one-fidelity ci.toml study
        assert abs(r["barrel_ratio"] - opt["barrel_ratio"]) < 0.05, r
        assert abs(r["helical_angle"] - opt["helical_angle"]) < 3.0, r
        # ... where the cheap level alone would have pointed elsewhere
        low = np.vectorize(lambda b, h: _noiseless("low", b, h, mode))(grid_b, grid_h)
        i = np.unravel_index(np.argmax(low), low.shape)
        regret_low = opt["loading_rate"] - _noiseless("high", grid_b[i], grid_h[i], mode)
        regret = opt["loading_rate"] - _noiseless("high", r["barrel_ratio"], r["helical_angle"], mode)
        assert regret < regret_low, (mode, regret, regret_low)


def test_most_runs_are_cheap_nested_and_every_confirmation_is_expensive(study: Path) -> None:
    runs = pd.read_csv(study / "runs.csv")
    doe, conf = runs[runs["stage"] == "doe"], runs[runs["stage"] == "confirm"]
    assert doe["preset"].value_counts().to_dict() == {"low": 24, "high": 12}
    assert len(conf) >= 4 and (conf["preset"] == "high").all()
    for mode, part in doe.groupby("loading_mode"):
        low = {(round(b, 12), round(h, 12)) for b, h in part.loc[part.preset == "low", ["barrel_ratio", "helical_angle"]].to_numpy()}
        high = {(round(b, 12), round(h, 12)) for b, h in part.loc[part.preset == "high", ["barrel_ratio", "helical_angle"]].to_numpy()}
        assert len(high) == 6 and high <= low, mode  # nested designs
    assert runs["seed"].is_unique


def test_the_report_and_manifest_state_the_levels_their_cost_and_correlation(study: Path) -> None:
    report = (study / "report.md").read_text()
    assert "### Fidelities" in report and "12 `low` + 6 `high` points (nested)" in report
    row = next(line for line in report.splitlines() if line.startswith("| `low` |"))
    corr = float(row.rstrip(" |").rsplit("|", 1)[1])
    assert 0.5 < corr <= 1.0, row  # the two levels share most of their trend
    runs = pd.read_csv(study / "runs.csv")
    for level in ("low", "high"):  # each level's runs by stage, as runs.csv has them
        line = next(line for line in report.splitlines() if line.startswith(f"| `{level}` |"))
        n = runs[runs["preset"] == level]["stage"].value_counts()
        want = ", ".join(f"{name} {n[k]}" for k, name in [("doe", "design"), ("infill", "infill"),
                                                         ("confirm", "confirmation")] if k in n)
        assert line.split("|")[3].strip() == want, (line, want)
    stated = float((runs["preset"] == "low").sum() * 1.0 + (runs["preset"] == "high").sum() * 10.0)
    assert f"Stated cost of all runs: {stated:g} core-seconds of the 300 budgeted." in report
    manifest = json.loads((study / "manifest.json").read_text())
    assert manifest["stated_cost_core_s"] == stated <= 300
    assert [f["preset"] for f in manifest["fidelities"]] == ["low", "high"]


def test_infill_runs_are_chosen_by_ei_per_cost_recorded_and_resume_from_the_cache(study: Path) -> None:
    """The shipped study's `optimise.infill = 2`: one run per mode per round, after the design of
    experiments and before the confirmations, at the level infill.csv says, each with its terms."""
    runs = pd.read_csv(study / "runs.csv")
    infill = runs[runs["stage"] == "infill"]
    assert len(infill) == 4 and sorted(infill["iteration"]) == [0, 0, 1, 1]
    assert infill["run"].min() > runs.loc[runs["stage"] == "doe", "run"].max()
    assert infill["run"].max() < runs.loc[runs["stage"] == "confirm", "run"].min()
    chosen = pd.read_csv(study / "infill.csv").set_index("run")
    assert list(chosen.index) == list(infill["run"])
    for _, r in infill.iterrows():
        c = chosen.loc[r["run"]]
        assert (c["preset"], c["group"]) == (r["preset"], r["group"])
        assert c["barrel_ratio"] == pytest.approx(r["barrel_ratio"], rel=1e-12)
        # the chosen level has the larger value per cost, and the value is the product of its terms
        assert c["aei_per_cost"] == pytest.approx(max(c["best_low"], c["best_high"]), rel=1e-12)
        ratio = 10.0 / {"low": 1.0, "high": 10.0}[c["preset"]]
        assert c["aei_per_cost"] == pytest.approx(c["ei"] * c["correlation"] * c["noise_factor"] * ratio, rel=1e-6)
    assert "### Infill" in (study / "report.md").read_text()


def test_an_infill_study_resumes_from_the_cache(tmp_path: Path) -> None:
    """The infill choices are deterministic: the same study again runs nothing (a small one)."""
    d = copy.deepcopy(BASE)
    d["optimise"].update(infill=2, max_iterations=1, n_trials=20, pareto={"enabled": False})
    d["surrogate"] = {"outputs": ["loading_rate"], "options": {"n_restarts": 0}}
    d["outputs"] = {"plots": False, "report": False}
    first = run_study(parse_config(d), tmp_path / "s", progress=False, log_runs=False)
    assert (first.runs["stage"] == "infill").sum() == 2
    again = run_study(parse_config(d), tmp_path / "s", progress=False, log_runs=False)
    assert again.executed == 0 and again.from_cache == len(first.runs)


def test_a_new_key_at_its_default_keeps_the_results_hash() -> None:
    """Results directories of studies before `optimise.infill` existed still resume."""
    cfg = load_config(STUDY)
    d = cfg.to_dict()
    d["optimise"]["infill"] = 0
    base = parse_config(d)
    d["optimise"]["infill"] = 3
    assert parse_config(d).results_hash() != base.results_hash()
    plain = base.to_dict()
    for k in ("execution", "outputs"):
        plain.pop(k)
    plain["optimise"].pop("infill")
    assert base.results_hash() == hashlib.sha256(canonical_json(plain).encode()).hexdigest()


def test_the_cost_budget_stops_confirmations_it_cannot_pay_for(tmp_path: Path) -> None:
    cfg = load_config(STUDY)
    d = cfg.to_dict()
    d["optimise"]["budget_core_s"] = 144.0 + 20.0  # the design of experiments + two expensive runs
    d["optimise"]["pareto"]["enabled"] = False
    d["outputs"].update(plots=False, report=False)
    result = run_study(parse_config(d), tmp_path / "tight", progress=False)
    runs = pd.read_csv(tmp_path / "tight" / "runs.csv")
    conf = runs[runs["stage"] == "confirm"]
    assert len(conf) == 2 and conf["group"].nunique() == 1  # one mode's replicates, then no more
    unconfirmed = ({"ejection", "pushing"} - set(conf["group"])).pop()
    assert result.status[unconfirmed] == "budget spent"
    stated = float(runs["preset"].map({"low": 1.0, "high": 10.0}).sum())
    assert stated <= 164.0


BASE = {
    "study": {"name": "f"},
    "design": {"continuous": {"barrel_ratio": [0.33, 0.95]}, "categorical": {"loading_mode": ["ejection"]}},
    "dem": {"evaluator": "analytic:bump", "preset": "high"},
    "fidelities": [{"preset": "low", "cost": 1.0, "doe_n": 8}, {"preset": "high", "cost": 10.0, "doe_n": 3}],
    "optimise": {"budget": 30},
}


def _with(**edits) -> dict:  # noqa: ANN003
    d = copy.deepcopy(BASE)
    for path, value in edits.items():
        *head, key = path.split("__")
        t = d
        for h in head:
            t = t[int(h)] if isinstance(t, list) else t[h]
        if isinstance(t, list):
            t[int(key)] = value
        else:
            t[key] = value
    return d


def test_a_valid_two_fidelity_config_resolves_the_levels() -> None:
    cfg = parse_config(BASE)
    assert cfg.presets == ["low", "high"] and cfg.doe.n == 3 and cfg.doe_runs == 11
    assert cfg.doe_cost == 8 * 1.0 + 3 * 10.0 and cfg.run_cost("high") == 10.0
    assert parse_config(cfg.to_dict()) == cfg  # round trip (used by --jobs overrides)


@pytest.mark.parametrize("edits, message", [
    ({"fidelities": [{"preset": "high", "cost": 1.0, "doe_n": 3}]}, "fidelities: needs at least two levels"),
    ({"fidelities__1__preset": "mid"}, "fidelities[1].preset: the last (most expensive) level must be dem.preset ('high')"),
    ({"fidelities__1__doe_n": 9}, "fidelities[1].doe_n: must be ≤ the 8 points of the level below"),
    ({"fidelities__0__cost": 0.0}, "fidelities[0].cost: must be > 0 (got 0.0)"),
    ({"fidelities__0__preset": "high"}, "fidelities: presets must be distinct"),
    ({"doe": {"method": "grid", "levels": {"barrel_ratio": 4}}}, "doe.method: a grid cannot be nested"),
    ({"doe": {"n": 5}}, "doe.n: with [[fidelities]] each level sets its points"),
    ({"optimise__budget_core_s": 20.0}, "optimise.budget_core_s: must be ≥ the 38 core-seconds"),
    ({"surrogate": {"options": {"fidelity": {"preset": ["a", "b"]}}}}, "surrogate.options: fidelity"),
    ({"fidelities__0__speed": 3}, "fidelities[0].speed: unknown key"),
])
def test_a_bad_fidelity_config_names_the_key(edits, message) -> None:
    with pytest.raises(StudyConfigError) as info:
        parse_config(_with(**edits))
    assert any(e.startswith(message) for e in info.value.errors), info.value.errors


def test_a_cost_budget_needs_fidelities() -> None:
    d = _with(optimise__budget_core_s=100.0)
    d.pop("fidelities")
    d["dem"]["preset"] = "smoke"
    with pytest.raises(StudyConfigError, match=r"optimise.budget_core_s: needs \[\[fidelities\]\]"):
        parse_config(d)


def test_a_one_fidelity_config_round_trips() -> None:
    d = copy.deepcopy(BASE)
    d.pop("fidelities")
    d["dem"]["preset"] = "smoke"
    cfg = parse_config(d)
    assert cfg.fidelities == [] and cfg.presets == ["smoke"] and cfg.to_dict()["fidelities"] == []
    assert parse_config(cfg.to_dict()) == cfg


def test_validate_states_the_levels_and_their_cost(capsys) -> None:
    assert drumopt(["study", "validate", str(STUDY)]) == 0
    out = capsys.readouterr().out
    assert "fidelities: low (12 points × 1 core-s) + high (6 points × 10 core-s) per group" in out
    assert "design of experiments 144 stated core-s, budget 300 core-s; confirmations at high" in out
