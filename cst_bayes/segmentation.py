"""Segmenting demonstrations into skill chains: the high-level API (the paper's Section 3).

:func:`segment` takes a demonstration, an abstraction library and a segment model, runs one of
the MAP detectors over the library's features (the online particle filter of Figure 4 or the
exact offline Viterbi, Eqs. 10-11) and returns a :class:`~cst_bayes.SkillChain` whose segments
carry their log evidence (Eq. 12) and sufficient statistics, computed in one scan over the
features already prepared (the demonstration is not re-read). :func:`segment_demo` builds
everything from a :class:`~cst_bayes.CSTConfig`; :func:`segment_many` segments a batch of
demonstrations in one vmapped call of the online detector.

Example: the paper's Figure 5 (a point robot goes through a door, to a key, then to a lock).

>>> from cst_bayes import synthetic
>>> frame, truth = synthetic.point_robot(seed=0)
>>> config = synthetic.example_config()
>>> chain = segment_demo(config.demonstration(frame, "fig5"), config, method="exact")
>>> chain.abstractions
['door', 'key', 'lock']
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import jax
import jax.numpy as jnp
import numpy as np
import pandas as pd

from cst_bayes.abstraction import AbstractionLibrary, SegmentationData
from cst_bayes.chain import Segment, SkillChain
from cst_bayes.config import CSTConfig
from cst_bayes.demonstration import Demonstration
from cst_bayes.errors import ConfigError, CSTError, DemonstrationError
from cst_bayes.inference import exact, online
from cst_bayes.inference.evidence import segment_stats
from cst_bayes.inference.result import MapSegmentation, decode, unstack

__all__ = ["METHODS", "segment", "segment_demo", "segment_many", "chain_from_result",
           "detect"]

METHODS = ("online", "exact")

ProgressFn = Callable[[int], None]
"""Called with the number of steps just processed (e.g. ``tqdm.update``)."""


def _check_method(method: str) -> None:
    if method not in METHODS:
        raise ConfigError(f"unknown segmentation method {method!r}; valid: {list(METHODS)}")


def _key(key, config: CSTConfig) -> jax.Array:
    if key is None:
        key = config.seed
    if isinstance(key, int | np.integer):
        return jax.random.key(int(key))
    return key


def _with_bias(data: SegmentationData, log_bias, name: str) -> SegmentationData:
    if log_bias is None:
        return data
    bias = np.asarray(log_bias, dtype=float)
    T = data.phi.shape[0]
    if bias.shape != (T,):
        raise DemonstrationError(f"{name}: log_bias must have shape ({T},), got {bias.shape}")
    if np.isnan(bias).any() or np.isposinf(bias).any():
        raise DemonstrationError(f"{name}: log_bias must be finite or -inf (no NaN, no +inf)")
    return data._replace(log_bias=jnp.asarray(bias))


def _stream(model, data: SegmentationData, params: online.OnlineParams, key,
            progress: ProgressFn, chunk: int) -> MapSegmentation:
    """The online detector fed in chunks of ``chunk`` steps (the last one padded, so one
    compiled step serves every chunk), reporting progress after each."""
    T, Q, m = data.phi.shape
    state = online.init(model, m, Q, params, key)
    pad = (-T) % chunk
    if pad:
        padded = online.prepare_many([data], length=T + pad)
        data = jax.tree.map(lambda x: x[0], padded)
    for lo in range(0, T, chunk):
        piece = jax.tree.map(lambda x, lo=lo: x[lo:lo + chunk], data)
        state = online.step(model, params, state, piece)
        progress(min(chunk, T - lo))
    return online.finalize(state)


def detect(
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
        result = exact.segment(model, data, config.p)
        if progress is not None:
            progress(T)
        return result
    params = online.OnlineParams.from_config(config)
    key = _key(key, config)
    if progress is None:
        return online.segment(model, data, params, key)
    return _stream(model, data, params, key, progress, int(chunk))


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
    return SkillChain(segments, log_map, method,
                      config=None if config is None else config.to_dict(), demo=demo_name)


def _merge_features(demo: Demonstration, library: AbstractionLibrary, merge_library,
                    merge_model):
    if merge_library is None and merge_model is None:
        return None
    if merge_library is None or merge_model is None:
        raise ConfigError("give both merge_library and merge_model, or neither")
    if merge_library.names != library.names:
        raise ConfigError(
            f"the merge library's abstractions {list(merge_library.names)} must be those of the "
            f"segmentation library {list(library.names)}, in the same order"
        )
    return merge_library.features(demo)


def segment(
    demo: Demonstration,
    library: AbstractionLibrary,
    model,
    config: CSTConfig,
    method: str = "online",
    key=None,
    merge_library: AbstractionLibrary | None = None,
    merge_model=None,
    log_bias: np.ndarray | None = None,
    progress: ProgressFn | None = None,
) -> SkillChain:
    """Segment one demonstration into a skill chain.

    Args:
        demo: the demonstration.
        library: the abstraction library (the candidate models Q).
        model: the segment model (:meth:`CSTConfig.build_model`).
        config: supplies ``p = 1/k``, ``N``, ``M``, the resampler and the default seed; stored
            in the chain as a dict.
        method: ``"online"`` (Figure 4) or ``"exact"`` (offline Viterbi).
        key: PRNG key or int seed of the online detector (default ``config.seed``).
        merge_library: the library over the merge basis (:meth:`CSTConfig.build_merge_library`);
            with ``merge_model``, every segment also gets ``merge_stats`` (Section 4).
        merge_model: the merge model (:meth:`CSTConfig.build_merge_model`).
        log_bias: optional ``(T,)`` log alignment bias (end of Section 4), added to the log
            probability of a changepoint at each step.
        progress: optional callback with the number of steps processed (see :func:`detect`).

    Returns:
        The :class:`~cst_bayes.SkillChain`: segments tiling ``[0, T)``, their abstractions, log
        evidence and statistics, and ``log_map`` in the convention of
        :mod:`cst_bayes.inference.score`.
    """
    _check_method(method)
    data = _with_bias(library.prepare(demo), log_bias, demo.name)
    merge_phi = _merge_features(demo, library, merge_library, merge_model)
    result = detect(model, data, config, method=method, key=key, progress=progress)
    return chain_from_result(result, data, library, model, method, config, demo.name,
                             merge_phi, merge_model)


def _as_demo(demo: Demonstration | pd.DataFrame, config: CSTConfig, name: str):
    if isinstance(demo, Demonstration):
        return demo
    if isinstance(demo, pd.DataFrame):
        return config.demonstration(demo, name)
    raise DemonstrationError(f"expected a Demonstration or a DataFrame, got {type(demo)}")


def _builders(config: CSTConfig, with_merge: bool | None):
    library, model = config.build_library(), config.build_model()
    with_merge = config.merge is not None if with_merge is None else with_merge
    if with_merge:
        return library, model, config.build_merge_library(), config.build_merge_model()
    return library, model, None, None


def segment_demo(
    demo: Demonstration | pd.DataFrame,
    config: CSTConfig,
    method: str = "online",
    seed: int | None = None,
    with_merge: bool | None = None,
    log_bias: np.ndarray | None = None,
    progress: ProgressFn | None = None,
) -> SkillChain:
    """Segment one demonstration with everything built from ``config``.

    Args:
        demo: a :class:`~cst_bayes.Demonstration`, or a DataFrame read with the config's
            reward and motor columns.
        config: the configuration.
        method: ``"online"`` or ``"exact"``.
        seed: the online detector's seed (default ``config.seed``).
        with_merge: compute merge statistics (default: when the config has a ``[merge]``).
        log_bias: optional ``(T,)`` log alignment bias.
        progress: optional progress callback (see :func:`detect`).
    """
    demo = _as_demo(demo, config, "demonstration")
    library, model, merge_library, merge_model = _builders(config, with_merge)
    return segment(demo, library, model, config, method=method, key=seed,
                   merge_library=merge_library, merge_model=merge_model, log_bias=log_bias,
                   progress=progress)


def segment_many(
    demos: Sequence[Demonstration | pd.DataFrame],
    config: CSTConfig,
    method: str = "online",
    seed: int | None = None,
    with_merge: bool | None = None,
) -> list[SkillChain]:
    """Segment many demonstrations; the online method runs them in one vmapped call.

    The demonstrations are padded to a common length
    (:func:`cst_bayes.inference.online.prepare_many`); each gets its own PRNG key, split from
    ``seed`` (default ``config.seed``). The exact method runs them one by one.
    """
    _check_method(method)
    demos = [_as_demo(d, config, f"demonstration-{i}") for i, d in enumerate(demos)]
    if not demos:
        raise DemonstrationError("segment_many: no demonstrations given")
    library, model, merge_library, merge_model = _builders(config, with_merge)
    datas = [library.prepare(d) for d in demos]
    if method == "exact":
        results = [exact.segment(model, d, config.p) for d in datas]
    else:
        params = online.OnlineParams.from_config(config)
        keys = jax.random.split(_key(seed, config), len(datas))
        batch = online.segment_many(model, online.prepare_many(datas), params, keys)
        results = unstack(batch)
    return [
        chain_from_result(r, d, library, model, method, config, demo.name,
                          _merge_features(demo, library, merge_library, merge_model), merge_model)
        for r, d, demo in zip(results, datas, demos, strict=True)
    ]
