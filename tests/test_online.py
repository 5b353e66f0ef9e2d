"""Online MAP detector: exact when nothing is pruned, close to exact with N = 120, M = 60.

Oracles: brute-force enumeration of every segmentation and labelling (T <= 10) from evidence
recomputed directly from the data (``BayesLinear.direct_log_evidence`` on truncated returns),
and an O(T^2 |Q|) NumPy Viterbi written here over ``evidence_matrix``; every returned
segmentation is also rescored by ``segmentation_log_map`` (a batch refit of every segment).
"""

from __future__ import annotations

import itertools
import os
import subprocess
import sys
import textwrap

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from _oracles import raw_segment_evidence

from cst_bayes import CSTConfig, SegmentationData
from cst_bayes.domains import synthetic
from cst_bayes.errors import ConfigError, DemonstrationError, PluginError
from cst_bayes.inference import online
from cst_bayes.inference.data import stack_padded
from cst_bayes.inference.evidence import evidence_matrix
from cst_bayes.inference.exact import exact_map_segmentation as exact_viterbi
from cst_bayes.inference.result import MapSegmentation, decode, unstack
from cst_bayes.inference.score import log_g, log_survival, segmentation_log_map
from cst_bayes.models.bayes_linear import BayesLinear
from cst_bayes.segmentation.pipeline import online_params

TOL = 1e-9


# -- data --------------------------------------------------------------------------------------
def switching_data(T, Q, m, seed, bounds=None, noise=0.5, motor=False):
    """Segments explained by random abstractions' random features (a constant in column 0).

    With ``motor``, abstraction ``q`` belongs to motor mode ``q % 2`` and each segment's mode
    is that of its abstraction, so the mode switches where consecutive abstractions differ in
    parity (a forced changepoint).
    """
    rng = np.random.default_rng(seed)
    phi = rng.normal(size=(T, Q, m))
    phi[:, :, 0] = 1.0
    if bounds is None:
        cuts = np.sort(rng.choice(np.arange(8, T - 8), size=max(1, T // 60), replace=False))
        bounds = [0, *cuts.tolist(), T]
    reward = np.zeros(T)
    mode = np.zeros(T, int)
    labels = []
    for s, e in zip(bounds[:-1], bounds[1:], strict=True):
        q = int(rng.integers(Q))
        labels.append(q)
        reward[s:e] = phi[s:e, q] @ rng.normal(0, 3, m) + rng.normal(0, noise, e - s)
        mode[s:e] = q % 2
    allowed = np.ones((T, Q), bool)
    forced = np.zeros(T, bool)
    if motor:
        allowed = (np.arange(Q)[None, :] % 2) == mode[:, None]
        forced[1:] = mode[1:] != mode[:-1]
    data = SegmentationData(
        phi=jnp.asarray(phi), reward=jnp.asarray(reward), allowed=jnp.asarray(allowed),
        forced=jnp.asarray(forced), valid=jnp.ones(T, bool), log_bias=jnp.zeros(T),
    )
    return data, bounds, labels


def unpruned(p, T, Q, resampler="stratified_optimal"):
    """Params with N above the largest possible live count: nothing is ever resampled."""
    return online.OnlineParams(p=p, max_particles=T * Q + 1, resample_to=1, resampler=resampler)


# -- oracles -----------------------------------------------------------------------------------
def brute_force(data, model, p):
    """Best (log_map, segments) over every segmentation and labelling, evidence from the data."""
    T, Q = data.phi.shape[:2]
    bias = np.asarray(data.log_bias)
    ev = raw_segment_evidence(data, model)
    best, best_segs = -np.inf, None
    for k in range(T):  # k interior changepoints
        for cps in itertools.combinations(range(1, T), k):
            bounds = [0, *cps, T]
            spans = list(zip(bounds[:-1], bounds[1:], strict=True))
            length = sum(float(log_g(e - s, p)) + bias[e] for s, e in spans[:-1])
            length += float(log_survival(spans[-1][1] - spans[-1][0], p))
            for labels in itertools.product(range(Q), repeat=len(spans)):
                val = length + sum(ev[s, e, q] - np.log(Q)
                                   for (s, e), q in zip(spans, labels, strict=True))
                if val > best:
                    best = val
                    best_segs = [(s, e, q) for (s, e), q in zip(spans, labels, strict=True)]
    return best, best_segs


def numpy_viterbi(data, model, p):
    """O(T^2 |Q|) exact Viterbi over the evidence matrix, in the conventions of score.py."""
    T, Q, _ = data.phi.shape
    E = np.asarray(evidence_matrix(model, data))  # E[s, e-1, q]
    bias = np.asarray(data.log_bias)
    s_idx = np.arange(T)
    lg = np.asarray(log_g(jnp.arange(T + 1), p))
    ls = np.asarray(log_survival(jnp.arange(T + 1), p))
    V = np.full(T + 1, -np.inf)
    V[0] = 0.0
    back = np.zeros((T + 1, 2), int)
    for e in range(1, T + 1):
        n = e - s_idx[:e]
        prior = ls[n] if e == T else lg[n]
        cand = V[:e, None] + E[:e, e - 1, :] - np.log(Q) + prior[:, None]
        s, q = np.unravel_index(np.argmax(cand), cand.shape)
        V[e] = cand[s, q] + (bias[e] if e < T else 0.0)
        back[e] = s, q
    segs, e = [], T
    while e > 0:
        s, q = back[e]
        segs.append((int(s), e, int(q)))
        e = int(s)
    return V[T], segs[::-1]


def exact_segments(data, model, p):
    """(log_map, segments) of the exact Viterbi ``cst_bayes.inference.exact``."""
    res = exact_viterbi(model, data, p)
    return float(res.log_map), decode(res)


# -- exactness ---------------------------------------------------------------------------------
@pytest.mark.parametrize("gamma", [0.0, 0.6, 1.0])
def test_unpruned_equals_brute_force(gamma):
    data, _, _ = switching_data(9, 2, 2, seed=int(gamma * 10), bounds=[0, 4, 9], noise=0.3)
    model = BayesLinear(delta=0.5, u=0.5, v=2.0, gamma=gamma)
    p = 1 / 4
    best, segs = brute_force(data, model, p)
    res = online.online_map_segmentation(model, data, unpruned(p, 9, 2), jax.random.key(0))
    assert decode(res) == segs
    assert abs(float(res.log_map) - best) < TOL
    assert abs(segmentation_log_map(data, model, p, segs) - best) < TOL


def test_unpruned_equals_brute_force_with_motor_rule_and_bias():
    data, _, _ = switching_data(9, 2, 2, seed=3, bounds=[0, 3, 6, 9], motor=True)
    rng = np.random.default_rng(4)
    data = data._replace(log_bias=jnp.asarray(rng.normal(0, 2, 9)))
    assert np.asarray(data.forced).any()
    model = BayesLinear(delta=0.5, u=0.5, v=2.0, gamma=0.8)
    p = 1 / 3
    best, segs = brute_force(data, model, p)
    res = online.online_map_segmentation(model, data, unpruned(p, 9, 2), 0)
    assert decode(res) == segs
    assert abs(float(res.log_map) - best) < TOL


@pytest.mark.parametrize("gamma", [0.0, 1.0])
def test_unpruned_equals_numpy_viterbi_T200(gamma):
    T, Q = 200, 3
    data, _, _ = switching_data(T, Q, 3, seed=7)
    model = BayesLinear(delta=0.1, u=1.0, v=2.0, gamma=gamma)
    p = 1 / 50
    best, segs = numpy_viterbi(data, model, p)
    res = online.online_map_segmentation(model, data, unpruned(p, T, Q), 0)
    assert decode(res) == segs
    assert abs(float(res.log_map) - best) < TOL
    assert abs(segmentation_log_map(data, model, p, segs) - best) < 1e-8


def test_unpruned_equals_exact_viterbi_T200_with_motor_rule():
    T, Q = 200, 3
    data, _, _ = switching_data(T, Q, 3, seed=17, motor=True)
    data = data._replace(log_bias=jnp.asarray(np.random.default_rng(0).normal(0, 1, T)))
    model = BayesLinear(delta=0.1, u=1.0, v=2.0, gamma=0.7)
    p = 1 / 40
    best, segs = exact_segments(data, model, p)
    res = online.online_map_segmentation(model, data, unpruned(p, T, Q), 0)
    assert decode(res) == segs
    assert abs(float(res.log_map) - best) < TOL


def test_log_map_is_the_score_of_the_returned_segmentation():
    data, _, _ = switching_data(300, 3, 3, seed=11)
    model = BayesLinear(delta=0.1, u=1.0, v=2.0, gamma=0.0)
    params = online.OnlineParams(p=1 / 60, max_particles=40, resample_to=20)
    res = online.online_map_segmentation(model, data, params, 5)
    segs = decode(res)
    assert abs(segmentation_log_map(data, model, params.p, segs) - float(res.log_map)) < 1e-8


# -- the motor rule ----------------------------------------------------------------------------
def test_motor_rule_forces_a_changepoint_at_every_switch():
    data, _, _ = switching_data(400, 4, 3, seed=21, motor=True)
    forced = np.flatnonzero(np.asarray(data.forced))
    assert forced.size >= 2
    model = BayesLinear(delta=0.1, u=1.0, v=2.0, gamma=0.0)
    # a very long expected length: changepoints are costly, yet every switch is one
    params = online.OnlineParams(p=1 / 5000, max_particles=40, resample_to=20)
    segs = decode(online.online_map_segmentation(model, data, params, 0))
    starts = {s for s, _, _ in segs}
    assert set(forced.tolist()) <= starts
    allowed = np.asarray(data.allowed)
    assert all(allowed[s:e, q].all() for s, e, q in segs)


def test_disallowed_abstraction_is_never_used():
    data, _, _ = switching_data(120, 3, 2, seed=2, bounds=[0, 60, 120])
    allowed = np.ones((120, 3), bool)
    allowed[:, 1] = False
    data = data._replace(allowed=jnp.asarray(allowed))
    model = BayesLinear(delta=0.1, u=1.0, v=2.0, gamma=0.0)
    res = online.online_map_segmentation(model, data, online.OnlineParams(1 / 40, 30, 15), 0)
    assert all(q != 1 for _, _, q in decode(res))


# -- streaming, batching, seeds ----------------------------------------------------------------
def _chunks(data, sizes):
    out, t = [], 0
    for n in sizes:
        out.append(jax.tree.map(lambda x, t=t, n=n: x[t:t + n], data))
        t += n
    assert t == data.phi.shape[0]
    return out


def _pad_chunk(chunk, n):
    return jax.tree.map(lambda x: x[0], stack_padded([chunk], length=n))


@pytest.mark.slow
def test_streaming_equals_batch():
    T = 250
    data, _, _ = switching_data(T, 3, 3, seed=5)
    model = BayesLinear(delta=0.1, u=1.0, v=2.0, gamma=0.5)
    params = online.OnlineParams(p=1 / 40, max_particles=30, resample_to=15)
    key = jax.random.key(42)
    batch = online.online_map_segmentation(model, data, params, key)
    assert int(batch.num_segments) >= 3
    # a robot's fixed chunks of 8 steps, the last one padded with invalid steps
    state = online.init(model, 3, 3, params, key)
    for chunk in _chunks(data, [8] * (T // 8) + [T % 8]):
        state = online.step(model, params, state, _pad_chunk(chunk, 8))
    stream = online.finalize(state)
    assert decode(stream) == decode(batch)
    assert float(stream.log_map) == float(batch.log_map)
    # chunks that do not end on a resampling step or a changepoint
    state = online.init(model, 3, 3, params, key)
    for chunk in _chunks(data, [125, 125]):
        state = online.step(model, params, state, chunk)
    assert decode(online.finalize(state)) == decode(batch)
    assert float(online.finalize(state).log_map) == float(batch.log_map)


def test_reproducible_from_the_seed():
    data, _, _ = switching_data(300, 3, 3, seed=8)
    model = BayesLinear(delta=0.1, u=1.0, v=2.0, gamma=0.0)
    params = online.OnlineParams(p=1 / 30, max_particles=12, resample_to=6)
    a = online.online_map_segmentation(model, data, params, jax.random.key(3))
    b = online.online_map_segmentation(model, data, params, jax.random.key(3))
    assert decode(a) == decode(b) and float(a.log_map) == float(b.log_map)
    # small N forces many resamplings: other seeds keep other particles
    def survivors(seed):
        state = online.step(model, params, online.init(model, 3, 3, params, seed), data)
        parts = state.filter.particles
        alive = np.asarray(parts.alive)
        return sorted(zip(np.asarray(parts.pos)[alive].tolist(),
                          np.asarray(parts.model)[alive].tolist(), strict=True))

    assert survivors(3) == survivors(3)
    assert len({tuple(survivors(s)) for s in range(4)}) > 1


@pytest.mark.slow
def test_segment_many_equals_one_by_one():
    model = BayesLinear(delta=0.1, u=1.0, v=2.0, gamma=0.3)
    params = online.OnlineParams(p=1 / 40, max_particles=30, resample_to=15)
    datas = [switching_data(T, 3, 3, seed=T, motor=T % 2 == 0)[0] for T in (90, 150, 121)]
    keys = jax.random.split(jax.random.key(0), 3)
    batch = online.online_map_segmentation_batch(model, stack_padded(datas), params, keys)
    assert batch.log_map.shape == (3,)
    for d, k, r in zip(datas, keys, unstack(batch), strict=True):
        one = online.online_map_segmentation(model, d, params, k)
        assert decode(r) == decode(one)
        assert abs(float(r.log_map) - float(one.log_map)) < 1e-12
        assert int(r.num_steps) == d.phi.shape[0]


@pytest.mark.slow
def test_segment_many_sharded_over_four_devices():
    script = textwrap.dedent(
        """
        import jax, numpy as np
        jax.config.update("jax_enable_x64", True)
        assert len(jax.local_devices()) == 4, jax.local_devices()
        sys_path = __import__("sys").path
        sys_path.insert(0, "tests")
        from test_online import switching_data
        from cst_bayes.inference import online
        from cst_bayes.inference.data import stack_padded
        from cst_bayes.inference.result import decode, unstack
        from cst_bayes.models.bayes_linear import BayesLinear
        model = BayesLinear(delta=0.1, u=1.0, v=2.0, gamma=0.0)
        params = online.OnlineParams(p=1 / 40, max_particles=20, resample_to=10)
        datas = [switching_data(T, 2, 2, seed=T)[0] for T in (60, 80, 70, 50, 90)]
        keys = jax.random.split(jax.random.key(1), 5)
        batch = online.online_map_segmentation_batch(model, stack_padded(datas), params, keys)
        for d, k, r in zip(datas, keys, unstack(batch)):
            one = online.online_map_segmentation(model, d, params, k)
            assert decode(r) == decode(one), (decode(r), decode(one))
            assert abs(float(r.log_map) - float(one.log_map)) < 1e-12
        print("SHARDED-OK", len(batch.log_map.sharding.device_set))
        """
    )
    env = dict(os.environ, XLA_FLAGS="--xla_force_host_platform_device_count=4",
               JAX_PLATFORMS="cpu")
    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    out = subprocess.run([sys.executable, "-c", script], cwd=root, env=env, capture_output=True,
                         text=True, timeout=300)
    assert out.returncode == 0, out.stderr[-3000:]
    assert "SHARDED-OK" in out.stdout


def test_stack_padded_pads_with_invalid_steps():
    datas = [switching_data(T, 2, 2, seed=T)[0] for T in (20, 35)]
    batch = stack_padded(datas)
    assert batch.phi.shape == (2, 35, 2, 2)
    assert np.asarray(batch.valid).sum(axis=1).tolist() == [20, 35]
    assert not np.asarray(batch.forced)[0, 20:].any()
    with pytest.raises(DemonstrationError, match="length"):
        stack_padded(datas, length=30)
    other = switching_data(20, 3, 2, seed=1)[0]
    with pytest.raises(DemonstrationError, match="Q, m"):
        stack_padded([datas[0], other])


def test_params_validation():
    cfg = CSTConfig(expected_length=50, max_particles=120, resample_to=60,
                    model_options={"gamma": 0.0})
    assert online_params(cfg) == online.OnlineParams(1 / 50, 120, 60)
    with pytest.raises(ConfigError, match="resample_to"):
        online.OnlineParams(0.1, 10, 10).checked()
    with pytest.raises(PluginError, match="resampler"):
        online.OnlineParams(0.1, 10, 5, "multinomial").checked()
    with pytest.raises(ConfigError, match="p must"):
        online.OnlineParams(0.0, 10, 5).checked()


def test_result_is_a_map_segmentation_with_padded_buffers():
    data, _, _ = switching_data(100, 2, 2, seed=9)
    model = BayesLinear(delta=0.1, u=1.0, v=2.0, gamma=0.0)
    res = online.online_map_segmentation(model, data, online.OnlineParams(1 / 30, 20, 10), 0)
    assert isinstance(res, MapSegmentation)
    k = int(res.num_segments)
    assert res.starts.shape == (100,) and res.starts.dtype == jnp.int32
    assert (np.asarray(res.starts)[k:] == -1).all() and (np.asarray(res.models)[k:] == -1).all()


# -- accuracy with N = 120, M = 60 -------------------------------------------------------------
def _same_up_to(a, b, tol):
    return len(a) == len(b) and all(
        abs(sa - sb) <= tol and qa == qb for (sa, _, qa), (sb, _, qb) in zip(a, b, strict=True)
    )


@pytest.mark.slow
def test_n120_matches_exact_on_point_robot_demonstrations():
    cfg = synthetic.point_robot_config(objects=("door", "key", "lock"))
    model, library = cfg.build_model(), cfg.build_library()
    params = online_params(cfg)
    assert (params.max_particles, params.resample_to) == (120, 60)
    sequences = [("door", "key", "lock"), ("key", "door", "lock"), ("lock", "key", "door", "key")]
    frames = [synthetic.point_robot(s, sequence=sequences[s % 3])[0] for s in range(21)]
    datas = [library.prepare(cfg.demonstration(f)) for f in frames]
    # every demonstration in one compiled call; its padding is skipped (segment_many == one
    # by one is tested above)
    keys = jax.random.split(jax.random.key(0), len(datas))
    batch = stack_padded(datas)
    got = unstack(online.online_map_segmentation_batch(model, batch, params, keys))
    misses = []
    for seed, res in enumerate(got):
        # the exact Viterbi is causal and backtracks from the last valid step, so trailing
        # padding leaves its answer unchanged and one compilation serves every length
        padded = jax.tree.map(lambda x, i=seed: x[i], batch)
        _, exact = exact_segments(padded, model, cfg.p)
        assert len({q for _, _, q in exact}) >= 2  # the demonstration switches abstractions
        if not _same_up_to(decode(res), exact, 3):
            misses.append((seed, decode(res), exact))
    assert not misses


@pytest.mark.slow
def test_n120_matches_exact_on_piecewise_linear_signal():
    cfg = synthetic.piecewise_linear_config()
    model, library = cfg.build_model(), cfg.build_library()
    params = online_params(cfg)
    for seed in (0, 2, 3):
        frame, truth = synthetic.piecewise_linear(1000, seed)
        data = library.prepare(cfg.demonstration(frame))
        _, exact = exact_segments(data, model, cfg.p)
        got = decode(online.online_map_segmentation(model, data, params, seed))
        assert len(exact) >= 6
        assert _same_up_to(got, exact, 3), (seed, got, exact)


def test_equal_shapes_do_not_recompile():
    model = BayesLinear(delta=0.1, u=1.0, v=2.0, gamma=0.0)
    params = online.OnlineParams(p=1 / 30, max_particles=20, resample_to=10)
    first, _, _ = switching_data(80, 2, 2, seed=1)
    second, _, _ = switching_data(80, 2, 2, seed=2)
    online.online_map_segmentation(model, first, params, 0)
    size = online._segment_jit._cache_size()
    online.online_map_segmentation(model, second, params, jax.random.key(7))
    online.online_map_segmentation(model, first, online.OnlineParams(p=1 / 30, max_particles=20,
                                                     resample_to=10), 3)
    assert online._segment_jit._cache_size() == size
