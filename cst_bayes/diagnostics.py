"""How much the online detector's pruning costs, measured against the exact posterior.

* :func:`pruning_gap`: for each particle budget ``N`` (and resampling seed), the gap
  ``log_map(exact MAP) - log_map(online MAP) >= 0`` in the convention of
  :mod:`cst_bayes.inference.score`, whether the two segmentations agree, and the posterior mass
  of the online MAP segmentation. The gap is zero once ``N`` keeps every changepoint the exact
  Viterbi needs; it is the price of the particle filter's linear time.
* :func:`segmentation_mass`: ``P(segmentation and labels | data)`` and ``P(changepoints | data)``
  (labels summed out) of a given segmentation, from the exact log evidence.

Example: a mean jump at step 30; with 4 particles (resampled to 2) the online MAP may or may not
find it, with 20 it does.

>>> import jax.numpy as jnp, numpy as np
>>> from cst_bayes.inference.data import SegmentationData
>>> from cst_bayes.models.bayes_linear import BayesLinear
>>> T = 60
>>> y = np.where(np.arange(T) < 30, 0.0, 5.0) + np.random.default_rng(0).normal(0, 0.3, T)
>>> data = SegmentationData(jnp.ones((T, 1, 1)), jnp.asarray(y), jnp.ones((T, 1), bool),
...                         jnp.zeros(T, bool), jnp.ones(T, bool), jnp.zeros(T))
>>> model = BayesLinear(delta=0.01, u=0.1, v=1.0, gamma=0.0)
>>> gaps = pruning_gap(data, model, p=1 / 50, particles=[20], seeds=[0])
>>> float(gaps["gap"].iloc[0]), bool(gaps["exact_match"].iloc[0])
(0.0, True)
"""

from __future__ import annotations

from collections.abc import Sequence

import jax
import jax.numpy as jnp
import numpy as np
import pandas as pd

from cst_bayes.errors import ConfigError
from cst_bayes.inference import exact, online
from cst_bayes.inference.data import SegmentationData
from cst_bayes.inference.evidence import stacked_log_evidence, stacked_segment_stats
from cst_bayes.inference.posterior import posterior_arrays
from cst_bayes.inference.result import decode
from cst_bayes.inference.score import log_g, log_survival, segmentation_log_map
from cst_bayes.runtime.precision import float64

__all__ = ["pruning_gap", "segmentation_mass"]


@float64
def segmentation_mass(
    data: SegmentationData, model, p: float, segments: Sequence[tuple[int, int, int]],
    log_evidence: float | None = None,
) -> tuple[float, float]:
    """Posterior mass of one segmentation, with and without its labels.

    Args:
        data: the demonstration's arrays (unpadded).
        model: the segment model.
        p: ``1/k``.
        segments: ``[(start, end, q), ...]`` tiling the demonstration.
        log_evidence: ``log p(data)`` if already known (else the exact posterior computes it).

    Returns:
        ``(P(segments and labels | data), P(these changepoints, any labels | data))``.
    """
    if log_evidence is None:
        log_evidence = float(posterior_arrays(data, model, float(p)).log_evidence)
    labelled = segmentation_log_map(data, model, float(p), list(segments)) - log_evidence
    T, Q = data.phi.shape[:2]
    allowed = np.asarray(data.allowed)
    lengths = jnp.asarray([e - s for s, e, _ in segments], dtype=data.phi.dtype)
    per_q = []
    for q in range(Q):
        relabelled = [(s, e, q) for s, e, _ in segments]
        stats = stacked_segment_stats(model, data.phi, data.reward, relabelled)
        ev = np.asarray(stacked_log_evidence(model, stats, lengths))
        ok = np.array([allowed[s:e, q].all() for s, e, _ in segments])
        per_q.append(np.where(ok, ev, -np.inf))
    per_seg = np.logaddexp.reduce(np.stack(per_q), axis=0) - np.log(Q)
    forced = set(np.flatnonzero(np.asarray(data.forced)).tolist())
    if not forced <= {s for s, _, _ in segments}:
        return 0.0, 0.0
    total = float(per_seg.sum())
    for i, (s, e, _) in enumerate(segments):
        n = e - s
        if i + 1 < len(segments):
            total += float(log_g(n, p)) + float(data.log_bias[e])
        else:
            total += float(log_survival(n, p))
    return float(np.exp(labelled)), float(np.exp(total - log_evidence))


@float64
def pruning_gap(
    data: SegmentationData, model, p: float, particles: Sequence[int],
    resample_ratio: float = 0.5, seeds: Sequence[int] = (0, 1, 2),
    resampler: str = "stratified_optimal",
) -> pd.DataFrame:
    """The cost of pruning: online MAP against exact MAP for each particle budget.

    Args:
        data: the demonstration's arrays (unpadded).
        model: the segment model (reuse one object across calls to reuse compiled code).
        p: ``1/k``.
        particles: the budgets ``N`` to try (each ``>= 2``).
        resample_ratio: ``M = max(1, round(resample_ratio * N))`` survivors per resampling.
        seeds: resampler seeds, one online run per (N, seed).
        resampler: the name of an entry of the ``cst_bayes.resamplers`` group.

    Returns:
        One row per (N, seed): ``N``, ``M``, ``seed``, ``online_log_map``, ``exact_log_map``,
        ``gap`` (``>= 0``; 0 means the online MAP is the exact one), ``exact_match`` (same
        segmentation and labels), ``online_mass`` (its posterior probability with labels) and
        ``online_mass_unlabelled`` (of its changepoints alone); ``exact_mass`` repeats the
        exact MAP's posterior probability.
    """
    if not 0.0 < resample_ratio < 1.0:
        raise ConfigError(f"resample_ratio must be in (0, 1), got {resample_ratio!r}")
    post = posterior_arrays(data, model, float(p))
    log_z = float(post.log_evidence)
    best = exact.exact_map_segmentation(data=data, model=model, p=float(p))
    best_segs = decode(best)
    exact_log_map = float(best.log_map)
    rows = []
    for N in particles:
        N = int(N)
        M = max(1, min(N - 1, int(round(resample_ratio * N))))
        params = online.OnlineParams(p=float(p), max_particles=N, resample_to=M,
                                     resampler=resampler)
        for seed in seeds:
            found = online.online_map_segmentation(model, data, params, jax.random.key(int(seed)))
            segs = decode(found)
            mass, mass_unl = segmentation_mass(data, model, p, segs, log_z)
            rows.append({
                "N": N, "M": M, "seed": int(seed), "online_log_map": float(found.log_map),
                "exact_log_map": exact_log_map,
                "gap": max(0.0, exact_log_map - float(found.log_map)),
                "exact_match": segs == best_segs,
                "online_mass": mass, "online_mass_unlabelled": mass_unl,
                "exact_mass": float(np.exp(exact_log_map - log_z)),
            })
    return pd.DataFrame(rows)
