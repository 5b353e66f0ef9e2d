"""The library scopes float64 to its own work: the caller's ``jax_enable_x64`` is untouched.

Every public call is made twice, by a user who left 64-bit types off (JAX's default) and by one
who turned them on; the flag must read the same before and after each call, and the results
must be equal (the library computes in float64 either way).
"""

from __future__ import annotations

import jax
import numpy as np
import pytest

from cst_bayes import (
    MergeConfig,
    SegmentationPosterior,
    build_tree,
    online_filter,
    segment,
    segment_many,
)
from cst_bayes.domains import synthetic


@pytest.fixture
def x64_off():
    """A user with JAX's default (32-bit) types; the test session itself runs with 64-bit."""
    before = jax.config.jax_enable_x64
    jax.config.update("jax_enable_x64", False)
    yield
    jax.config.update("jax_enable_x64", before)


def _both(call):
    """``call()`` with 64-bit types on, then off; the flag is checked around each call."""
    results = []
    for flag in (True, False):
        jax.config.update("jax_enable_x64", flag)
        out = call()
        assert jax.config.jax_enable_x64 is flag, "a public call changed jax_enable_x64"
        results.append(out)
    return results


def _chain_summary(chain):
    return chain.changepoints, chain.abstractions, chain.log_map


def _config():
    return synthetic.example_config()


def _frames(n=2):
    return [synthetic.point_robot(seed)[0] for seed in range(n)]


@pytest.mark.parametrize("method", ["online", "exact"])
def test_segment(x64_off, method):
    config, (frame,) = _config(), _frames(1)
    on, off = _both(lambda: _chain_summary(segment(frame, config, method=method)))
    assert on == off
    assert len(on[0]) >= 2  # a real segmentation, not an empty result


def test_segment_many_and_library_prepare(x64_off):
    config, frames = _config(), _frames(2)
    on, off = _both(lambda: [_chain_summary(c) for c in segment_many(frames, config)])
    assert on == off
    library = config.build_library()
    demo = config.demonstration(frames[0])
    on, off = _both(lambda: library.prepare(demo))
    assert off.phi.dtype == np.float64 and off.reward.dtype == np.float64
    np.testing.assert_array_equal(np.asarray(on.phi), np.asarray(off.phi))


def test_model_statistics(x64_off):
    model = _config().build_model()
    rng = np.random.default_rng(0)
    phi, y = rng.normal(size=(30, 3)), rng.normal(size=30)
    on, off = _both(lambda: model.stats_of(phi, y))
    for a, b in zip(on, off, strict=True):
        assert np.asarray(b).dtype == np.float64
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b))


def test_build_tree(x64_off):
    config = _config().replace(merge=MergeConfig(
        model_options={"delta": 1e-4, "sigma2_v": 4.0, "beta_v": 100.0}))
    frames = _frames(2)
    on, off = _both(lambda: build_tree(frames, config, method="exact").to_json())
    assert on == off


def test_posterior_and_filter(x64_off):
    frame, truth = synthetic.piecewise_linear(120, 0)
    config = synthetic.piecewise_linear_config()
    demo = config.demonstration(frame)

    def posterior():
        post = SegmentationPosterior.from_config(config, demo)
        draws = post.sample(jax.random.key(0), 20)
        return post.log_evidence, post.changepoint_prob.tolist(), draws.num_segments.tolist()

    on, off = _both(posterior)
    assert on == off
    library = config.build_library()
    data = library.prepare(demo)
    on, off = _both(lambda: online_filter(data, config.build_model(), config.p, key=0,
                                          max_particles=10, resample_to=5).to_dict())
    assert on == off
