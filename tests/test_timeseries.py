"""``cst_bayes.changepoints``, its estimator and ``cst-bayes changepoints``."""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest
from sklearn.base import clone

from cst_bayes import ChangepointDetector, changepoints
from cst_bayes.cli import main
from cst_bayes.errors import ConfigError, DemonstrationError


def _two_breaks(seed: int, T: int = 300) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return np.repeat([0.0, 3.0, -1.0], T // 3) + rng.normal(0, 1, T)


@pytest.mark.parametrize(("seed", "method"), [(1, "exact"), (3, "exact"), (1, "online")])
def test_two_breaks_with_no_setting(seed, method):
    """Shifts of 3 and 4 noise sds at 100 and 200: exactly two changes, each within 3 steps,
    with no setting given. Over seeds 0-5 both methods gave two changes every time, at most 2
    steps off; three cases keep the test short (each series compiles its own detector)."""
    result = changepoints(_two_breaks(seed), method=method)
    assert len(result.locations) == 2, result.locations
    assert np.all(np.abs(result.locations - [100, 200]) <= 3), result.locations
    assert result.config.auto_options == ()  # the fitted values were written in
    assert (result.changepoint_prob is None) == (method == "online")


def test_result_is_in_the_inputs_units_and_labels():
    """The segments table carries the index labels and the fitted levels in input units
    (the level of a segment is its posterior-mean fit: within 0.2 of the sample mean for
    segments of 100 steps at noise sd 10 and delta = 1e-2 in noise units)."""
    y = 1000 + 10 * _two_breaks(2)
    days = pd.date_range("2024-01-01", periods=len(y), freq="D")
    result = changepoints(pd.Series(y, index=days, name="flow"))
    seg = result.segments
    assert list(seg["first"]) == [days[0], days[s] if (s := result.locations[0]) else None,
                                  days[result.locations[1]]]
    assert seg["last"].iloc[-1] == days[-1]
    for _, row in seg.iterrows():
        assert row["mean"] == pytest.approx(y[row["start"]:row["end"]].mean(), abs=0.2)
    assert result.changepoint_prob.shape == (len(y),)
    assert result.changepoint_prob[0] == pytest.approx(1.0)
    assert result.changepoint_prob[result.locations].min() > 0.3
    text = json.loads(result.to_json())
    assert text["labels"] == [str(days[i]) for i in result.locations]
    assert result.breakpoints == [*result.locations.tolist(), len(y)]


def test_a_trend_segment_reports_its_slope():
    """Two linear pieces (slopes 0.05 and -0.03 per step, unit noise): both segments are
    ``trend`` and their slopes are within 0.01 of the truth (the slope's standard error over
    150 steps is about 0.0023)."""
    rng = np.random.default_rng(0)
    t = np.arange(300)
    y = np.where(t < 150, 0.05 * t, 7.5 - 0.03 * (t - 150)) + rng.normal(0, 1, 300)
    seg = changepoints(y).segments
    assert list(seg["model"]) == ["trend", "trend"]
    assert seg["slope"].tolist() == pytest.approx([0.05, -0.03], abs=0.01)


def test_several_columns_are_segmented_jointly():
    y = _two_breaks(1)
    rng = np.random.default_rng(9)
    frame = pd.DataFrame({"a": y, "b": -2 * y + rng.normal(0, 1, len(y))})
    result = changepoints(frame)
    assert result.config.model == "mniw"
    assert len(result.locations) == 2
    assert {"a_mean", "b_mean"} <= set(result.segments.columns)


def test_bad_input_names_the_problem():
    with pytest.raises(DemonstrationError, match="position 3"):
        changepoints(np.r_[1.0, 2.0, 3.0, np.nan, 1.0])
    with pytest.raises(DemonstrationError, match="no spread"):
        changepoints(np.ones(50))
    with pytest.raises(DemonstrationError, match="at least 3"):
        changepoints([1.0, 2.0])
    with pytest.raises(DemonstrationError, match="not numeric"):
        changepoints(pd.Series(["a", "b", "c"]))
    with pytest.raises(ConfigError, match="preset"):
        changepoints(_two_breaks(0), preset="nope")
    with pytest.raises(ConfigError, match="method"):
        changepoints(_two_breaks(0), method="fast")
    with pytest.raises(ConfigError, match="unknown key"):
        changepoints(_two_breaks(0), not_a_setting=1.0)


def test_estimator_follows_scikit_learn_and_ruptures():
    y = _two_breaks(3)
    est = ChangepointDetector(overrides={"expected_length": 100.0})
    assert clone(est).get_params() == est.get_params()
    bkps = est.fit(y).predict()
    assert bkps == est.result_.breakpoints
    assert bkps[-1] == len(y) and len(bkps) == 3
    with pytest.raises(ConfigError, match="fit"):
        ChangepointDetector().predict()


def test_changepoints_command(tmp_path, capsys):
    out = tmp_path / "nile.json"
    code = main(["changepoints", "notebooks/data/nile.csv", "--column", "flow", "--index",
                 "year", "--out", str(out)])
    assert code == 0
    doc = json.loads(out.read_text())
    assert doc["labels"] == [1899]
    assert doc["segments"][0]["first"] == 1871
    assert "1 changes" in capsys.readouterr().err
    bad = tmp_path / "bad.json"
    assert main(["changepoints", "notebooks/data/nile.csv", "--column", "nope",
                 "--out", str(bad)]) == 2
    assert not bad.exists()
    assert "'nope' is missing" in capsys.readouterr().err


def test_a_known_period_keeps_the_seasonal_swing_from_reading_as_changes():
    """A 48-step sinusoid of amplitude 3 in noise of sd 0.3, with a level shift of 4 at 120:
    with levels and trends only, the swing is read as dozens of changes (41 on this seed);
    with the period given, the seasonal model finds the one change (within 3 steps)."""
    rng = np.random.default_rng(0)
    t = np.arange(240)
    y = 3 * np.sin(2 * np.pi * t / 48) + np.where(t < 120, 0.0, 4.0) + rng.normal(0, 0.3, 240)
    assert len(changepoints(y).locations) > 10
    result = changepoints(y, period=48)
    assert len(result.locations) == 1 and abs(int(result.locations[0]) - 120) <= 3
    assert list(result.segments["model"]) == ["seasonal", "seasonal"]
    for _, row in result.segments.iterrows():  # the fit's mean is the data's (0.1: shrinkage)
        assert row["mean"] == pytest.approx(y[row["start"]:row["end"]].mean(), abs=0.1)
