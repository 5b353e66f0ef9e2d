"""Segmenting demonstrations into skill chains: the user API (the paper's Section 3).

:func:`segment` takes a demonstration and a :class:`~cst_bayes.CSTConfig`, builds the
abstraction library and the segment model from it, runs one of the MAP detectors over the
library's features (the online particle filter of Figure 4 or the exact offline Viterbi,
Eqs. 10-11) and returns a :class:`~cst_bayes.SkillChain` whose segments carry their log evidence
(Eq. 12) and sufficient statistics, computed in one scan over the features already prepared (the
demonstration is not re-read). :func:`segment_many` segments a batch of demonstrations in one
vmapped call of the online detector. :func:`run_detector` is the array-level step in between.

Example: the paper's Figure 5 (a point robot goes through a door, to a key, then to a lock).

>>> from cst_bayes.domains import synthetic
>>> frame, truth = synthetic.point_robot(seed=0)
>>> config = synthetic.example_config()
>>> chain = segment(config.demonstration(frame, "fig5"), config, method="exact")
>>> chain.abstractions
['door', 'key', 'lock']
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pandas as pd

from cst_bayes.abstraction import AbstractionLibrary
from cst_bayes.config import CSTConfig, as_config
from cst_bayes.demonstration import Demonstration
from cst_bayes.errors import ConfigError, CSTError, DemonstrationError
from cst_bayes.hyperparameters import resolve_auto
from cst_bayes.inference import online
from cst_bayes.inference.data import SegmentationData, as_key, stack_padded, with_log_bias
from cst_bayes.inference.evidence import segment_stats
from cst_bayes.inference.exact import exact_map_segmentation
from cst_bayes.inference.result import MapSegmentation, decode, unstack
from cst_bayes.runtime.cores import available, split, thread_map
from cst_bayes.runtime.precision import float64
from cst_bayes.segmentation.chain import Segment, SkillChain

__all__ = ["METHODS", "segment", "segment_many", "run_detector", "chain_from_result",
           "online_params"]

METHODS = ("online", "exact")

ProgressFn = Callable[[int], None]
"""Called with the number of steps just processed (e.g. ``tqdm.update``)."""


def _check_method(method: str) -> None:
    if method not in METHODS:
        raise ConfigError(f"unknown segmentation method {method!r}; valid: {list(METHODS)}")


def online_params(config: CSTConfig) -> online.OnlineParams:
    """The online detector's static settings from a config (``p``, ``N``, ``M``, resampler)."""
    return online.OnlineParams(p=float(config.p), max_particles=int(config.max_particles),
                               resample_to=int(config.resample_to),
                               resampler=str(config.resampler)).checked()


def _stream(model, data: SegmentationData, params: online.OnlineParams, key,
            progress: ProgressFn, chunk: int) -> MapSegmentation:
    """The online detector fed in chunks of ``chunk`` steps (the last one padded, so one
    compiled step serves every chunk), reporting progress after each."""
    T, Q, m = data.phi.shape
    state = online.init(model, m, Q, params, key)
    pad = (-T) % chunk
    if pad:
        data = jax.tree.map(lambda x: x[0], stack_padded([data], length=T + pad))
    for lo in range(0, T, chunk):
        piece = jax.tree.map(lambda x, lo=lo: x[lo:lo + chunk], data)
        state = online.step(model, params, state, piece)
        progress(min(chunk, T - lo))
    return online.finalize(state)


@float64
def run_detector(
    model,
    data: SegmentationData,
    config: CSTConfig,
    method: str = "online",
    key=None,
    progress: ProgressFn | None = None,
    chunk: int = 512,
) -> MapSegmentation:
    """Run a MAP detector on prepared arrays (the array-level step of :func:`segment`).

    Args:
        model: the segment model.
        data: from :meth:`~cst_bayes.AbstractionLibrary.prepare`.
        config: supplies ``p = 1/k``, ``N``, ``M``, the resampler and the default seed.
        method: ``"online"`` (Figure 4, particle filter) or ``"exact"`` (offline Viterbi).
        key: PRNG key or int seed of the online resampler (default ``config.seed``).
        progress: optional callback; with the online method the demonstration is then
            streamed in chunks of ``chunk`` steps (identical result) and the callback called
            after each. The exact method calls it once, at the end.
        chunk: the streaming chunk length.
    """
    _check_method(method)
    T = int(data.phi.shape[0])
    if method == "exact":
        result = exact_map_segmentation(model, data, config.p)
        if progress is not None:
            progress(T)
        return result
    params = online_params(config)
    key = as_key(config.seed if key is None else key)
    if progress is None:
        return online.online_map_segmentation(model, data, params, key)
    return _stream(model, data, params, key, progress, int(chunk))


@float64
def chain_from_result(
    result: MapSegmentation,
    data: SegmentationData,
    library: AbstractionLibrary,
    model,
    method: str,
    config: CSTConfig | None = None,
    demo_name: str | None = None,
    merge_phi: jnp.ndarray | None = None,
    merge_model=None,
) -> SkillChain:
    """Build the :class:`~cst_bayes.SkillChain` of a detector's result.

    Every segment's statistics come from one scan over ``data`` (and one over ``merge_phi``,
    the merge library's features, when given); its ``log_evidence`` is the model's Eq. 12 of
    those statistics.

    Raises:
        CSTError: if the log MAP value is not finite (no feasible segmentation, or a numerical
            failure such as features too large for float64).
    """
    log_map = float(result.log_map)
    if not np.isfinite(log_map):
        raise CSTError(
            f"{demo_name or 'demonstration'}: the MAP segmentation has log probability "
            f"{log_map}; check the features (scale of the basis ranges) and the noise prior"
        )
    segs = decode(result, int(data.phi.shape[0]) if result.num_steps is None else None)
    stats = segment_stats(model, data.phi, data.reward, segs)
    if merge_phi is not None:
        if merge_model is None:
            raise ConfigError("merge features given without a merge model")
        merge_stats = segment_stats(merge_model, merge_phi, data.reward, segs)
    else:
        merge_stats = [None] * len(segs)
    names = library.names
    segments = tuple(
        Segment(
            start=s, end=e, abstraction=names[q],
            log_evidence=float(model.log_evidence(st, e - s)),
            stats=st, merge_stats=ms, demo=demo_name,
        )
        for (s, e, q), st, ms in zip(segs, stats, merge_stats, strict=True)
    )
    bad = [seg for seg in segments if not np.isfinite(seg.log_evidence)]
    if bad:
        raise CSTError(
            f"{demo_name or 'demonstration'}: segment [{bad[0].start}, {bad[0].end}) has log "
            f"evidence {bad[0].log_evidence} (a numerical failure); check the noise prior "
            "(sigma2_v, beta_v or u, v far from the scale of the returns) and delta"
        )
    return SkillChain(segments, log_map, method,
                      config=None if config is None else config.to_dict(), demo=demo_name)


def _wants_merge(config: CSTConfig, with_merge: bool | None) -> bool:
    return config.merge is not None if with_merge is None else bool(with_merge)


def _merge_builders(config: CSTConfig, library: AbstractionLibrary, with_merge: bool | None):
    """The merge library and model (``[merge]``, defaults without one), or ``(None, None)``."""
    if not _wants_merge(config, with_merge):
        return None, None
    return library.with_options(order=config.merge_settings.order), config.build_merge_model()


@float64
def segment(
    demo: Demonstration | pd.DataFrame,
    config: CSTConfig | str | Path,
    method: str = "online",
    seed: int | jax.Array | None = None,
    with_merge: bool | None = None,
    log_bias: np.ndarray | None = None,
    progress: ProgressFn | None = None,
    library: AbstractionLibrary | None = None,
    model=None,
) -> SkillChain:
    """Segment one demonstration into a skill chain.

    Args:
        demo: a :class:`~cst_bayes.Demonstration`, or a DataFrame read with the config's
            reward and motor columns.
        config: a :class:`~cst_bayes.CSTConfig` or the path of a TOML config; supplies the
            abstractions, the segment model, ``p = 1/k``, ``N``, ``M``, the resampler and the
            default seed; stored in the chain as a dict.
        method: ``"online"`` (Figure 4, particle filter) or ``"exact"`` (offline Viterbi).
        seed: an int seed or a PRNG key of the online detector (default ``config.seed``).
        with_merge: also give every segment ``merge_stats``, the statistics of the merge basis
            (Section 4; default: when the config has a ``[merge]`` table).
        log_bias: optional ``(T,)`` log alignment bias (end of Section 4), added to the log
            probability of a changepoint at each step.
        progress: optional callback with the number of steps processed (see
            :func:`run_detector`).
        library: the abstraction library, when already built (default
            ``config.build_library()``); the merge library is it with ``[merge] order``.
        model: the segment model, when already built (default ``config.build_model()``).

    The chain records the config resolved on this demonstration
    (:meth:`~cst_bayes.CSTConfig.resolved`): every default written out, and a noise prior
    that the config leaves to the data (``gamma = 0``) estimated from it.

    Returns:
        The :class:`~cst_bayes.SkillChain`: segments tiling ``[0, T)``, their abstractions, log
        evidence and statistics, and ``log_map`` in the convention of
        :mod:`cst_bayes.inference.score`.
    """
    _check_method(method)
    config = as_config(config)
    demo = config.demonstration(demo, "demonstration")
    config = resolve_auto(config, [demo]).resolved([demo], merge=_wants_merge(config, with_merge))
    library = config.build_library() if library is None else library
    model = config.build_model() if model is None else model
    merge_library, merge_model = _merge_builders(config, library, with_merge)
    data = with_log_bias(library.prepare(demo, model), log_bias, demo.name)
    merge_phi = None if merge_library is None else merge_library.features(demo)
    result = run_detector(model, data, config, method=method, key=seed, progress=progress)
    return chain_from_result(result, data, library, model, method, config, demo.name,
                             merge_phi, merge_model)


@float64
def segment_many(
    demos: Sequence[Demonstration | pd.DataFrame],
    config: CSTConfig | str | Path,
    method: str = "online",
    seed: int | None = None,
    with_merge: bool | None = None,
    keys: Sequence[int | jax.Array] | None = None,
    threads: int | None = None,
) -> list[SkillChain]:
    """Segment many demonstrations; the online method runs them in one vmapped call.

    The demonstrations are padded to a common length
    (:func:`cst_bayes.inference.data.stack_padded`); each gets its own PRNG key, split from
    ``seed`` (default ``config.seed``), or ``keys[i]`` (an int seed or a key) when ``keys`` is
    given: then demonstration ``i``'s chain equals ``segment(demos[i], config, seed=keys[i])``
    whatever else is in the batch (:mod:`cst_bayes.distributed` relies on it). The exact method
    runs them one by one. Both run in up to ``threads`` threads, one batch each (default
    :func:`cst_bayes.runtime.cores.available`; the results do not depend on it). A noise prior
    that the config leaves to the data is estimated once, pooled over ``demos`` (so the
    equality with :func:`segment` above needs a config that gives its noise prior).
    """
    _check_method(method)
    config = as_config(config)
    demos = [config.demonstration(d, f"demonstration-{i}") for i, d in enumerate(demos)]
    if not demos:
        raise DemonstrationError("segment_many: no demonstrations given")
    config = resolve_auto(config, demos).resolved(demos, merge=_wants_merge(config, with_merge))
    library, model = config.build_library(), config.build_model()
    merge_library, merge_model = _merge_builders(config, library, with_merge)
    datas = [library.prepare(d, model) for d in demos]
    if method == "exact":
        results = thread_map(lambda d: exact_map_segmentation(model, d, config.p), datas,
                             threads)
    else:
        if keys is None:
            keys = jax.random.split(as_key(config.seed if seed is None else seed), len(datas))
        elif len(keys) != len(datas):
            raise ConfigError(f"segment_many: {len(keys)} keys for {len(datas)} demonstrations")
        else:
            keys = jnp.stack([as_key(k) for k in keys])
        params = online_params(config)

        def run(group: list[int]) -> list:
            batch = online.online_map_segmentation_batch(
                model, stack_padded([datas[i] for i in group]), params,
                keys[group[0]:group[-1] + 1])
            return unstack(batch)

        # one batch per core, in threads (cst_bayes.runtime.cores): each demonstration's result is
        # the same whatever else is in its batch
        workers = available() if threads is None else int(threads)
        groups = split(list(range(len(datas))), workers)
        results = [r for part in thread_map(run, groups, workers) for r in part]
    return [
        chain_from_result(r, d, library, model, method, config, demo.name,
                          None if merge_library is None else merge_library.features(demo),
                          merge_model)
        for r, d, demo in zip(results, datas, demos, strict=True)
    ]
