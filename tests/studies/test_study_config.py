"""Study file validation: every error names its dotted path."""
from __future__ import annotations

import copy
from pathlib import Path

import pytest

import studies
from studies.config import StudyConfigError, load_config, parse_config

STUDY_DIR = Path(studies.__file__).parent

MINIMAL = {
    "study": {"name": "t", "seed": 1},
    "design": {"continuous": {"barrel_ratio": [0.3, 0.9]},
               "categorical": {"loading_mode": ["ejection", "pushing"]}},
    "dem": {"evaluator": "analytic:bump"},
    "doe": {"n": 4},
    "optimise": {"budget": 20},
}


def errors_of(patch: dict) -> list[str]:  # noqa: ANN001
    data = copy.deepcopy(MINIMAL)
    for dotted, value in patch.items():
        *path, key = dotted.split(".")
        t = data
        for p in path:
            t = t.setdefault(p, {})
        if value is KeyError:
            del t[key]
        else:
            t[key] = value
    with pytest.raises(StudyConfigError) as exc:
        parse_config(data)
    return exc.value.errors


def test_minimal_is_valid_and_resolved() -> None:
    cfg = parse_config(copy.deepcopy(MINIMAL))
    assert cfg.doe_runs == 8 and cfg.doe_seed == 1 and cfg.surrogate_seed == 1
    assert cfg.design.groups == [{"loading_mode": "ejection"}, {"loading_mode": "pushing"}]
    assert str(cfg.results_dir()) == "results/t"
    assert cfg.optimise.acquisition == "mean" and cfg.execution.retries == 1
    # the resolved dict parses back to the same config
    assert parse_config(cfg.to_dict()) == cfg


@pytest.mark.parametrize("patch, expected", [
    ({"optimise.budget": 0}, "optimise.budget: must be ≥ 1 (got 0)"),
    ({"optimise.budget": 5}, "optimise.budget: must be ≥ the 8 runs of the design of experiments (got 5)"),
    ({"design.foo": 1}, "design.foo: unknown key (allowed: continuous, categorical, fixed)"),
    ({"optimise.budgte": 3}, "optimise.budgte: unknown key (allowed: "),
    ({"dem.preset": 3}, "dem.preset: must be a string (got int 3)"),
    ({"doe.n": "ten"}, "doe.n: must be an integer (got str 'ten')"),
    ({"doe.replicates": True}, "doe.replicates: must be an integer (got bool True)"),
    ({"design.continuous.barrel_ratio": [0.9, 0.3]},
     "design.continuous.barrel_ratio: empty range: the lower bound must be < the upper (got [0.9, 0.3])"),
    ({"design.continuous.barrel_ratio": [0.3]}, "design.continuous.barrel_ratio: must be [lower, upper]"),
    ({"design.categorical.loading_mode": []}, "design.categorical.loading_mode: empty list of values"),
    ({"optimise.acquisition": "pi"}, "optimise.acquisition: must be one of mean, ei, ucb (got 'pi')"),
    ({"optimise.objective": "speed"}, "optimise.objective: must be one of the surrogate outputs"),
    ({"optimise.tolerance": 0.0}, "optimise.tolerance: must lie in (0, 1) (got 0.0)"),
    ({"dem.evaluator": "analytic:nope"}, "dem.evaluator: unknown analytic evaluator 'nope'"),
    ({"dem.evaluator": "liggghts"}, "dem.evaluator: must be \"dem:shearer\""),
    ({"doe.method": "grid"}, "doe.levels: a grid needs levels"),
    ({"doe.method": "grid", "doe.levels": {"angle": 3}}, "doe.levels.angle: not a continuous input"),
    ({"study.name": "a b"}, "study.name: must be a plain name"),
    ({"optimise.storage": "foo.db"}, "optimise.storage: must be empty"),
    ({"optimise.constraints": [{"output": "axial_velocity"}]}, "optimise.constraints[0]: needs min and/or max"),
    ({"optimise.constraints": [{"output": "axial_velocity", "min": 1, "maxx": 2}]},
     "optimise.constraints[0].maxx: unknown key"),
    ({"optimise.pareto": {"objectives": ["loading_rate", "zz"]}}, "optimise.pareto.objectives: 'zz' is not a surrogate output"),
    ({"design.fixed": {"barrel_ratio": 0.5}}, "design.fixed.barrel_ratio: is also a varied input"),
    ({"surrogate.options": {"seed": 3}}, "surrogate.options: seed are set from [design]/[surrogate]"),
    ({"study": KeyError}, "study: required table missing"),
    ({"execution.jobs": -1}, "execution.jobs: must be ≥ 0 (got -1)"),
])
def test_errors_name_the_path(patch: dict, expected: str) -> None:
    errs = errors_of(patch)
    assert any(e.startswith(expected) for e in errs), errs


def test_all_errors_reported_together() -> None:
    errs = errors_of({"optimise.budget": 0, "doe.n": 1, "outputs.colour": "red"})
    assert len(errs) == 3
    assert "doe.n: must be ≥ 2 (got 1)" in errs
    assert any(e.startswith("outputs.colour: unknown key") for e in errs)


def test_unknown_surrogate_option_checked_against_gpsurrogate() -> None:
    pytest.importorskip("surrogate")
    errs = errors_of({"surrogate.options": {"n_restart": 2}})
    assert any(e.startswith("surrogate.options: unknown GPSurrogate option(s) n_restart") for e in errs)


def test_toml_errors(tmp_path: Path) -> None:
    p = tmp_path / "bad.toml"
    p.write_text("[study\nname = 1")
    with pytest.raises(StudyConfigError, match="not valid TOML"):
        load_config(p)
    with pytest.raises(FileNotFoundError):
        load_config(tmp_path / "missing.toml")


@pytest.mark.parametrize("name", ["ci", "quickstart", "paper_barrel", "paper_sweep", "paper_sweep_cowl", "fidelity_dem",
                                  "fidelity_dem_lab_only"])
def test_shipped_studies_validate(name: str) -> None:
    cfg = load_config(STUDY_DIR / f"{name}.toml")
    assert cfg.study.name == name
    assert set(cfg.design.categorical["loading_mode"]) == {"ejection", "pushing"}
    assert "barrel_ratio" in cfg.design.continuous
    assert cfg.optimise.budget >= cfg.doe_runs
    if name == "ci":
        assert cfg.dem.evaluator.startswith("analytic:")  # until the shearer scenario exists
        assert "ANALYTIC EVALUATOR" in (STUDY_DIR / "ci.toml").read_text()
    else:
        assert cfg.dem.evaluator == "dem:shearer"
    if name == "quickstart":
        assert cfg.dem.preset == "smoke" and "helical_angle" in cfg.design.continuous
    if name == "paper_sweep_cowl":  # the scene it asks for resolves: the wall lasts the longer cut
        from dem.shearer.config import resolve

        scene = resolve("paper", {**cfg.dem.overrides, "drum.barrel_ratio": cfg.design.continuous["barrel_ratio"][1]})
        assert scene.cowl.enabled and scene.run.duration == scene.metrics.steady_window_end == 15.0
    if name == "fidelity_dem":  # two DEM levels, the answer at the dearer one
        assert [f.preset for f in cfg.fidelities] == ["smoke", "lab"] and cfg.dem.preset == "lab"
        assert cfg.fidelities[0].cost < cfg.fidelities[1].cost
    if name == "paper_barrel":
        lo, hi = cfg.design.continuous["barrel_ratio"]
        assert cfg.dem.preset == "paper"
        assert lo * 0.9 == pytest.approx(0.30) and hi * 0.9 == pytest.approx(0.85)
