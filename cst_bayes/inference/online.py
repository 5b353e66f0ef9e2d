"""Online MAP changepoint detection (Fearnhead and Liu 2007; the paper's Eqs. 10-11, Figure 4).

The detector runs the online Viterbi recursion over (changepoint position, abstraction) pairs and
keeps it linear in time with a particle filter. In the conventions of
:mod:`cst_bayes.inference.score` (steps ``0..T-1``, segments ``[start, end)``,
``g(n) = (1-p)^(n-1) p``, ``G(n) = 1 - (1-p)^n``, model prior ``1/|Q|``), a particle with
changepoint position ``s`` and abstraction ``q`` scores at step ``t``, with ``n = t + 1 - s``,

    P_t(s, q) = log(1 - G(n - 1)) + log P([s, t+1) | q) - log|Q| + MAP_s         (Eq. 10)

where ``MAP_s`` is the log MAP value of the data before ``s`` with a changepoint at ``s`` (plus the
alignment bias ``log_bias[s]``; ``MAP_0 = 0``). A changepoint at ``t + 1`` after that particle
scores ``P_t(s, q) + log g(n) - log(1 - G(n - 1)) = P_t(s, q) + log p``, and

    MAP_{t+1} = max_{s, q} P_t(s, q) + log p                                       (Eq. 11)

seeds the particles created at ``t + 1``. The log MAP value of the whole demonstration is
``max_{s,q} P_{T-1}(s, q)``: exactly ``segmentation_log_map`` of the segmentation returned.
Figure 4's initial ``max MAP = 1/|Q|`` is *not* included (it would add the constant
``-log|Q|`` to every path and change no argmax).

Particles live in fixed buffers of ``S = N + |Q|`` slots (:class:`Particles`), so one step
compiles once. When the number of live particles reaches ``N`` after a step, a resampler
(:mod:`cst_bayes.inference.resampling`, Stratified Optimal Resampling by default) keeps at most
``M`` of them, with the weights ``P_t``; survivors keep their exact values. The PRNG key is part
of the state, so a run is reproducible from its seed. The back-pointers take O(1) memory per
step: the start and abstraction of the argmax of Eq. 11 at every step (a changepoint table),
read backwards by :func:`cst_bayes.inference.result.backtrack`.

The motor rule (Section 6.1): particles are created at ``t`` only for abstractions with
``allowed[t, q]``; particles whose abstraction is not allowed at ``t`` die; ``forced[t]`` (a
switch of motor mode) kills every existing particle before the new ones are created, so the
switch is always a changepoint. Steps with ``valid[t] == False`` (the padding of
:func:`~cst_bayes.inference.data.stack_padded`) leave the state unchanged.

Two APIs share one step function: streaming (:func:`init`, :func:`step` on chunks,
:func:`finalize`) and batch (:func:`online_map_segmentation`,
:func:`online_map_segmentation_batch`); they give identical results. Functions take the model
and :class:`OnlineParams` as static arguments of ``jit``: models are hashed by their
hyperparameters, so equal models reuse the compiled code.

Example: a signal whose mean jumps at step 30 (gamma = 0, a constant basis).

>>> import jax, jax.numpy as jnp, numpy as np
>>> from cst_bayes.inference.data import SegmentationData
>>> from cst_bayes.models.bayes_linear import BayesLinear
>>> T = 60
>>> y = np.where(np.arange(T) < 30, 0.0, 5.0) + np.random.default_rng(0).normal(0, 0.3, T)
>>> data = SegmentationData(phi=jnp.ones((T, 1, 1)), reward=jnp.asarray(y),
...     allowed=jnp.ones((T, 1), bool), forced=jnp.zeros(T, bool), valid=jnp.ones(T, bool),
...     log_bias=jnp.zeros(T))
>>> model = BayesLinear(delta=0.01, u=0.1, v=1.0, gamma=0.0)
>>> params = OnlineParams(p=1 / 50, max_particles=20, resample_to=10)
>>> from cst_bayes.inference.result import decode
>>> decode(online_map_segmentation(model, data, params, jax.random.key(0)))
[(0, 30, 0), (30, 60, 0)]
"""

from __future__ import annotations

from functools import partial
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from jax.sharding import Mesh, NamedSharding, PartitionSpec

from cst_bayes.errors import ConfigError, DemonstrationError
from cst_bayes.inference.buckets import bucket_length, pad_steps
from cst_bayes.inference.data import SegmentationData, as_key
from cst_bayes.inference.pytree import broadcast, select
from cst_bayes.inference.resampling import load_resampler
from cst_bayes.inference.result import MapSegmentation, backtrack
from cst_bayes.inference.score import log_survival
from cst_bayes.runtime.precision import float64

__all__ = [
    "OnlineParams", "Particles", "MapFilterState", "OnlineState", "init", "step", "finalize",
    "online_map_segmentation", "online_map_segmentation_batch",
]


class OnlineParams(NamedTuple):
    """Static configuration of the online detector (hashable: a ``jit`` static argument).

    Attributes:
        p: the geometric segment-length parameter ``1/k``.
        max_particles: ``N``, the live count that triggers resampling.
        resample_to: ``M < N``, the most particles a resampling keeps.
        resampler: the name of an entry of the ``cst_bayes.resamplers`` group
            (:func:`~cst_bayes.inference.resampling.load_resampler`).
    """

    p: float
    max_particles: int = 120
    resample_to: int = 60
    resampler: str = "stratified_optimal"

    def checked(self) -> OnlineParams:
        """Validate and return ``self``; raises :class:`~cst_bayes.errors.ConfigError`."""
        if not (isinstance(self.p, int | float) and 0.0 < self.p <= 1.0):
            raise ConfigError(f"p must be in (0, 1] (p = 1/expected_length), got {self.p!r}")
        N, M = self.max_particles, self.resample_to
        if not (isinstance(N, int) and isinstance(M, int) and 1 <= M < N):
            raise ConfigError(
                f"need integers 1 <= resample_to < max_particles, got resample_to={M!r}, "
                f"max_particles={N!r}"
            )
        load_resampler(self.resampler)
        return self


class Particles(NamedTuple):
    """Fixed-size particle buffers (``S = N + |Q|`` slots).

    Attributes:
        pos: ``(S,)`` int32 changepoint position (start of the current segment).
        model: ``(S,)`` int32 abstraction index.
        prev_map: ``(S,)`` float64 ``MAP_pos`` (with the alignment bias at ``pos``).
        alive: ``(S,)`` bool.
        stats: the segment model's statistics with a leading axis ``S``.
    """

    pos: jnp.ndarray
    model: jnp.ndarray
    prev_map: jnp.ndarray
    alive: jnp.ndarray
    stats: Any


class MapFilterState(NamedTuple):
    """The array state of the filter (a pytree of fixed shapes).

    Attributes:
        particles: the :class:`Particles`.
        t: ``()`` int32, the number of valid steps processed.
        map_next: ``()`` ``MAP_t``, the log MAP value of a changepoint at step ``t``.
        log_map: ``()`` the log MAP value of the data so far (``max P_{t-1}``).
        key: the PRNG key of the resampler.
    """

    particles: Particles
    t: jnp.ndarray
    map_next: jnp.ndarray
    log_map: jnp.ndarray
    key: jax.Array


class OnlineState(NamedTuple):
    """Streaming state: the filter plus the changepoint table, one block per chunk.

    Attributes:
        filter: the :class:`MapFilterState`.
        best_pos: tuple of ``(chunk,)`` int32 blocks; the start of the MAP segment ending at
            each step (``-1`` on padding steps).
        best_model: tuple of ``(chunk,)`` int32 blocks; its abstraction.
    """

    filter: MapFilterState
    best_pos: tuple[jnp.ndarray, ...] = ()
    best_model: tuple[jnp.ndarray, ...] = ()


def _init_filter(model, params: OnlineParams, m: int, Q: int, key) -> MapFilterState:
    S = params.max_particles + Q
    stats = broadcast(model.init(m), (S,))
    particles = Particles(
        pos=jnp.zeros(S, jnp.int32),
        model=jnp.zeros(S, jnp.int32),
        prev_map=jnp.zeros(S, jnp.float64),
        alive=jnp.zeros(S, bool),
        stats=stats,
    )
    zero = jnp.zeros((), jnp.float64)
    return MapFilterState(particles, jnp.zeros((), jnp.int32), zero, zero, key)


def _filter_step(model, params: OnlineParams, state: MapFilterState, x):
    """One step of the filter, skipped (state unchanged, table row -1) where not valid."""
    valid_t = x[4]

    def skip(state):
        return state, (jnp.int32(-1), jnp.int32(-1))

    def valid(state):
        new, row, _ = _valid_step(model, params, x, state, resample=True)
        return new, row

    return jax.lax.cond(valid_t, valid, skip, state)


def _valid_step(model, params: OnlineParams, x, state: MapFilterState, resample: bool = True):
    """One step of Figure 4 for every slot at once; returns the state, the table row and the
    scores (Eq. 10). With ``resample=False`` the caller resamples (the batched scan)."""
    phi_t, r_t, allowed_t, forced_t, _, bias_t = x
    Q, m = phi_t.shape
    parts = state.particles
    t = state.t
    S = parts.pos.shape[0]
    dtype = parts.prev_map.dtype

    # motor rule: a forced changepoint ends every segment; a disallowed abstraction ends its own
    alive = parts.alive & ~forced_t & allowed_t[parts.model]

    # a changepoint at t: one new particle per allowed abstraction, in the first free slots
    free = ~alive
    free_rank = jnp.cumsum(free) - 1
    n_allowed = jnp.sum(allowed_t)
    is_new = free & (free_rank < n_allowed)
    allowed_rank = jnp.cumsum(allowed_t)  # the j-th allowed abstraction: first q with rank > j
    new_model = jnp.searchsorted(allowed_rank, free_rank + 1, side="left").astype(jnp.int32)
    new_prev = state.map_next + jnp.where(t > 0, bias_t, 0.0)
    pos = jnp.where(is_new, t, parts.pos)
    mdl = jnp.where(is_new, jnp.minimum(new_model, Q - 1), parts.model)
    prev_map = jnp.where(is_new, new_prev, parts.prev_map)
    alive = alive | is_new
    stats = select(is_new, broadcast(model.init(m), (S,)), parts.stats)

    # add the observation and score every particle (Eq. 10)
    stats = jax.vmap(model.update, in_axes=(0, 0, None))(stats, phi_t[mdl], r_t)
    n = (t + 1 - pos).astype(dtype)
    ev = jax.vmap(model.log_evidence)(stats, n)
    score = log_survival(n, params.p) + ev - jnp.log(Q) + prev_map
    score = jnp.where(alive, score, -jnp.inf)

    # Eq. 11: the best changepoint at t + 1 (log g(n) - log(1 - G(n - 1)) = log p)
    best = jnp.argmax(score)
    log_map = score[best]
    map_next = log_map + jnp.log(params.p)
    row = (pos[best], mdl[best])

    # filter down to M when N are alive; survivors keep their exact scores
    if not resample:
        new = MapFilterState(
            Particles(pos, mdl, prev_map, alive, stats), t + 1, map_next, log_map, state.key
        )
        return new, tuple(r.astype(jnp.int32) for r in row), score
    alive, key = jax.lax.cond(
        jnp.sum(alive) >= params.max_particles, partial(_resample, params, score),
        lambda a: a, (alive, state.key)
    )

    new = MapFilterState(
        Particles(pos, mdl, prev_map, alive, stats), t + 1, map_next, log_map, key
    )
    return new, tuple(r.astype(jnp.int32) for r in row), score


def _resample(params: OnlineParams, score, args):
    """The resampling branch: keep at most ``M`` live slots, advance the key."""
    alive, key = args
    key, sub = jax.random.split(key)
    keep = load_resampler(params.resampler)(sub, score, alive, params.resample_to)
    return alive & keep, key


def _scan_filter(model, params: OnlineParams, state: MapFilterState, data: SegmentationData):
    xs = (data.phi, data.reward, data.allowed, data.forced, data.valid, data.log_bias)
    return jax.lax.scan(partial(_filter_step, model, params), state, xs)


@partial(jax.jit, static_argnums=(0, 1))
def _advance(model, params: OnlineParams, state: MapFilterState, chunk: SegmentationData):
    return _scan_filter(model, params, state, chunk)


def _segment_impl(model, params: OnlineParams, data: SegmentationData, key) -> MapSegmentation:
    T, Q, m = data.phi.shape
    state = _init_filter(model, params, m, Q, key)
    state, (best_pos, best_model) = _scan_filter(model, params, state, data)
    starts, models, k = backtrack(best_pos, best_model, state.t)
    return MapSegmentation(state.log_map, starts, models, k, state.t)


_segment_jit = jax.jit(_segment_impl, static_argnums=(0, 1))
_backtrack_jit = jax.jit(backtrack)


def _check_data(data: SegmentationData, batched: bool = False) -> None:
    phi = data.phi
    want = 4 if batched else 3
    if getattr(phi, "ndim", 0) != want:
        raise DemonstrationError(
            f"phi must have shape {'(B, T, Q, m)' if batched else '(T, Q, m)'}, got "
            f"{getattr(phi, 'shape', None)}"
        )
    if phi.shape[-3] == 0:
        raise DemonstrationError("the demonstration has no steps (T = 0)")


@float64
def init(model, m: int, Q: int, params: OnlineParams, key) -> OnlineState:
    """A fresh streaming state for ``Q`` abstractions with ``m`` features (zero-padded).

    Args:
        model: the segment model (a :class:`~cst_bayes.SegmentModel`).
        m: the number of features per abstraction (the library's largest).
        Q: the number of abstractions.
        params: the :class:`OnlineParams`.
        key: a PRNG key (or an int seed).
    """
    params.checked()
    return OnlineState(_init_filter(model, params, int(m), int(Q), as_key(key)))


@float64
def step(model, params: OnlineParams, state: OnlineState, chunk: SegmentationData) -> OnlineState:
    """Feed a chunk of steps (a ``SegmentationData`` slice) through the filter.

    The chunk runs as one ``lax.scan`` in one jitted call (compiled once per chunk length), so
    a robot can feed it at 8 Hz without paying a dispatch per sample. The chunk's table block
    is appended to the state; the call does not block on the result.
    """
    _check_data(chunk)
    filt, (pos, mdl) = _advance(model, params, state.filter, chunk)
    return OnlineState(filt, state.best_pos + (pos,), state.best_model + (mdl,))


@float64
def finalize(state: OnlineState) -> MapSegmentation:
    """The MAP segmentation of everything streamed so far (the state is not consumed)."""
    if not state.best_pos:
        raise DemonstrationError("finalize: no steps were streamed; call step() first")
    best_pos = jnp.concatenate(state.best_pos)
    best_model = jnp.concatenate(state.best_model)
    # padding rows (-1) may sit between chunks; backtracking reads only valid rows, so drop them
    valid = np.asarray(best_pos) >= 0
    best_pos, best_model = np.asarray(best_pos)[valid], np.asarray(best_model)[valid]
    T = best_pos.shape[0]
    pad = (0, bucket_length(T) - T)  # a length bucket: one compiled backtrack for similar T
    best_pos, best_model = np.pad(best_pos, pad), np.pad(best_model, pad)
    starts, models, k = _backtrack_jit(best_pos, best_model, state.filter.t)
    return cut_steps(MapSegmentation(state.filter.log_map, starts, models, k, state.filter.t), T)


@float64
def online_map_segmentation(model, data: SegmentationData, params: OnlineParams, key
                            ) -> MapSegmentation:
    """Batch online MAP segmentation of one demonstration (``lax.scan`` over all its steps).

    Args:
        model: the segment model.
        data: the demonstration's arrays; ``valid`` must be a prefix of True values.
        params: the :class:`OnlineParams`.
        key: a PRNG key (or an int seed) for the resampler.

    Returns:
        A :class:`~cst_bayes.inference.result.MapSegmentation` (``K = T`` padded buffers).

    The steps are padded to a length bucket (:mod:`cst_bayes.inference.buckets`) so that
    demonstrations of similar length share one compiled scan; padding steps are skipped, so
    the result is that of the unpadded run.
    """
    params.checked()
    _check_data(data)
    T = int(data.phi.shape[0])
    out = _segment_jit(model, params, pad_steps(data, bucket_length(T)), as_key(key))
    return cut_steps(out, T)


def cut_steps(result: MapSegmentation, T: int, axis: int = 0) -> MapSegmentation:
    """``result`` with its ``(T,)`` buffers (starts, models) cut back from a bucket to ``T``."""
    if result.starts.shape[axis] == T:
        return result
    cut = (slice(None),) * axis + (slice(0, T),)
    return result._replace(starts=result.starts[cut], models=result.models[cut])


@float64
def online_map_segmentation_batch(
    model, datas: SegmentationData, params: OnlineParams, keys
) -> MapSegmentation:
    """Segment a batch of padded demonstrations in one ``vmap``-ped, jitted call.

    With several local devices the batch axis is sharded over a 1-D mesh
    (``NamedSharding``); the batch is padded to a multiple of the device count and the padding
    dropped from the result.

    Args:
        model: the segment model.
        datas: a ``SegmentationData`` with a leading batch axis ``B`` (see
            :func:`~cst_bayes.inference.data.stack_padded`).
        params: the :class:`OnlineParams`.
        keys: ``B`` PRNG keys (e.g. ``jax.random.split(key, B)``), or an int seed.

    Returns:
        A :class:`~cst_bayes.inference.result.MapSegmentation` whose fields have a leading
        axis ``B`` (split it with :func:`cst_bayes.inference.result.unstack`).
    """
    params.checked()
    _check_data(datas, batched=True)
    B = datas.phi.shape[0]
    if isinstance(keys, int | np.integer):
        keys = jax.random.split(jax.random.key(int(keys)), B)
    if keys.shape[0] != B:
        raise DemonstrationError(f"online_map_segmentation_batch: got {keys.shape[0]} keys for "
                                 f"{B} demonstrations; pass one key per demonstration")
    T = int(datas.phi.shape[1])
    datas = pad_steps(datas, bucket_length(T), axis=1)
    devices = jax.local_devices()
    run = _many_jit(model, params)
    if len(devices) == 1:
        return cut_steps(run(datas, keys), T, axis=1)
    n_dev = len(devices)
    extra = (-B) % n_dev
    if extra:
        datas = jax.tree.map(lambda x: jnp.concatenate([x, jnp.repeat(x[-1:], extra, 0)]), datas)
        keys = jnp.concatenate([keys, jnp.repeat(keys[-1:], extra, 0)])
    mesh = Mesh(np.array(devices), ("batch",))
    sharding = NamedSharding(mesh, PartitionSpec("batch"))
    datas = jax.device_put(datas, sharding)
    keys = jax.device_put(keys, sharding)
    out = cut_steps(run(datas, keys), T, axis=1)
    return jax.tree.map(lambda x: x[:B], out) if extra else out


def _batch_step(model, params: OnlineParams, states: MapFilterState, xs):
    """One step of a batch of filters with the resampling branch outside the ``vmap``.

    Under ``vmap`` a ``lax.cond`` becomes a ``select`` that runs both branches for every member
    at every step; here the step runs vmapped without resampling, and the resampler runs (for
    the whole batch, kept only where a member needs it) only on steps where some member does.
    Each member's state, key included, changes exactly as in :func:`_filter_step`, so the
    results equal those of the unbatched detector.
    """
    def one(state, x):
        new, row, score = _valid_step(model, params, x, state, resample=False)
        valid_t = x[4]
        new = jax.tree.map(lambda a, b: jnp.where(valid_t, a, b), new, state)
        row = tuple(jnp.where(valid_t, r, jnp.int32(-1)) for r in row)
        need = valid_t & (jnp.sum(new.particles.alive) >= params.max_particles)
        return new, row, score, need

    new, rows, score, need = jax.vmap(one)(states, xs)

    def resample_all(new):
        alive, key = jax.vmap(lambda s, a, k: _resample(params, s, (a, k)))(
            score, new.particles.alive, new.key)
        alive = jnp.where(need[:, None], alive, new.particles.alive)
        key = jnp.where(need, key, new.key)
        return new._replace(particles=new.particles._replace(alive=alive), key=key)

    new = jax.lax.cond(jnp.any(need), resample_all, lambda n: n, new)
    return new, rows


def _batch_impl(model, params: OnlineParams, datas: SegmentationData, keys) -> MapSegmentation:
    B, T, Q, m = datas.phi.shape
    states = jax.vmap(lambda k: _init_filter(model, params, m, Q, k))(keys)
    xs = (datas.phi, datas.reward, datas.allowed, datas.forced, datas.valid, datas.log_bias)
    xs = jax.tree.map(lambda x: jnp.swapaxes(x, 0, 1), xs)  # time first, for the scan
    states, (best_pos, best_model) = jax.lax.scan(partial(_batch_step, model, params), states, xs)
    starts, models, k = jax.vmap(backtrack)(best_pos.T, best_model.T, states.t)
    return MapSegmentation(states.log_map, starts, models, k, states.t)


_MANY: dict[tuple[int, OnlineParams], Any] = {}


def _many_jit(model, params: OnlineParams):
    """One compiled batch scan per (model, params); reused for every batch of equal shape."""
    cache_key = (id(model), params)
    hit = _MANY.get(cache_key)
    if hit is None or hit[0] is not model:
        fn = jax.jit(partial(_batch_impl, model, params))
        _MANY[cache_key] = hit = (model, fn)
    return hit[1]
