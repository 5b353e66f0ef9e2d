"""The high-level segmentation API: chains tile the demonstration and agree with the oracles."""

from __future__ import annotations

import jax
import numpy as np
import pandas as pd
import pytest

from cst_bayes import CSTConfig, SkillChain
from cst_bayes.errors import ConfigError, DemonstrationError
from cst_bayes.inference.score import segmentation_log_map
from cst_bayes.segmentation import segment, segment_many
from cst_bayes.segmentation.pipeline import run_detector

# Three regimes, each explained by a different abstraction (gamma = 0: the signal itself).
TRUTH = [(0, 70, "on_x"), (70, 150, "on_z"), (150, 220, "flat")]


def _frame(seed: int, T: int = 220, motor: bool = False) -> pd.DataFrame:
    rng = np.random.default_rng(seed)
    x, z = rng.uniform(0, 1, T), rng.uniform(0, 1, T)
    y = np.empty(T)
    y[:70] = 3.0 + 6.0 * x[:70]
    y[70:150] = -2.0 + 7.0 * z[70:150]
    y[150:] = -6.0
    frame = pd.DataFrame({"x": x, "z": z, "signal": y + 0.3 * rng.standard_normal(T)})
    if motor:
        frame["mode"] = np.where(np.arange(T) < 110, "arm", "base")
    return frame


def _config(motor: bool = False, merge: bool = False, **cst) -> CSTConfig:
    data = {
        "cst": {"expected_length": 80.0, "max_particles": 60, "resample_to": 30, "delta": 1e-2,
                "gamma": 0.0, "sigma2_v": 0.09, "beta_v": 1.0, **cst},
        "columns": {"reward": "signal", **({"motor": "mode"} if motor else {})},
        "abstraction": [
            {"name": "on_x", "columns": ["x"], "basis": "polynomial", "order": 1},
            {"name": "on_z", "columns": ["z"], "basis": "polynomial", "order": 1},
            {"name": "flat", "columns": [], "basis": "constant"},
        ],
    }
    if merge:
        data["merge"] = {"order": 2, "delta": 1e-2, "sigma2_v": 0.09, "beta_v": 1.0}
    return CSTConfig.from_dict(data)


def _check_chain(chain: SkillChain, frame: pd.DataFrame, config: CSTConfig, tol=1e-9):
    library, model = config.build_library(), config.build_model()
    demo = config.demonstration(frame, "d")
    data = library.prepare(demo)
    T = len(frame)
    assert chain.segments[0].start == 0 and chain.segments[-1].end == T
    for a, b in zip(chain.segments[:-1], chain.segments[1:], strict=True):
        assert a.end == b.start and a.n > 0
    segs = [(s.start, s.end, library.index(s.abstraction)) for s in chain]
    assert chain.log_map == pytest.approx(
        segmentation_log_map(data, model, config.p, segs), abs=tol, rel=0)
    phi, reward = np.asarray(data.phi), np.asarray(data.reward)
    for seg, (s, e, q) in zip(chain, segs, strict=True):
        want = model.stats_of(phi[s:e, q], reward[s:e])
        for field, got in seg.stats._asdict().items():
            np.testing.assert_allclose(got, np.asarray(getattr(want, field)), rtol=1e-9,
                                       atol=1e-9, err_msg=field)
        assert seg.log_evidence == pytest.approx(float(model.log_evidence(want, e - s)),
                                                 abs=tol, rel=0)


@pytest.mark.parametrize("method", ["exact", "online"])
def test_segment_tiles_and_matches_oracles(method):
    frame, config = _frame(0), _config()
    chain = segment(frame, config, method=method)
    assert chain.method == method
    assert [(s.start, s.end, s.abstraction) for s in chain] == TRUTH
    _check_chain(chain, frame, config)


def test_json_round_trip():
    frame, config = _frame(1), _config()
    chain = segment(frame, config, method="exact")
    model = config.build_model()
    back = SkillChain.from_json(chain.to_json(), model=model)
    assert back.log_map == chain.log_map and back.method == chain.method
    assert back.config == chain.config
    assert CSTConfig.from_dict(back.config) == config
    for a, b in zip(chain, back, strict=True):
        assert (a.start, a.end, a.abstraction, a.log_evidence) == (
            b.start, b.end, b.abstraction, b.log_evidence)
        assert type(b.stats) is type(a.stats)
        for x, y in zip(a.stats, b.stats, strict=True):
            np.testing.assert_array_equal(np.asarray(x), np.asarray(y))


def test_streaming_with_progress_equals_batch():
    frame, config = _frame(2), _config()
    seen = []
    batch = segment(frame, config, method="online", seed=3)
    streamed = segment(frame, config, method="online", seed=3, progress=seen.append)
    assert sum(seen) == len(frame) and len(seen) == 1  # one 512-step chunk
    assert streamed.changepoints == batch.changepoints
    assert streamed.abstractions == batch.abstractions
    assert streamed.log_map == batch.log_map


def test_streaming_many_chunks(monkeypatch):
    """Chunks of 64 steps (the last one padded) give the batch result."""
    frame, config = _frame(4), _config()
    library, model = config.build_library(), config.build_model()
    data = library.prepare(config.demonstration(frame, "d"))
    seen = []
    a = run_detector(model, data, config, "online", key=5, progress=seen.append, chunk=64)
    b = run_detector(model, data, config, "online", key=5)
    assert seen == [64, 64, 64, 28]
    assert float(a.log_map) == float(b.log_map)
    np.testing.assert_array_equal(np.asarray(a.starts), np.asarray(b.starts))
    np.testing.assert_array_equal(np.asarray(a.models), np.asarray(b.models))


def test_merge_statistics():
    frame, config = _frame(5), _config(merge=True)
    chain = segment(frame, config, method="exact")
    merge_library, merge_model = config.build_merge_library(), config.build_merge_model()
    phi = np.asarray(merge_library.features(config.demonstration(frame, "d")))
    reward = frame["signal"].to_numpy()
    assert merge_library.num_features == 3  # order 2 on one column
    for seg in chain:
        q = merge_library.index(seg.abstraction)
        want = merge_model.stats_of(phi[seg.start:seg.end, q], reward[seg.start:seg.end])
        for x, y in zip(seg.merge_stats, want, strict=True):
            np.testing.assert_allclose(np.asarray(x), np.asarray(y), rtol=1e-9, atol=1e-9)
    plain = segment(frame, config, method="exact", with_merge=False)
    assert all(s.merge_stats is None for s in plain)


def test_merge_statistics_use_the_given_library_at_the_merge_order():
    """With ``library=`` the merge basis is that library at ``[merge] order`` (not the
    config's abstractions): the statistics equal a batch recomputation on its features."""
    frame, config = _frame(5), _config(merge=True)
    other = CSTConfig.from_dict({**_config().to_dict(), "abstraction": [
        {"name": "only", "columns": ["x"], "basis": "polynomial", "order": 1}]})
    library = other.build_library()
    chain = segment(config.demonstration(frame, "d"), config, "exact", library=library)
    assert chain.abstractions == ["only"] * len(chain)
    merge_library = library.with_options(order=config.merge.order)
    phi = np.asarray(merge_library.features(config.demonstration(frame, "d")))
    merge_model = config.build_merge_model()
    reward = frame["signal"].to_numpy()
    for seg in chain:
        want = merge_model.stats_of(phi[seg.start:seg.end, 0], reward[seg.start:seg.end])
        for x, y in zip(seg.merge_stats, want, strict=True):
            np.testing.assert_allclose(np.asarray(x), np.asarray(y), rtol=1e-9, atol=1e-9)


def test_log_bias_moves_changepoint_and_is_validated():
    frame, config = _frame(6), _config()
    plain = segment(frame, config, method="exact")
    assert plain.changepoints == [70, 150]
    bias = np.zeros(len(frame))
    bias[60] = 40.0  # a strong pull towards a changepoint at 60
    biased = segment(frame, config, method="exact", log_bias=bias)
    assert 60 in biased.changepoints
    library, model = config.build_library(), config.build_model()
    data = library.prepare(config.demonstration(frame, "d"))._replace(log_bias=bias)
    segs = [(s.start, s.end, library.index(s.abstraction)) for s in biased]
    assert biased.log_map == pytest.approx(segmentation_log_map(data, model, config.p, segs),
                                           abs=1e-9, rel=0)
    with pytest.raises(DemonstrationError, match="log_bias must have shape"):
        segment(frame, config, method="exact", log_bias=np.zeros(3))
    with pytest.raises(DemonstrationError, match="NaN"):
        segment(frame, config, method="exact", log_bias=np.full(len(frame), np.nan))


@pytest.mark.parametrize("method", ["exact", "online"])
def test_motor_switch_is_a_changepoint(method):
    frame, config = _frame(7, motor=True), _config(motor=True)
    chain = segment(frame, config, method=method)
    assert 110 in chain.changepoints
    _check_chain(chain, frame, config)


@pytest.mark.slow
def test_segment_many_equals_one_by_one():
    frames = [_frame(10), _frame(11, T=180), _frame(12, T=200)]
    config = _config()
    many = segment_many(frames, config, method="online", seed=0)
    keys = jax.random.split(jax.random.key(0), 3)
    for frame, key, chain in zip(frames, keys, many, strict=True):
        one = segment(frame, config, method="online", seed=key)
        assert chain.changepoints == one.changepoints
        assert chain.abstractions == one.abstractions
        assert chain.log_map == pytest.approx(one.log_map, abs=1e-9, rel=0)
        assert chain.segments[-1].end == len(frame)
    exact_many = segment_many(frames[:2], config, method="exact")
    assert [c.method for c in exact_many] == ["exact", "exact"]


def test_bad_method_and_input():
    frame, config = _frame(0), _config()
    with pytest.raises(ConfigError, match="unknown segmentation method"):
        segment(frame, config, method="viterbi")
    with pytest.raises(DemonstrationError, match="expected a Demonstration"):
        segment(frame.to_numpy(), config)
    with pytest.raises(DemonstrationError, match="no demonstrations"):
        segment_many([], config)
