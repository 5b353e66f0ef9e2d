"""Demonstration loading: every bad input names the column and row."""

import numpy as np
import pandas as pd
import pytest

from cst_bayes import Demonstration, DemonstrationError


def frame(**cols):
    base = {"x": [0.0, 1.0, 2.0], "reward": [-1.0, -1.0, -1.0], "mode": ["a", "a", "b"]}
    base.update(cols)
    return pd.DataFrame(base)


def test_roundtrip_csv(tmp_path):
    path = tmp_path / "d.csv"
    frame().to_csv(path, index=False)
    d = Demonstration.from_csv(path, motor="mode")
    assert d.name == "d" and d.num_steps == 3
    pd.testing.assert_frame_equal(d.to_dataframe(), frame())
    np.testing.assert_array_equal(d.motor_modes, ["a", "a", "b"])


@pytest.mark.parametrize(
    "cols,kw,match",
    [({}, {"reward": "r"}, "reward column 'r' is missing"),
     ({}, {"motor": "mm"}, "motor column 'mm' is missing"),
     ({"reward": [-1.0, np.nan, -1.0]}, {}, r"'reward' has a NaN value .* row 1"),
     ({"reward": [-1.0, np.inf, -1.0]}, {}, r"'reward' has a non-finite value .* row 1"),
     ({"reward": ["-1", "oops", "-1"]}, {}, r"'reward' has a non-numeric value 'oops' at row 1"),
     ({"mode": ["a", None, "b"]}, {"motor": "mode"}, "motor column 'mode' is empty at row 1")],
)
def test_bad_demonstrations(cols, kw, match):
    with pytest.raises(DemonstrationError, match=match):
        Demonstration(frame(**cols), **kw)


def test_state_columns_checked_when_read():
    d = Demonstration(frame(x=[0.0, "bad", 2.0]))
    with pytest.raises(DemonstrationError, match=r"'x' has a non-numeric value 'bad' at row 1"):
        d.states(["x"])
    with pytest.raises(DemonstrationError, match="'y'"):
        d.states(["y"])


def test_empty_and_single_row_rejected(tmp_path):
    with pytest.raises(DemonstrationError, match="at least 2 rows, got 1"):
        Demonstration(frame().iloc[:1])
    with pytest.raises(DemonstrationError, match="at least 2 rows, got 0"):
        Demonstration(frame().iloc[:0])
    empty = tmp_path / "e.csv"
    empty.write_text("")
    with pytest.raises(DemonstrationError, match="malformed CSV"):
        Demonstration.from_csv(empty)
    with pytest.raises(DemonstrationError, match="does not exist"):
        Demonstration.from_csv(tmp_path / "missing.csv")
