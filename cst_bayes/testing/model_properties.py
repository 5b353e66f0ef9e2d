"""The properties a segment-model plugin must have for the engine to rely on it.

Each property is a :class:`~cst_bayes.testing.Check`; :func:`model_checks` lists them in order.
They draw features ``phi ~ N(0, 1)`` ``(n, m)`` and rewards ``~ N(0, 1)`` ``(n,) +
model.target_shape`` from the seeded generator, with ``m = 3`` basis functions and ``n = 12``
steps unless a property says otherwise, and run in float64.

Optional hooks a plugin may declare (the built-ins do):

* ``gamma``: its discount (default 0). The merge and separate-evidence properties rebuild the
  union of two segments as one reward sequence whose truncated returns are the two segments'
  returns stacked (the last reward of the first segment is lowered by ``gamma`` times the
  second segment's first return), so they need to know it.
* ``batch_stats(phi, reward)``: the statistics computed from the data in one pass, a pure
  ``jax.numpy`` function (it is jitted); without it ``incremental_matches_batch`` is skipped.
* ``separate_is_sum = True``: Eq. 15 is the sum of the two evidences (no shared parameter);
  then ``separate_is_sum`` checks it, otherwise it is skipped.
* ``regression_rows(phi, reward) -> (rows, targets)`` with ``rows_log_evidence(rows,
  targets)``: the independent-noise regression a segment's data amount to, and its evidence
  computed directly. A model whose merged segments are the union of such rows, but not the
  statistics of one concatenated sequence (``reward_noise``), declares them; the merge and
  separate-evidence properties then use the stacked and block-diagonal rows as their oracle.

Tolerances, and why (float64, eps = 2.2e-16):

* 1e-10 relative for jit/vmap against eager/loop: the same operations, only reduction order
  may change, a few ulps; 1e-10 leaves a margin of 10^5 over eps times the values' size.
* 1e-9 (absolute plus relative) for incremental against batch statistics, zero padding, merge
  and the block-basis separate evidence: the incremental inverse ``P`` carries a rounding error
  of about ``cond(A + lambda I) * eps`` (about 1e-12 for these sizes with lambda >= 1e-4), and
  the evidence's log-determinants and residuals are sums of about ``n m^2`` terms.
* 1e-5 (absolute plus relative) between the forward-mode derivative of the evidence in the
  log of a fittable option and central differences with step 1e-5: the differences'
  truncation error is about ``h^2`` times the third derivative and their rounding error
  ``eps |f| / h``, both near 1e-10 here.
* 1e-6 on the integral of the evidence over the targets (Gauss-Legendre after ``r = tan
  theta``, 300 and 600 nodes per axis): the property runs only where the two resolutions agree
  to 1e-7 (otherwise it is skipped, saying so: tails too heavy or scale too far from 1).
"""

from __future__ import annotations

import functools
import tomllib

import jax
import jax.numpy as jnp
import numpy as np
import tomli_w

from cst_bayes.errors import CSTError
from cst_bayes.runtime.precision import float64
from cst_bayes.testing._check import (
    Check,
    CheckSkipped,
    assert_close,
    check_rejects_unknown_key,
    fail,
)

__all__ = ["model_checks", "M", "N", "PAD"]

M, N, PAD = 3, 12, 2
"""Basis functions, steps and zero-padded columns the properties use."""

REL_JIT = 1e-10
TOL_STATS = 1e-9
TOL_INTEGRAL = 1e-6
CONVERGED = 1e-7
FD_STEP = 1e-5
TOL_FD = 1e-5


def _shape(model) -> tuple[int, ...]:
    return tuple(getattr(model, "target_shape", ()))


def _data(model, rng, n: int = N, m: int = M):
    phi = rng.normal(size=(n, m))
    reward = rng.normal(size=(n, *_shape(model)))
    return phi, reward


def _sizes(model, n: int = N, m: int = M, **extra) -> str:
    parts = [f"m={m}", f"n={n}", f"target_shape={_shape(model)}"]
    parts += [f"{k}={v}" for k, v in extra.items()]
    return ", ".join(parts)


@functools.cache
def _stats_fn(model):
    """``(phi, reward) -> stats`` for ``model``, jitted once (a scan outside jit would be
    compiled anew at every call)."""
    return jax.jit(lambda phi, reward: model.update_many(model.init(phi.shape[1]), phi, reward))


def _stats(model, phi, reward):
    return _stats_fn(model)(jnp.asarray(phi, jnp.float64), jnp.asarray(reward, jnp.float64))


@functools.cache
def _prefix_fn(model):
    """``(phi, reward) -> (stats after every step, stacked; log_evidence after every step)``,
    one scan and one compile for all the prefixes of a segment."""

    def run(phi, reward):
        def body(s, xs):
            s = model.update(s, *xs)
            return s, s

        _, stacked = jax.lax.scan(body, model.init(phi.shape[1]), (phi, reward))
        n = jnp.arange(1, phi.shape[0] + 1)
        return stacked, jax.vmap(model.log_evidence)(stacked, n)

    return jax.jit(run)


def _prefixes(model, phi, reward):
    return _prefix_fn(model)(jnp.asarray(phi, jnp.float64), jnp.asarray(reward, jnp.float64))


@functools.cache
def _ev_fn(model):
    return jax.jit(model.log_evidence)


def _ev(model, stats, n) -> float:
    return float(_ev_fn(model)(stats, jnp.asarray(n, jnp.float64)))


def _joined_rewards(model, r_a, r_b):
    """One reward sequence whose returns truncated at its end are ``R_a`` stacked on ``R_b``."""
    g = float(getattr(model, "gamma", 0.0))
    powers = g ** np.arange(len(r_b))
    first_return_b = np.tensordot(powers, r_b, axes=(0, 0))
    r_a = np.array(r_a, dtype=float)
    r_a[-1] = r_a[-1] - g * first_return_b
    return np.concatenate([r_a, r_b], axis=0)


def _leaves(tree):
    return [np.asarray(x) for x in jax.tree.leaves(tree)]


# -- the properties ----------------------------------------------------------------------------
@float64
def jit_vmap_no_retrace(model, rng) -> str:
    prop = "jit_vmap_no_retrace"
    phi, reward = _data(model, rng)
    sizes = _sizes(model, batch=4)
    traces = {"init": 0, "update": 0, "log_evidence": 0}

    def counted(name, fn):
        def wrapped(*args):
            traces[name] += 1
            return fn(*args)
        return wrapped

    init = jax.jit(counted("init", model.init), static_argnums=0)
    update = jax.jit(counted("update", model.update))
    evidence = jax.jit(counted("log_evidence", model.log_evidence))
    try:
        s0 = init(M)
        init(M)
        s1 = update(s0, jnp.asarray(phi[0]), jnp.asarray(reward[0]))
        s2 = update(s1, jnp.asarray(phi[1]), jnp.asarray(reward[1]))
        evidence(s1, jnp.asarray(1))
        evidence(s2, jnp.asarray(2))
    except Exception as exc:  # host-side conversions, Python control flow on values, ...
        fail(prop, sizes, f"init/update/log_evidence cannot be jitted: {type(exc).__name__}: "
                          f"{str(exc).splitlines()[0]}")
    for name, count in traces.items():
        if count != 1:
            fail(prop, sizes, f"{name} traced {count} times for equal shapes, expected 1 "
                              "(tolerance 0); its output's types must match its input's")
    spec = [(x.shape, x.dtype) for x in _leaves(s0)]
    spec2 = [(x.shape, x.dtype) for x in _leaves(s2)]
    if jax.tree.structure(s0) != jax.tree.structure(s2) or spec != spec2:
        fail(prop, sizes, f"update changed the statistics' structure, shapes or dtypes: "
                          f"{spec} -> {spec2} (lax.scan needs them equal)")
    with jax.disable_jit():
        eager = float(model.log_evidence(model.update(model.update(model.init(M),
                      jnp.asarray(phi[0]), jnp.asarray(reward[0])), jnp.asarray(phi[1]),
                      jnp.asarray(reward[1])), 2))
    out = [assert_close(prop, sizes, "jit log_evidence vs eager", float(evidence(s2, 2)),
                        eager, 0.0, REL_JIT)]
    B = 4
    stacked, _ = _prefixes(model, phi[:B], reward[:B])
    stats = [jax.tree.map(lambda x, k=k: x[k], stacked) for k in range(B)]
    batch = jax.tree.map(lambda *xs: jnp.stack(xs), *stats)
    ph, rw = jnp.asarray(phi[B:2 * B]), jnp.asarray(reward[B:2 * B])
    upd = jax.vmap(model.update)(batch, ph, rw)
    loop = [model.update(s, ph[i], rw[i]) for i, s in enumerate(stats)]
    for leaf_v, leaf_l in zip(_leaves(upd), _leaves(jax.tree.map(lambda *xs: jnp.stack(xs),
                                                                  *loop)), strict=True):
        assert_close(prop, sizes, "vmap update vs loop", leaf_v, leaf_l, 0.0, REL_JIT)
    ns = jnp.arange(2, B + 2)
    ev_v = jax.vmap(model.log_evidence)(upd, ns)
    ev_l = [float(model.log_evidence(s, k + 2)) for k, s in enumerate(loop)]
    out.append(assert_close(prop, sizes, "vmap log_evidence vs loop", ev_v, ev_l, 0.0, REL_JIT))
    return "one trace each for init, update, log_evidence; " + "; ".join(out)


@float64
def incremental_matches_batch(model, rng) -> str:
    prop = "incremental_matches_batch"
    batch_stats = getattr(model, "batch_stats", None)
    if batch_stats is None:
        raise CheckSkipped(f"{prop}: the model declares no batch_stats(phi, reward)")
    # batch_stats must be a pure (jittable) function: one compile per prefix length
    phi, reward = _data(model, rng)
    batch = jax.jit(batch_stats)
    stacked, _ = _prefixes(model, phi, reward)
    worst_field, worst_ev = 0.0, 0.0
    for t in range(N):
        stats = jax.tree.map(lambda x, t=t: x[t], stacked)
        ref = batch(jnp.asarray(phi[:t + 1]), jnp.asarray(reward[:t + 1]))
        sizes = _sizes(model, n=t + 1)
        fields = getattr(ref, "_fields", None) or [str(i) for i in range(len(_leaves(ref)))]
        for name, got, want in zip(fields, _leaves(stats), _leaves(ref), strict=True):
            scale = max(1.0, float(np.max(np.abs(want))) if want.size else 1.0)
            assert_close(prop, sizes, f"statistic {name} after step {t + 1}", got, want,
                         TOL_STATS * scale)
            if want.size:
                worst_field = max(worst_field, float(np.max(np.abs(got - want))) / scale)
        e_inc, e_batch = _ev(model, stats, t + 1), _ev(model, ref, t + 1)
        assert_close(prop, sizes, f"log_evidence after step {t + 1}", e_inc, e_batch,
                     TOL_STATS, TOL_STATS)
        worst_ev = max(worst_ev, abs(e_inc - e_batch))
    return (f"{N} steps: max relative statistic diff {worst_field:.2g}, max log_evidence diff "
            f"{worst_ev:.2g} (tolerance {TOL_STATS:g})")


@float64
def zero_padding_invariance(model, rng) -> str:
    prop = "zero_padding_invariance"
    phi, reward = _data(model, rng)
    padded = np.concatenate([phi, np.zeros((N, PAD))], axis=1)
    sizes = _sizes(model, pad=PAD)
    worst = 0.0
    _, plain_ev = _prefixes(model, phi, reward)
    _, pad_ev = _prefixes(model, padded, reward)
    assert_close(prop, sizes, "log_evidence after every step, padded vs not", pad_ev, plain_ev,
                 TOL_STATS, TOL_STATS)
    worst = float(np.max(np.abs(np.asarray(pad_ev) - np.asarray(plain_ev))))
    h = N // 2

    def merged_and_separate(x):
        sa, sb = _stats(model, x[:h], reward[:h]), _stats(model, x[h:], reward[h:])
        return (_ev(model, model.merge(sa, sb), N),
                float(model.log_evidence_separate(sa, sb, h, N - h)))

    plain, pad = merged_and_separate(phi), merged_and_separate(padded)
    assert_close(prop, sizes, "merged log_evidence, padded vs not", pad[0], plain[0],
                 TOL_STATS, TOL_STATS)
    assert_close(prop, sizes, "log_evidence_separate, padded vs not", pad[1], plain[1],
                 TOL_STATS, TOL_STATS)
    worst = max(worst, abs(pad[0] - plain[0]), abs(pad[1] - plain[1]))
    return f"{PAD} zero columns: max |diff| {worst:.2g} (tolerance {TOL_STATS:g} abs + rel)"


def _two_segments(model, rng, n_a=5, n_b=7):
    """Two segments' features and rewards, and the sizes line of a failure message."""
    phi, reward = _data(model, rng, n=n_a + n_b)
    sizes = _sizes(model, n=n_a + n_b, n_a=n_a, n_b=n_b)
    return phi[:n_a], reward[:n_a], phi[n_a:], reward[n_a:], sizes


def _compared(prop, sizes, what, got, want) -> str:
    out = assert_close(prop, sizes, what, got, want, TOL_STATS, TOL_STATS)
    return f"{out} ({got:.6g} vs {want:.6g})"


def _rows_oracle(model, parts, block: bool) -> float:
    """The evidence of the regression rows of several segments stacked (or block-diagonal),
    for models that declare ``regression_rows`` and ``rows_log_evidence``."""
    rows = [model.regression_rows(jnp.asarray(p), jnp.asarray(r)) for p, r in parts]
    X = [np.asarray(x) for x, _ in rows]
    y = np.concatenate([np.asarray(t) for _, t in rows])
    if block:
        out = np.zeros((sum(len(x) for x in X), sum(x.shape[1] for x in X)))
        i = j = 0
        for x in X:
            out[i:i + len(x), j:j + x.shape[1]] = x
            i, j = i + len(x), j + x.shape[1]
        design = out
    else:
        design = np.concatenate(X)
    return float(model.rows_log_evidence(jnp.asarray(design), jnp.asarray(y)))


@float64
def merge_matches_concatenation(model, rng) -> str:
    pa, ra, pb, rb, sizes = _two_segments(model, rng)
    n = len(pa) + len(pb)
    merged = model.merge(_stats(model, pa, ra), _stats(model, pb, rb))
    if hasattr(model, "regression_rows"):
        return _compared("merge_matches_concatenation", sizes,
                         "log_evidence(merge(a, b)) vs the two segments' regression rows "
                         "stacked", _ev(model, merged, n),
                         _rows_oracle(model, [(pa, ra), (pb, rb)], block=False))
    joined = _stats(model, np.concatenate([pa, pb]), _joined_rewards(model, ra, rb))
    return _compared("merge_matches_concatenation", sizes,
                     "log_evidence(merge(a, b)) vs the stacked data", _ev(model, merged, n),
                     _ev(model, joined, n))


@float64
def separate_matches_block_basis(model, rng) -> str:
    pa, ra, pb, rb, sizes = _two_segments(model, rng)
    n_a, n_b = len(pa), len(pb)
    got = float(model.log_evidence_separate(_stats(model, pa, ra), _stats(model, pb, rb),
                                            jnp.asarray(n_a), jnp.asarray(n_b)))
    if hasattr(model, "regression_rows"):
        return _compared("separate_matches_block_basis", sizes,
                         "log_evidence_separate vs the regression rows on diag(Psi_a, Psi_b)",
                         got, _rows_oracle(model, [(pa, ra), (pb, rb)], block=True))
    block = np.zeros((n_a + n_b, 2 * M))
    block[:n_a, :M], block[n_a:, M:] = pa, pb
    want = _ev(model, _stats(model, block, _joined_rewards(model, ra, rb)), n_a + n_b)
    return _compared("separate_matches_block_basis", sizes,
                     "log_evidence_separate vs Eq. 12 on diag(Phi_a, Phi_b)", got, want)


@float64
def separate_is_sum(model, rng) -> str:
    prop = "separate_is_sum"
    if not getattr(model, "separate_is_sum", False):
        raise CheckSkipped(f"{prop}: the model does not declare separate_is_sum = True (its "
                           "segments share a parameter, e.g. the noise variance)")
    pa, ra, pb, rb, sizes = _two_segments(model, rng)
    a, b = _stats(model, pa, ra), _stats(model, pb, rb)
    got = float(model.log_evidence_separate(a, b, len(pa), len(pb)))
    want = _ev(model, a, len(pa)) + _ev(model, b, len(pb))
    return assert_close(prop, sizes, "log_evidence_separate vs the sum of the two", got, want,
                        TOL_STATS, TOL_STATS)


@functools.cache
def _nodes(count: int) -> tuple[np.ndarray, np.ndarray]:
    """Gauss-Legendre nodes mapped to the real line by ``r = tan(pi x / 2)``, and weights."""
    x, w = np.polynomial.legendre.leggauss(count)
    theta = 0.5 * np.pi * x
    return np.tan(theta), 0.5 * np.pi * w / np.cos(theta) ** 2


def _grid(k: int, count: int) -> tuple[np.ndarray, np.ndarray]:
    r, w = _nodes(count)
    grids = np.meshgrid(*([r] * k), indexing="ij")
    points = np.stack([g.reshape(-1) for g in grids], axis=1)
    weights = functools.reduce(lambda a, b: np.multiply.outer(a, b).reshape(-1), [w] * k)
    return points, weights


def _integrals(logp, k: int, counts: tuple[int, ...]) -> list[float]:
    """The tensor Gauss-Legendre integrals of ``exp(logp)`` over R^k at each node count, all
    points evaluated in one vmapped call (one compile)."""
    grids = [_grid(k, c) for c in counts]
    values = np.asarray(jax.jit(jax.vmap(logp))(jnp.asarray(np.concatenate([p for p, _ in
                                                                            grids]))))
    out, lo = [], 0
    for points, weights in grids:
        out.append(float(np.sum(weights * np.exp(values[lo:lo + len(points)]))))
        lo += len(points)
    return out


@float64
def evidence_integrates_to_one(model, rng) -> str:
    prop = "evidence_integrates_to_one"
    shape = _shape(model)
    d = int(np.prod(shape)) if shape else 1
    cases = [1, 2] if d == 1 else [1] if d == 2 else []
    if not cases:
        raise CheckSkipped(f"{prop}: {d} targets per step; numerical integration is done for "
                           "at most 2 dimensions")
    out = []
    for n in cases:
        phi = jnp.asarray(rng.normal(size=(n, M)))
        k = n * d
        sizes = _sizes(model, n=n, dims=k, nodes="300/600 per axis")

        def logp(x, phi=phi, n=n):
            return model.log_evidence(model.update_many(model.init(M), phi,
                                                        x.reshape((n, *shape))), n)

        coarse, fine = _integrals(logp, k, (300, 600))
        if not abs(fine - coarse) <= CONVERGED:
            raise CheckSkipped(f"{prop} [{sizes}]: the quadrature did not converge (300 nodes: "
                               f"{coarse:.10g}, 600: {fine:.10g}); tails too heavy or scale "
                               "far from 1 at these hyperparameters")
        out.append(assert_close(prop, sizes, f"integral over {k} target dimension(s) of "
                                f"exp(log_evidence) with n={n}", fine, 1.0, TOL_INTEGRAL))
        out[-1] += f" (quadrature error estimate {abs(fine - coarse):.1g})"
    return "; ".join(out)


@float64
def finite_on_extreme_inputs(model, rng) -> str:
    prop = "finite_on_extreme_inputs"
    n = 200
    shape = _shape(model)
    cases = {
        "features ~1e3, rewards ~1e4": (1e3 * rng.normal(size=(n, M)),
                                        1e4 * rng.normal(size=(n, *shape))),
        "features ~1e-6": (1e-6 * rng.normal(size=(n, M)), rng.normal(size=(n, *shape))),
        "identical feature rows": (np.ones((n, M)), rng.normal(size=(n, *shape))),
        "zero features and rewards": (np.zeros((n, M)), np.zeros((n, *shape))),
    }
    phi = rng.normal(size=(n, M))
    weights = rng.normal(size=(M, *shape))
    returns = np.tensordot(phi, weights, axes=(1, 0))  # targets an exact linear fit explains
    g = float(getattr(model, "gamma", 0.0))
    rewards = returns.copy()
    rewards[:-1] -= g * returns[1:]  # r_i = R_i - gamma R_(i+1): its returns are `returns`
    cases["returns exactly linear in the features"] = (phi, rewards)
    for name, (ph, rw) in cases.items():
        sizes = _sizes(model, n=n, case=repr(name))
        s = _stats(model, ph, rw)
        h = n // 2
        sa, sb = _stats(model, ph[:h], rw[:h]), _stats(model, ph[h:], rw[h:])
        values = {"log_evidence": _ev(model, s, n), "log_evidence(1 step)":
                  _ev(model, _stats(model, ph[:1], rw[:1]), 1),
                  "merged log_evidence": _ev(model, model.merge(sa, sb), n),
                  "log_evidence_separate": float(model.log_evidence_separate(sa, sb, h, n - h))}
        bad = {k: v for k, v in values.items() if not np.isfinite(v)}
        if bad:
            fail(prop, sizes, f"non-finite {bad} (tolerance: finite)")
    return f"finite in {len(cases)} cases of {n} steps"


def _expect_error(prop, sizes, what, fn, names) -> None:
    try:
        fn()
    except (CSTError, ValueError, TypeError) as exc:
        msg = str(exc)
        if not any(n in msg for n in names):
            fail(prop, sizes, f"{what}: the error {type(exc).__name__}({msg!r}) names none of "
                              f"{list(names)}")
        return
    except Exception as exc:
        fail(prop, sizes, f"{what}: raised {type(exc).__name__}: {exc} (expected a CSTError, "
                          "ValueError or TypeError naming the argument)")
    fail(prop, sizes, f"{what}: accepted silently (expected an error naming {list(names)})")


@float64
def rejects_bad_shapes_and_dtypes(model, rng) -> str:
    prop = "rejects_bad_shapes_and_dtypes"
    phi, reward = _data(model, rng)
    sizes = _sizes(model)
    wrong_target = reward[..., None] if _shape(model) else np.stack([reward, reward], axis=1)
    cases = {
        "phi of one dimension": (lambda: model.stats_of(phi[:, 0], reward), ("phi",)),
        "reward one row short": (lambda: model.stats_of(phi, reward[:-1]), ("reward",)),
        "reward of the wrong target shape": (lambda: model.stats_of(phi, wrong_target),
                                             ("reward", "target")),
        "string features": (lambda: model.stats_of(phi.astype(str), reward), ("phi",)),
        "NaN reward": (lambda: model.stats_of(phi, np.where(np.arange(N) == 3, np.nan,
                       reward.T).T), ("reward", "NaN")),
    }
    for what, (fn, names) in cases.items():
        _expect_error(prop, sizes, what, fn, names)
    return f"{len(cases)} bad inputs rejected with errors naming the argument"


@float64
def from_config_round_trip(model, rng) -> str:
    prop = "from_config_round_trip"
    sizes = _sizes(model)
    cls = type(model)
    table = getattr(model, "config", None)
    if not isinstance(table, dict):
        fail(prop, sizes, f"model.config is {table!r}, expected a dict of options")
    table = {k: v for k, v in table.items() if v is not None}  # TOML has no null: None = unset
    try:
        text = tomli_w.dumps(table)
    except (TypeError, ValueError) as exc:
        fail(prop, sizes, f"model.config {table!r} is not TOML: {exc}")
    again = cls.from_config(tomllib.loads(text))
    if again != model:
        fail(prop, sizes, f"from_config(config) gave {again!r}, not equal to {model!r}")
    phi, reward = _data(model, rng)
    out = assert_close(prop, sizes, "log_evidence after the round trip",
                       _ev(again, _stats(again, phi, reward), N),
                       _ev(model, _stats(model, phi, reward), N), 0.0)
    rejected = check_rejects_unknown_key(prop, sizes, cls.from_config, table)
    return f"{sorted(table)} through TOML; {out}; {rejected}"


_TOL_TEXT = {
    "jit_vmap_no_retrace": f"1 trace each; jit/vmap vs eager/loop {REL_JIT:g} relative",
    "incremental_matches_batch": f"{TOL_STATS:g} x max(1, |statistic|); evidence "
                                 f"{TOL_STATS:g} abs + rel",
    "zero_padding_invariance": f"{TOL_STATS:g} abs + rel",
    "merge_matches_concatenation": f"{TOL_STATS:g} abs + rel",
    "separate_matches_block_basis": f"{TOL_STATS:g} abs + rel",
    "separate_is_sum": f"{TOL_STATS:g} abs + rel",
    "evidence_integrates_to_one": f"|integral - 1| <= {TOL_INTEGRAL:g} where the quadrature "
                                  f"converged to {CONVERGED:g}",
    "finite_on_extreme_inputs": "finite",
    "rejects_bad_shapes_and_dtypes": "an error naming the argument",
    "from_config_round_trip": "equal model; evidence exactly equal",
    "fittable_values_traced": f"traced vs eager {REL_JIT:g} relative; derivatives "
                              f"{TOL_FD:g} abs + rel of central differences (step {FD_STEP:g})",
}


@float64
def fittable_values_traced(model, rng) -> str:
    """``with_values`` takes tracers: the evidence at traced values equals the evidence at the
    same values given eagerly, and its forward-mode derivative in the log-values matches
    central differences (:func:`cst_bayes.fit_hyperparameters` relies on both)."""
    prop = "fittable_values_traced"
    sizes = _sizes(model)
    names = tuple(getattr(model, "fittable", ()))
    if not names:
        raise CheckSkipped(f"{prop}: the model declares no fittable options")
    phi, reward = _data(model, rng)
    x0 = np.log(np.linspace(0.7, 1.9, len(names)))

    @jax.jit
    def ev(x):
        fitted = model.with_values({n: jnp.exp(x[i]) for i, n in enumerate(names)})
        return fitted.log_evidence(fitted.update_many(fitted.init(M), phi, reward),
                                   jnp.asarray(N, jnp.float64))

    eager = model.with_values({n: float(np.exp(v)) for n, v in zip(names, x0, strict=True)})
    out = assert_close(prop, sizes, "log_evidence at traced values",
                       float(ev(jnp.asarray(x0))), _ev(eager, _stats(eager, phi, reward), N),
                       0.0, REL_JIT)
    grad = np.asarray(jax.jacfwd(ev)(jnp.asarray(x0)))
    for i, n in enumerate(names):
        e = np.zeros(len(names))
        e[i] = FD_STEP
        fd = (float(ev(jnp.asarray(x0 + e))) - float(ev(jnp.asarray(x0 - e)))) / (2 * FD_STEP)
        assert_close(prop, sizes, f"d log_evidence / d log {n}", float(grad[i]), fd, TOL_FD,
                     TOL_FD)
    try:
        model.with_values({"not_an_option": 1.0})
    except CSTError:
        pass
    else:
        fail(prop, sizes, "with_values({'not_an_option': 1.0}) did not raise")
    return f"{list(names)}; {out}; derivatives within {TOL_FD:g} of central differences"


def model_checks() -> list[Check]:
    """Every segment-model property, in the order :func:`check_segment_model` runs them."""
    fns = [jit_vmap_no_retrace, incremental_matches_batch, zero_padding_invariance,
           merge_matches_concatenation, separate_matches_block_basis, separate_is_sum,
           evidence_integrates_to_one, finite_on_extreme_inputs, rejects_bad_shapes_and_dtypes,
           from_config_round_trip, fittable_values_traced]
    return [Check(f.__name__, f, _TOL_TEXT[f.__name__]) for f in fns]
