"""The one config schema (issue #18 item 3): fields written once, problems as dotted paths."""
from __future__ import annotations

import dataclasses
from typing import Annotated

import pytest
from pydantic import Field, StrictBool, StrictFloat, StrictInt, StrictStr
from pydantic.dataclasses import dataclass

from dem.schema import CONFIG, field_table, validate
from dem.shearer.config import ShearerConfig, allowed_keys
from optimise.confirm import LoopSettings
from studies.config import OptimiseSection, StudyConfig


@dataclass(frozen=True, config=CONFIG)
class _Item:
    name: StrictStr = Field(description="a name")
    weight: StrictFloat = Field(1.0, gt=0.0, le=10.0, description="kg")


@dataclass(frozen=True, config=CONFIG)
class _Root:
    count: StrictInt = Field(2, ge=1, description="how many")
    flag: StrictBool = Field(True, description="on or off")
    items: list[_Item] = Field(default_factory=list, description="the items")
    levels: dict[StrictStr, Annotated[StrictInt, Field(ge=1)]] = Field(default_factory=dict, description="levels")
    item: _Item = Field(default_factory=lambda: _Item(name="x"), description="one item")


def test_every_problem_at_once_with_its_dotted_path_and_range() -> None:
    data = {"count": 0, "flag": "yes", "items": [{"name": "a", "weight": 11.0}, {"weight": True}],
            "levels": {"a": 0}, "colour": "red"}
    cfg, errors = validate(_Root, data)
    assert cfg is None
    assert sorted(errors) == sorted([
        "count: must be ≥ 1 (got 0)",
        "flag: must be true or false (got str 'yes')",  # strict: a string is not a flag
        "items[0].weight: must lie in (0, 10] (got 11.0)",  # both bounds of the field, not only the broken one
        "items[1].name: required key missing (a string)",
        "items[1].weight: must be a number (got bool True)",  # a boolean is not a number
        "levels.a: must be ≥ 1 (got 0)",  # a bound on a table's entries
        "colour: unknown key (allowed: count, flag, items, levels, item)",
    ])


def test_a_valid_config_is_built_and_an_integer_is_a_number() -> None:
    cfg, errors = validate(_Root, {"items": [{"name": "a", "weight": 2}]})
    assert errors == [] and cfg.items[0].weight == 2.0 and isinstance(cfg.items[0].weight, float)
    with pytest.raises(ValueError, match="weight"):  # a replaced value is checked too
        dataclasses.replace(cfg.item, weight=-1.0)


def test_field_table_is_the_schema() -> None:
    rows = {r["key"]: r for r in field_table(_Root)}
    assert rows["item.weight"] == {"key": "item.weight", "type": "float", "default": 1.0, "required": False,
                                   "range": "(0, 10]", "doc": "kg"}
    assert rows["count"]["range"] == "≥ 1"


@pytest.mark.parametrize("schema", [ShearerConfig, StudyConfig, LoopSettings])
def test_every_config_key_states_what_it_means(schema: type) -> None:
    """The doc of each key is written in its field (drumopt dem keys prints it)."""
    missing = [r["key"] for r in field_table(schema) if not r["doc"]]
    assert missing == []


def test_shearer_keys_are_the_schema_fields() -> None:
    assert sorted(r["key"] for r in field_table(ShearerConfig) if r["key"] != "preset") == allowed_keys()
    rows = {r["key"]: r for r in field_table(ShearerConfig)}
    assert rows["drum.barrel_ratio"]["range"] == "(0, 1)"
    assert rows["loading_mode"]["range"] == "one of ejection, pushing"


def test_the_study_optimise_table_extends_the_loop_settings() -> None:
    """The loop's settings are declared once: [optimise] has them with the same defaults."""
    loop = {f.name: f.default for f in dataclasses.fields(LoopSettings)}
    study = {f.name: f.default for f in dataclasses.fields(OptimiseSection)}
    assert loop.items() <= study.items()
    with pytest.raises(ValueError, match="tolerance"):
        LoopSettings(tolerance=1.5)


def test_keys_commands_list_values_ranges_and_docs(capsys: pytest.CaptureFixture) -> None:
    from studies.cli import main

    assert main(["dem", "keys", "--preset", "smoke", "barrel_ratio"]) == 0
    out = capsys.readouterr().out.splitlines()
    assert out[1].split()[:4] == ["drum.barrel_ratio", "0.5", "float", "(0,"]
    assert "Dg/Dy" in out[1] and len(out) == 2
    assert main(["study", "keys", "study."]) == 0
    out = capsys.readouterr().out.splitlines()
    assert [line.split()[:2] for line in out[1:4]] == [["study.name", "(required)"], ["study.seed", "0"],
                                                       ["study.description", "''"]]
