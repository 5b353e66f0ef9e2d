"""The pruning-gap and posterior-mass diagnostics."""

from __future__ import annotations

import itertools

import jax.numpy as jnp
import numpy as np
import pytest
from scipy.special import logsumexp

from cst_bayes.diagnostics import pruning_gap, segmentation_mass
from cst_bayes.errors import ConfigError
from cst_bayes.inference import posterior as P
from cst_bayes.inference.data import SegmentationData
from cst_bayes.inference.score import segmentation_log_map
from cst_bayes.models.bayes_linear import BayesLinear


@pytest.mark.slow
def test_pruning_gap_shrinks_with_particles():
    """On a Figure-5 demonstration (T = 123, three abstractions) the mean gap between the exact
    and the online log MAP (three resampling seeds) falls strictly as N grows (2, 8, 32: a
    factor 4 apart, so that seed noise cannot reorder them; measured 389, 48, 3e-9 nats) and
    vanishes at N = 32
    (below 1e-6: the two recursions differ only by float64 rounding, measured 3e-9); the gap is
    never negative and the online MAP never carries more posterior mass than the exact MAP."""
    from cst_bayes.domains.synthetic import point_robot, point_robot_config

    frame, _ = point_robot(seed=1)
    cfg = point_robot_config()
    data = cfg.build_library().prepare(cfg.demonstration(frame))
    gaps = pruning_gap(data, cfg.build_model(), cfg.p, particles=[2, 8, 32],
                       seeds=[0, 1, 2])
    assert (gaps["gap"] >= 0).all()
    mean = gaps.groupby("N")["gap"].mean()
    assert np.all(np.diff(mean.to_numpy()) < 0), mean
    assert mean.loc[32] < 1e-6 and gaps.loc[gaps["N"] == 32, "exact_match"].all()
    assert (gaps["online_mass"] <= gaps["exact_mass"] * (1 + 1e-9)).all()
    assert (gaps["online_mass_unlabelled"] >= gaps["online_mass"] * (1 - 1e-9)).all()
    with pytest.raises(ConfigError, match="resample_ratio"):
        pruning_gap(data, cfg.build_model(), cfg.p, particles=[4], resample_ratio=1.0)


def test_segmentation_mass_against_enumerated_labels():
    """The labelled mass is exp(log_map - log Z); the unlabelled mass is the sum of the
    labelled masses over all |Q|^K labellings (both to 1e-9, float64 rounding)."""
    rng = np.random.default_rng(0)
    T = 12
    x = rng.uniform(-1, 1, T)
    phi = np.zeros((T, 2, 2))
    phi[:, :, 0] = 1.0
    phi[:, 1, 1] = x
    y = np.r_[rng.normal(0, 1, 6), rng.normal(2, 1, 6) + x[6:]]
    data = SegmentationData(jnp.asarray(phi), jnp.asarray(y), jnp.ones((T, 2), bool),
                            jnp.zeros(T, bool), jnp.ones(T, bool), jnp.zeros(T))
    model = BayesLinear(delta=0.5, u=1.0, v=2.0, gamma=0.5)
    p = 0.2
    log_z = float(P.posterior_arrays(data, model, p).log_evidence)
    bounds = [(0, 4), (4, 6), (6, 12)]
    segs = [(s, e, 0) for s, e in bounds]
    mass, unlabelled = segmentation_mass(data, model, p, segs)
    assert mass == pytest.approx(np.exp(segmentation_log_map(data, model, p, segs) - log_z),
                                 abs=1e-9)
    every = [segmentation_log_map(data, model, p, [(s, e, q) for (s, e), q in
                                                   zip(bounds, labels, strict=True)])
             for labels in itertools.product(range(2), repeat=3)]
    assert unlabelled == pytest.approx(np.exp(logsumexp(every) - log_z), abs=1e-9)
    forced = data._replace(forced=data.forced.at[5].set(True))
    assert segmentation_mass(forced, model, p, segs) == (0.0, 0.0)
