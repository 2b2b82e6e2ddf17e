"""The study plots: axes carry units, and a slice marks only the DEM runs near it (issue 18
item 6)."""
import numpy as np
import pandas as pd

from studies.report import SLICE_HALF_WIDTH, axis_label, near_slice


def test_axis_labels_carry_units():
    assert axis_label("barrel_ratio") == "barrel ratio Dg/Dy [-]"
    assert axis_label("helical_angle").endswith("[deg]")
    assert axis_label("loading_rate").endswith("[%]")
    assert axis_label("axial_velocity").endswith("[m/s]")
    assert axis_label("something_else") == "something_else"


def test_slice_keeps_runs_near_the_other_inputs():
    ranges = {"barrel_ratio": (0.3, 0.9), "helical_angle": (8.0, 30.0)}
    width = SLICE_HALF_WIDTH * 22.0  # of the helical angle's range, deg
    runs = pd.DataFrame({"barrel_ratio": [0.3, 0.5, 0.9, 0.6],
                         "helical_angle": [15.0, 15.0 + 0.99 * width, 15.0 - 1.01 * width, 29.0]})
    at = {"barrel_ratio": 0.5, "helical_angle": 15.0}
    np.testing.assert_array_equal(near_slice(runs, at, "barrel_ratio", ranges), [True, True, False, False])
    # along the helical angle the barrel ratio decides: within 0.09 of 0.5
    np.testing.assert_array_equal(near_slice(runs, at, "helical_angle", ranges), [False, True, False, False])
    # one continuous input: every run lies on its slice
    assert near_slice(runs, at, "barrel_ratio", {"barrel_ratio": (0.3, 0.9)}).all()
