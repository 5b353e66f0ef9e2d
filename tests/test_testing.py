"""The conformance kit: every built-in and the third-party plugins pass it; each deliberately
broken plugin fails the property named for its bug; a failure's message carries the numbers."""

import importlib.util
import sys
from pathlib import Path

import jax.numpy as jnp
import numpy as np
import pytest

from cst_bayes.abstractions.constant import Constant
from cst_bayes.abstractions.fourier import Fourier
from cst_bayes.abstractions.polynomial import Polynomial
from cst_bayes.abstractions.seasonal import Seasonal
from cst_bayes.cli import main
from cst_bayes.models.bayes_linear import BayesLinear
from cst_bayes.models.mniw import MNIW
from cst_bayes.models.reward_noise import RewardNoise
from cst_bayes.testing import (
    CheckSkipped,
    check_abstraction,
    check_segment_model,
    checks_for,
    parametrize_with_checks,
    run_checks,
)
from cst_bayes.testing import abstraction_properties as ap
from cst_bayes.testing import model_properties as mp

HERE = Path(__file__).parent


def _load(path: Path, name: str):
    """Import a test package from its file under a private module name, without putting it on
    sys.path: its entry points stay invisible to the other tests, and the module that
    tests/test_plugins.py imports by its real name stays its own."""
    spec = importlib.util.spec_from_file_location(name, path)
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module
    spec.loader.exec_module(module)
    return module


thirdparty = _load(HERE / "plugins" / "cst_thirdparty" / "__init__.py", "_kit_cst_thirdparty")
broken = _load(HERE / "broken_plugins" / "cst_broken" / "__init__.py", "_kit_cst_broken")

PLUGINS = [
    BayesLinear(**BayesLinear.example_config),
    MNIW(["a"], delta=0.5, nu=4.0, psi=2.0, gamma=0.0),
    MNIW.from_config(MNIW.example_config),
    MNIW(["a", "b", "c"], delta=1e-3, nu=3.5, psi=0.5, gamma=1.0),
    thirdparty.KnownNoiseRegression(**thirdparty.KnownNoiseRegression.example_config),
    Fourier.from_config(Fourier.example_config),
    Fourier("one", ["x"], order=3, ranges=[[-5.0, 5.0]], clip=True),
    Polynomial.from_config(Polynomial.example_config),
    Polynomial("raw", ["x", "y"], order=2),
    Constant.from_config(Constant.example_config),
    thirdparty.Radial.from_config(thirdparty.Radial.example_config),
    RewardNoise(**RewardNoise.example_config),
    Seasonal.from_config(Seasonal.example_config),
]


@pytest.mark.slow
@parametrize_with_checks(PLUGINS)
def test_plugins_pass_the_kit(plugin, check):
    check(plugin)


def test_one_test_id_per_property():
    mark = parametrize_with_checks([PLUGINS[0], PLUGINS[1], PLUGINS[5]])
    ids = [p.id for p in mark.args[1]]
    assert "MNIW-incremental_matches_batch" in ids
    assert "Fourier[kit]-out_of_range_rejected_unless_clip" in ids
    assert len(ids) == len(set(ids)) == 2 * len(mp.model_checks()) + len(ap.abstraction_checks())
    dupes = [p.id for p in parametrize_with_checks([PLUGINS[1], PLUGINS[2]]).args[1]]
    assert "MNIW#0-jit_vmap_no_retrace" in dupes and "MNIW#1-jit_vmap_no_retrace" in dupes


BROKEN = [
    (broken.DroppedDiscount(**broken.DroppedDiscount.example_config),
     "incremental_matches_batch", "statistic b"),
    (broken.PaddingSensitive(**broken.PaddingSensitive.example_config),
     "zero_padding_invariance", "padded vs not"),
    (broken.FirstColumnRange.from_config(broken.FirstColumnRange.example_config),
     "out_of_range_rejected_unless_clip", "column 'b'"),
]


@pytest.mark.slow
@pytest.mark.parametrize("plugin,prop,what", BROKEN, ids=[b[1] for b in BROKEN])
def test_broken_plugin_is_caught_by_the_named_property(plugin, prop, what):
    results = {r.name: r for r in run_checks(plugin)}
    assert results[prop].status == "fail", results[prop]
    message = results[prop].detail
    assert message.startswith(f"{prop} [") and what in message
    assert "got " in message and "expected" in message or "accepted" in message
    assert ("tolerance" in message) or ("accepted" in message)
    check = check_segment_model if prop != "out_of_range_rejected_unless_clip" \
        else check_abstraction
    with pytest.raises(AssertionError, match=prop):
        check(plugin)


def test_broken_abstraction_fails_only_its_property():
    plugin = BROKEN[2][0]
    failed = [r.name for r in run_checks(plugin) if r.status == "fail"]
    assert failed == ["out_of_range_rejected_unless_clip"]


def test_failure_message_names_property_sizes_numbers_and_tolerance():
    model = broken.PaddingSensitive(**broken.PaddingSensitive.example_config)
    with pytest.raises(AssertionError) as info:
        mp.zero_padding_invariance(model, np.random.default_rng(0))
    msg = str(info.value)
    assert msg.startswith("zero_padding_invariance [m=3, n=12, target_shape=(), pad=2]: ")
    assert "got -" in msg and "expected -" in msg and "> tolerance" in msg
    # the two numbers differ by log(delta)/2 per padded column: 2 * 0.5 * log(0.5)
    got, want = (float(x.split(",")[0]) for x in (msg.split("got ")[1],
                                                  msg.split("expected ")[1]))
    assert got - want == pytest.approx(np.log(0.5), abs=1e-9)


# -- each remaining property can fail: one small bug each ------------------------------------
class _LaxConfig(thirdparty.KnownNoiseRegression):
    @classmethod
    def from_config(cls, table):
        return cls(**{k: v for k, v in table.items() if k in ("s2", "t2")})  # ignores typos


class _WrongSeparate(thirdparty.KnownNoiseRegression):
    def log_evidence_separate(self, a, b, n_a, n_b):
        return self.log_evidence(self.merge(a, b), n_a + n_b)  # merged, not separate


class _Unnormalised(thirdparty.KnownNoiseRegression):
    def log_evidence(self, stats, n):
        return super().log_evidence(stats, n) + 0.01


class _Retracing(thirdparty.KnownNoiseRegression):
    def update(self, stats, phi_t, r_t):
        out = super().update(stats, phi_t, r_t)
        return out._replace(yy=out.yy.astype(jnp.float32))  # the carry's dtype drifts


class _Overflowing(thirdparty.KnownNoiseRegression):
    def log_evidence(self, stats, n):
        return super().log_evidence(stats, n) - jnp.exp(stats.yy)  # inf for large rewards


class _Unchecked(thirdparty.KnownNoiseRegression):
    def stats_of(self, phi, reward):
        return self.update_many(self.init(1), jnp.atleast_2d(phi)[:, :1], jnp.ravel(reward))


@pytest.mark.parametrize("plugin,check", [
    (_LaxConfig(), mp.from_config_round_trip),
    (_WrongSeparate(), mp.separate_is_sum),
    (_WrongSeparate(), mp.separate_matches_block_basis),
    (_WrongSeparate(), mp.merge_matches_concatenation),
    (_Unnormalised(), mp.evidence_integrates_to_one),
    (_Retracing(), mp.jit_vmap_no_retrace),
    (_Overflowing(), mp.finite_on_extreme_inputs),
    (_Unchecked(), mp.rejects_bad_shapes_and_dtypes),
], ids=lambda x: getattr(x, "__name__", type(x).__name__))
def test_each_model_property_can_fail(plugin, check):
    _WrongSeparate.separate_is_sum = True
    if check is mp.merge_matches_concatenation:  # this bug is not a merge bug: it passes
        check(plugin, np.random.default_rng(0))
        return
    with pytest.raises(AssertionError, match=check.__name__):
        check(plugin, np.random.default_rng(0))


class _Miscounted(Fourier):
    @property
    def num_features(self):
        return super().num_features - 1


class _Random(Fourier):
    def features(self, states):
        return super().features(states) + 1e-9 * np.random.default_rng().normal()


class _HostSide(Fourier):
    def features(self, states):
        scale = float(states[0, 0]) if states.shape[0] else 1.0  # not traceable
        return super().features(states) * (scale * 0 + 1)


class _Positional(Fourier):
    def __init__(self, name, columns, motor=None, order=1, ranges=None, clip=False):
        super().__init__(name, columns, motor, order, ranges, clip)
        self.columns = self.columns + self.columns[:1]  # names a column twice


@pytest.mark.parametrize("cls,check", [
    (_Miscounted, ap.features_match_declared_count),
    (_Random, ap.deterministic),
    (_HostSide, ap.jittable),
    (_Positional, ap.names_its_columns),
], ids=lambda x: getattr(x, "__name__", ""))
def test_each_abstraction_property_can_fail(cls, check):
    plugin = cls("kit", ["a", "b"], order=2, ranges=[[0.0, 1.0], [-2.0, 3.0]])
    with pytest.raises(AssertionError, match=check.__name__):
        check(plugin, np.random.default_rng(0))


def test_skip_is_a_pytest_skip_and_not_a_pass():
    constant = next(p for p in PLUGINS if isinstance(p, Constant))
    result = {r.name: r for r in run_checks(constant)}["out_of_range_rejected_unless_clip"]
    assert result.status == "skip" and "no ranges" in result.detail
    import unittest

    assert issubclass(CheckSkipped, unittest.SkipTest)


def test_checkers_reject_the_wrong_kind():
    with pytest.raises(TypeError, match="SegmentModel instance"):
        check_segment_model(Constant("c", []))
    with pytest.raises(TypeError, match="SegmentModel or Abstraction"):
        checks_for(BayesLinear)


# -- the command -------------------------------------------------------------------------------
@pytest.fixture
def broken_installed(monkeypatch):
    monkeypatch.syspath_prepend(str(HERE / "broken_plugins"))
    yield


def test_check_plugin_command_passes_a_builtin(capsys):
    assert main(["check-plugin", "constant"]) == 0
    out = capsys.readouterr().out.splitlines()
    assert out[0].startswith("abstraction plugin 'constant'")
    assert sum(line.startswith(("PASS ", "SKIP ")) for line in out) == len(ap.abstraction_checks())
    assert out[-1].startswith("5 passed, 0 failed, 1 skipped")


def test_check_plugin_command_fails_a_broken_plugin(broken_installed, capsys):
    assert main(["check-plugin", "broken_range", "--kind", "abstraction"]) == 1
    out = capsys.readouterr().out
    assert "FAIL out_of_range_rejected_unless_clip: " in out and "column 'b' = 3.5" in out
    assert "1 failed" in out


def test_check_plugin_command_options_and_errors(capsys):
    assert main(["check-plugin", "fourier", "--option", "order=1", "--option",
                 "columns=[\"u\"]", "--option", "ranges=[[0, 2]]"]) == 0
    assert "order=1" in capsys.readouterr().out
    assert main(["check-plugin", "no_such_plugin"]) == 2
    assert "no model or abstraction plugin named 'no_such_plugin'" in capsys.readouterr().err
    assert main(["check-plugin", "fourier", "--option", "order"]) == 2
    assert "KEY=VALUE" in capsys.readouterr().err
    assert main(["check-plugin", "fourier", "--option", "order=-1"]) == 2
    assert "order" in capsys.readouterr().err


@pytest.mark.slow
def test_check_plugin_command_on_a_model(capsys):
    assert main(["check-plugin", "mniw", "--kind", "model"]) == 0
    out = capsys.readouterr().out
    assert "PASS incremental_matches_batch" in out and "PASS evidence_integrates_to_one" in out
