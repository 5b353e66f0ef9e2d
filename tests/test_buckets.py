"""Length buckets: demonstrations of similar length compile each kernel once, same results.

Compilations are counted with the jitted functions' cache sizes (one entry per compiled
shape), not with a timer.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from cst_bayes.domains.synthetic import piecewise_linear, piecewise_linear_config
from cst_bayes.inference import evidence, exact, online
from cst_bayes.inference.buckets import MIN_BUCKET, PER_OCTAVE, bucket_length, pad_steps
from cst_bayes.inference.data import stack_padded
from cst_bayes.inference.result import decode

CFG = piecewise_linear_config(mean_length=60.0)
LENGTHS = (289, 295, 300, 304)  # one bucket: 304 (step 16 between 256 and 512)


def _data(T: int, seed: int = 0):
    frame, _ = piecewise_linear(T, seed=seed, mean_length=60.0)
    return CFG.build_library().prepare(CFG.demonstration(frame))


def test_bucket_length_bounds():
    for T in range(1, 5000):
        L = bucket_length(T)
        assert L >= T
        assert L == MIN_BUCKET if T <= MIN_BUCKET else L <= T * (1 + 1 / PER_OCTAVE)
    assert len({bucket_length(T) for T in range(1548, 1573)}) == 1  # the Red Room demos
    assert {bucket_length(T) for T in LENGTHS} == {304}


def test_pad_steps_marks_padding_invalid():
    data = _data(100)
    padded = pad_steps(data, 112)
    assert padded.phi.shape[0] == 112 and int(padded.valid.sum()) == 100
    np.testing.assert_array_equal(padded.phi[:100], data.phi)
    assert not bool(padded.valid[100:].any()) and bool(padded.allowed[100:].all())


def test_online_compiles_once_per_bucket_and_matches_unpadded():
    model = CFG.build_model()
    params = online.OnlineParams(p=1 / 60, max_particles=30, resample_to=15)
    before = online._segment_jit._cache_size()
    results = [online.online_map_segmentation(model, _data(T, seed=T), params, 3)
               for T in LENGTHS]
    assert online._segment_jit._cache_size() - before <= 1
    for T, res in zip(LENGTHS[:2], results[:2], strict=True):  # the unpadded call, compiled
        with jax.enable_x64(True):
            ref = online._segment_jit(model, params, _data(T, seed=T), jax.random.key(3))
        assert res.starts.shape == (T,)
        assert decode(res) == decode(ref)
        assert float(res.log_map) == float(ref.log_map)


def test_batch_compiles_once_per_bucket():
    model = CFG.build_model()
    params = online.OnlineParams(p=1 / 60, max_particles=30, resample_to=15)
    run = online._many_jit(model, params)
    before = run._cache_size()
    outs = []
    for T in LENGTHS[:3]:
        batch = stack_padded([_data(T, seed=s) for s in (1, 2)])
        outs.append(online.online_map_segmentation_batch(model, batch, params, 5))
    assert run._cache_size() - before <= 1
    assert outs[0].starts.shape == (2, LENGTHS[0])


def test_exact_and_stats_compile_once_per_bucket():
    model = CFG.build_model()
    tables = exact.viterbi_tables.__wrapped__
    before, before_stats = tables._cache_size(), evidence._segment_stats._cache_size()
    for T in LENGTHS[:3]:
        data = _data(T, seed=T)
        res = exact.exact_map_segmentation(model, data, CFG.p)
        segs = decode(res)
        stats = evidence.stacked_segment_stats(model, data.phi, data.reward, segs)
        # the statistics of the bucketed scan equal a direct recomputation per segment
        s, e, q = segs[-1]
        with jax.enable_x64(True):
            direct = model.init(data.phi.shape[-1])
            for t in range(s, e):
                direct = model.update(direct, data.phi[t, q], data.reward[t])
        k = len(segs) - 1
        last = jax.tree.map(lambda x: x[k], stats)  # noqa: B023 - used at once
        for a, b in zip(jax.tree.leaves(last), jax.tree.leaves(direct), strict=True):
            np.testing.assert_allclose(a, b, rtol=1e-12, atol=1e-12)
    assert tables._cache_size() - before <= 1
    assert evidence._segment_stats._cache_size() - before_stats <= 2  # segment-count buckets


@pytest.mark.parametrize("T", [1, 5, 70])
def test_exact_short_and_padded_inputs(T):
    model = CFG.build_model()
    data = _data(max(T, 20))
    data = jax.tree.map(lambda x: x[:T], data)
    res = exact.exact_map_segmentation(model, data, CFG.p)
    with jax.enable_x64(True):
        ref = exact.viterbi_tables(model, data, float(CFG.p))
    assert res.starts.shape == (T,)
    assert float(res.log_map) == pytest.approx(float(ref[3][T - 1]), rel=0, abs=0)
    assert jnp.all(res.starts[: int(res.num_segments)] >= 0)
