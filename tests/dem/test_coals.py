"""Named coals (dem/coals.py): stored data, validation, and how a simulation takes one."""
from __future__ import annotations

import json

import pytest

from dem import Simulation
from dem.coals import CoalModel, coal_names, load_coal, save_coal
from dem.materials import COAL_COAL, COAL_STEEL, Interaction


def test_stored_coals_load_and_table1_carries_the_source_study_values():
    assert {"table1", "table1-epsd2"} <= set(coal_names())
    t1 = load_coal("table1")
    assert t1.rolling_model == "edem" and t1.shape == "sphere"
    assert t1.coal_coal == COAL_COAL and t1.coal_steel == COAL_STEEL
    assert load_coal("table1-epsd2").rolling_model == "epsd2"


def test_unknown_coal_lists_the_known_ones():
    with pytest.raises(ValueError, match="unknown coal 'granite'.*table1"):
        load_coal("granite")


@pytest.mark.parametrize("field,value,match", [
    ("shape", "cube", "shape must be one of"), ("rolling_model", "magic", "rolling_model must be one of"),
    ("radius_spread", 0.7, r"radius_spread must lie in \[0, 0.5\)"),
])
def test_bad_coal_values_name_the_field(field, value, match):
    kw = dict(name="x", shape="sphere", rolling_model="edem", coal_coal=COAL_COAL, coal_steel=COAL_STEEL)
    kw[field] = value
    with pytest.raises(ValueError, match=match):
        CoalModel(**kw)


def test_save_and_reload_round_trip_and_unknown_keys_are_refused(tmp_path):
    path = tmp_path / "coals.json"
    c = load_coal("table1").with_friction("mine", mu_r=0.3, calibration={"angle_deg": 37.0})
    save_coal(c, path)
    back = load_coal("mine", path)
    assert back == c and back.coal_coal.rolling_friction == 0.3 and back.coal_coal.sliding_friction == 0.8
    data = json.loads(path.read_text())
    data["mine"]["exec"] = "import os"
    path.write_text(json.dumps(data))
    with pytest.raises(ValueError, match="unknown keys.*exec"):
        load_coal("mine", path)
    path.write_text("not json")
    with pytest.raises(ValueError, match="cannot read the named coals"):
        load_coal("mine", path)


def test_apply_sets_the_pairs_and_refuses_a_different_rolling_law():
    c = load_coal("table1").with_friction("mine", mu_s=0.7, mu_r=0.3)
    sim = Simulation(rolling_model="edem")
    c.apply(sim)
    assert sim.materials.interaction("coal", "coal") == Interaction(0.5, 0.7, 0.3)
    assert sim.materials.interaction("coal", "steel") == COAL_STEEL
    with pytest.raises(ValueError, match="rolling_model='edem'"):
        c.apply(Simulation(rolling_model="epsd2"))
