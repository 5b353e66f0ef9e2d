"""No silent defaults: a config without a noise prior is an error that says what to add, or
(``gamma = 0``) gets the noise prior estimated from the data; every output records every setting
it used."""

import json

import numpy as np
import pandas as pd
import pytest

from cst_bayes import ConfigError, CSTConfig, build_tree, segment, segment_many
from cst_bayes.cli import main
from cst_bayes.priors import ESTIMATED_BETA_V, robust_noise_variance

LEVEL = ({"name": "level", "columns": [], "basis": "constant"},)
MEANS = (0.0, 3.0, -1.0)


def three_levels(seed: int, scale: float = 1.0, n: int = 200) -> np.ndarray:
    """Three segments of ``n`` steps at MEANS, unit noise, times ``scale``."""
    rng = np.random.default_rng(seed)
    return scale * (np.repeat(MEANS, n) + rng.normal(0.0, 1.0, 3 * n))


def test_no_noise_prior_and_returns_is_an_error_that_says_what_to_add(tmp_path):
    with pytest.raises(ConfigError, match=r"noise prior missing: give sigma2_v and beta_v.*"
                                          r"set gamma = 0"):
        CSTConfig(abstractions=LEVEL)
    with pytest.raises(ConfigError, match="gamma = 0.5 regresses returns"):
        CSTConfig(model_options={"gamma": 0.5}, abstractions=LEVEL)
    # the command line: exit 2, one line, no output written
    pd.DataFrame({"reward": three_levels(0)}).to_csv(tmp_path / "s.csv", index=False)
    (tmp_path / "c.toml").write_text('[[abstraction]]\nname = "level"\ncolumns = []\n'
                                     'basis = "constant"\n')
    out = tmp_path / "chain.json"
    assert main(["segment", str(tmp_path / "s.csv"), "--config", str(tmp_path / "c.toml"),
                 "--out", str(out), "--quiet"]) == 2
    assert not out.exists()


@pytest.mark.parametrize(("scale", "seeds", "misses"), [(1.0, 10, 1), (0.01, 3, 0),
                                                       (100.0, 3, 0)])
def test_a_plain_signal_with_no_noise_prior_finds_its_three_segments(scale, seeds, misses):
    """The robust estimate adapts to the signal's scale. On 10 seeds at each of these scales the
    online detector found the three segments every time (30 of 30, measured once); the test
    runs 10 seeds at scale 1 allowing one miss, 3 at the extreme scales allowing none (each
    demonstration has its own estimate, hence its own compiled model), and requires every
    changepoint within 10 steps of the truth."""
    config = CSTConfig(model_options={"gamma": 0.0}, abstractions=LEVEL)
    hits = 0
    for seed in range(seeds):
        chain = segment(pd.DataFrame({"reward": three_levels(seed, scale)}), config, seed=seed)
        if len(chain) == 3 and all(abs(c - t) <= 10 for c, t in
                                   zip(chain.changepoints, (200, 400), strict=True)):
            hits += 1
    assert hits >= seeds - misses


def test_the_chain_records_the_estimated_prior_and_every_default():
    y = three_levels(1)
    chain = segment(pd.DataFrame({"reward": y}),
                    CSTConfig(model_options={"gamma": 0.0}, abstractions=LEVEL), method="exact")
    cst = chain.config["cst"]
    assert cst["sigma2_v"] == pytest.approx(robust_noise_variance([y]))
    assert cst["beta_v"] == ESTIMATED_BETA_V
    assert cst["delta"] == 1e-4 and cst["gamma"] == 0.0
    # the recorded config repeats the run exactly
    again = segment(pd.DataFrame({"reward": y}), CSTConfig.from_dict(chain.config),
                    method="exact")
    assert again.to_json() == chain.to_json()


def test_robust_noise_variance_recovers_the_variance_across_seeds():
    """Piecewise-constant signals with 4 changepoints and noise variance 4, 2,000 steps: the
    MAD-of-differences estimate has a relative standard deviation of about 6% here (measured
    over these 20 seeds: 5.1%), so 20% is over three standard deviations."""
    errors = []
    for seed in range(20):
        rng = np.random.default_rng(seed)
        y = np.repeat(rng.normal(0, 10, 5), 400) + rng.normal(0, 2.0, 2000)
        errors.append(robust_noise_variance([y]) / 4.0 - 1.0)
    assert max(abs(e) for e in errors) < 0.2
    assert abs(np.mean(errors)) < 0.05  # no bias beyond the Monte-Carlo error (~1.2%)


def test_robust_noise_variance_pools_and_refuses_a_flat_signal():
    y = three_levels(2)
    assert robust_noise_variance([y[:300], y[300:]]) == pytest.approx(
        robust_noise_variance([y]), rel=0.05)
    with pytest.raises(ConfigError, match="no spread"):
        robust_noise_variance([np.ones(50)])
    with pytest.raises(ConfigError, match="two steps"):
        robust_noise_variance([np.ones(1)])


def test_segment_many_and_trees_pool_the_estimate_and_record_merge():
    frames = [pd.DataFrame({"reward": three_levels(s)}) for s in range(3)]
    config = CSTConfig(model_options={"gamma": 0.0}, abstractions=LEVEL)
    pooled = robust_noise_variance([f["reward"].to_numpy() for f in frames])
    chains = segment_many(frames, config, method="exact")
    assert [c.config["cst"]["sigma2_v"] for c in chains] == [pytest.approx(pooled)] * 3
    forest = build_tree(frames, config, method="exact")
    recorded = json.loads(forest.to_json())["config"]
    assert recorded["cst"]["sigma2_v"] == pytest.approx(pooled)
    # no [merge] table: the defaults actually used are recorded, and the merge model is the
    # segmentation model
    assert recorded["merge"]["order"] == 5
    assert recorded["merge"]["sigma2_v"] == pytest.approx(pooled)
    assert recorded["merge"]["excise_waits"] is True


def test_segment_files_refuses_a_prior_left_to_the_data(tmp_path):
    from cst_bayes.distributed.api import _load_config

    with pytest.raises(ConfigError, match="sigma2_v, beta_v not given: they are estimated"):
        _load_config(CSTConfig(model_options={"gamma": 0.0}, abstractions=LEVEL))
