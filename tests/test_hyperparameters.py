"""Empirical-Bayes hyperparameters: the traced evidence against oracles, recovery, configs, CLI.

Oracles: the full enumeration of every segmentation of a small problem (``test_posterior``),
the exact forward pass with static hyperparameters, central differences for the derivatives,
and data simulated from the model with known hyperparameters.
"""

from __future__ import annotations

import tomllib

import jax.numpy as jnp
import numpy as np
import pandas as pd
import pytest
from test_posterior import _enumerate, _small_problem

from cst_bayes import CSTConfig, fit_hyperparameters, segment, segment_many
from cst_bayes.cli import main
from cst_bayes.domains.synthetic import from_prior, from_prior_config
from cst_bayes.errors import ConfigError, PluginError
from cst_bayes.inference.buckets import pad_steps
from cst_bayes.inference.marginal import log_marginal_from_log_values
from cst_bayes.inference.posterior import forward

NAMES = ("sigma2_v", "beta_v", "delta", "expected_length")


def _log_values(model, k):
    return jnp.log(jnp.asarray([model.u / model.v, model.v, model.delta, k]))


@pytest.mark.parametrize("seed", [0, 1])
def test_traced_evidence_equals_full_enumeration(seed):
    """The traced recursion sums the same segmentations as the enumeration (motor rule,
    alignment bias, two abstractions, gamma > 0): 1e-9 absolute on a log evidence near -10,
    float64 rounding over a few hundred terms."""
    data, model = _small_problem(6, seed)
    p = 0.3
    want = _enumerate(data, model, p)[0]
    got = log_marginal_from_log_values(model, NAMES, _log_values(model, 1 / p), data,
                                       np.log(p), 5)
    assert abs(float(got) - want) < 1e-9


def test_traced_evidence_equals_forward_pass_and_ignores_padding():
    """At the config's own values the traced pass is the static forward pass (1e-10 relative:
    the same operations); trailing padding changes nothing (the evidence up to the last real
    step depends on no later step)."""
    data, model = _small_problem(40, 3)
    p = 1 / 12
    want = float(forward(data, model, p).log_evidence)
    x = _log_values(model, 12.0)
    got = float(log_marginal_from_log_values(model, NAMES, x, data, np.log(p), 39))
    padded = float(log_marginal_from_log_values(model, NAMES, x, pad_steps(data, 64),
                                                np.log(p), 39))
    assert got == pytest.approx(want, rel=1e-10)
    assert padded == pytest.approx(want, rel=1e-10)


def test_derivatives_match_central_differences():
    """Forward-mode derivatives in every log-value against central differences (step 1e-5:
    truncation and rounding errors near 1e-9 for values of order 10; tolerance 1e-6 abs +
    rel)."""
    import jax

    data, model = _small_problem(30, 4)
    x = _log_values(model, 8.0)

    def f(v):
        return log_marginal_from_log_values(model, NAMES, v, data, 0.0, 29)

    grad = np.asarray(jax.jacfwd(f)(x))
    for i in range(len(NAMES)):
        e = np.zeros(len(NAMES))
        e[i] = 1e-5
        fd = (float(f(x + e)) - float(f(x - e))) / 2e-5
        assert grad[i] == pytest.approx(fd, rel=1e-6, abs=1e-6), NAMES[i]


TRUE = {"sigma2_v": 4.0, "beta_v": 8.0, "delta": 0.02, "expected_length": 40.0}


@pytest.mark.slow
@pytest.mark.parametrize("seed", [0, 1, 3])
def test_recovers_simulated_hyperparameters(seed):
    """Data drawn from the model (800 steps, 12-27 segments) with known hyperparameters: the
    fit of all four lies within 3.5 Laplace standard deviations of the truth in the log. Over
    10 seeds (docs/priors.md) 35 of 40 values were within 2 and all within 3; 3.5 leaves a
    false-alarm rate below 1e-3 per value if the Laplace approximation held exactly. Seeds
    0, 1 and 3 keep the test to three fits; the grid has 3 points a side (81 points) instead
    of 4, which the refinement does not need."""
    frame, _ = from_prior(800, seed, **TRUE)
    fit = fit_hyperparameters(frame, from_prior_config(**{k: "auto" for k in TRUE}),
                              grid_points=3)
    assert fit.at_bound == ()
    for name, truth in TRUE.items():
        z = (np.log(fit.values[name]) - np.log(truth)) / fit.log_sd[name]
        assert abs(z) < 3.5, (name, fit.values[name], fit.log_sd[name])


def test_noise_prior_fit_on_a_level_signal():
    """Three levels with unit noise: the fitted sigma2_v is within 25% of 1 (300 steps; its
    log-scale sd is reported, and the optimum beats the grid and the config's values)."""
    rng = np.random.default_rng(0)
    y = np.repeat([0.0, 4.0, -2.0], 100) + rng.normal(0, 1.0, 300)
    cfg = CSTConfig(model_options={"gamma": 0.0, "delta": 0.01, "sigma2_v": 9.0,
                                   "beta_v": 1.0},
                    expected_length=100.0,
                    abstractions=({"name": "level", "columns": [], "basis": "constant"},))
    fit = fit_hyperparameters(pd.DataFrame({"reward": y}), cfg, params=["sigma2_v"])
    assert fit.values["sigma2_v"] == pytest.approx(1.0, rel=0.25)
    assert fit.log_evidence > fit.start_log_evidence
    assert 0 < fit.log_sd["sigma2_v"] < 2
    assert fit.config.model_options["sigma2_v"] == fit.values["sigma2_v"]
    assert fit.config.model_options["beta_v"] == 1.0


def test_auto_in_a_config_is_fitted_and_recorded():
    """``"auto"`` values are fitted on the demonstration being segmented and the chain's
    config records the fitted numbers: the same as fit_hyperparameters gives."""
    frame, cps = from_prior(300, 2, **TRUE)
    cfg = from_prior_config(sigma2_v="auto", beta_v="auto", delta=0.02, expected_length=40.0)
    assert cfg.auto_options == ("sigma2_v", "beta_v")
    chain = segment(frame, cfg, method="exact")
    fit = fit_hyperparameters(frame, cfg)
    recorded = chain.config["cst"]
    for name in ("sigma2_v", "beta_v"):
        assert recorded[name] == pytest.approx(fit.values[name], rel=1e-12)
    assert not any(v == "auto" for v in recorded.values())
    other, _ = from_prior(300, 5, **TRUE)
    pooled = fit_hyperparameters([frame, other], cfg)
    chains = segment_many([frame, other], cfg, method="exact")
    for chain in chains:
        assert chain.config["cst"]["sigma2_v"] == pytest.approx(pooled.values["sigma2_v"],
                                                                rel=1e-12)


def test_bad_requests_say_what_to_fix(tmp_path):
    frame, _ = from_prior(100, 0, **TRUE)
    cfg = from_prior_config(**TRUE)
    with pytest.raises(ConfigError, match="fittable"):
        fit_hyperparameters(frame, cfg, params=["gamma"])
    with pytest.raises(ConfigError, match="twice"):
        fit_hyperparameters(frame, cfg, params=["delta", "delta"])
    with pytest.raises(ConfigError, match="no spread"):
        fit_hyperparameters(pd.DataFrame({"signal": np.ones(50)}), cfg)
    with pytest.raises(ConfigError, match="low < high"):
        fit_hyperparameters(frame, cfg, params=["delta"], ranges={"delta": (1.0, 0.5)})
    with pytest.raises(ConfigError, match='u = "auto"'):
        CSTConfig.from_settings({"gamma": 0.0, "u": "auto", "v": 1.0},
                                abstractions=({"name": "c", "columns": [],
                                               "basis": "constant"},))
    auto = from_prior_config(sigma2_v="auto", beta_v="auto")
    with pytest.raises(ConfigError, match="none is at hand"):
        auto.resolved()
    with pytest.raises(ConfigError, match="resolved"):
        _ = CSTConfig(expected_length="auto", abstractions=cfg.abstractions,
                      model_options=cfg.model_options).p
    with pytest.raises(ConfigError, match="not among the fitted"):
        fit_hyperparameters(frame, from_prior_config(gamma=0.5, sigma2_v="auto",
                                                     beta_v="auto"), params=["sigma2_v"])
    mniw = CSTConfig(model="mniw", model_options={"targets": ["signal"], "nu": 4.0, "psi": 2.0},
                     reward_column="signal", abstractions=cfg.abstractions)
    with pytest.raises((ConfigError, PluginError), match="fit"):
        fit_hyperparameters(frame, mniw, params=["delta"])


def test_fit_prior_command(tmp_path, capsys):
    """The CLI writes a config that loads, with the fitted values and a header recording the
    fit; a bad option name exits 2 and writes nothing."""
    frame, _ = from_prior(300, 2, **TRUE)
    demo = tmp_path / "demo.csv"
    frame.to_csv(demo, index=False)
    cfg = tmp_path / "cfg.toml"
    cfg.write_text(from_prior_config(sigma2_v=1.0, beta_v=1.0, delta=0.02,
                                     expected_length=40.0).to_toml())
    out = tmp_path / "fitted.toml"
    assert main(["fit-prior", str(demo), "--config", str(cfg), "--out", str(out)]) == 0
    text = out.read_text()
    assert text.startswith("# fitted by cst-bayes fit-prior")
    fitted = CSTConfig.from_dict(tomllib.loads(text))
    fit = fit_hyperparameters(pd.read_csv(demo), CSTConfig.from_toml(cfg))
    assert fitted.model_options["sigma2_v"] == pytest.approx(fit.values["sigma2_v"], rel=1e-9)
    assert "log marginal likelihood" in capsys.readouterr().out
    bad = tmp_path / "bad.toml"
    assert main(["fit-prior", str(demo), "--config", str(cfg), "--params", "gamma",
                 "--out", str(bad)]) == 2
    assert not bad.exists()
    assert "fittable" in capsys.readouterr().err
