"""The exact posterior over segmentations of one demonstration, as a user-facing result.

:class:`SegmentationPosterior` wraps the recursions of :mod:`cst_bayes.inference.posterior`
(same model, hyperparameters and conventions as the detectors; see that module for the
equations): the log evidence, ``P(changepoint at t | data)``, the law of the number of segments,
``P(abstraction of the segment covering t | data)``, exact samples and the MAP segmentation, with
``to_dataframe()``; its figure is :func:`cst_bayes.plotting.plot_posterior`.
:func:`online_filter` streams the filtering distribution of the last changepoint (exactly, or
with a particle filter).

Example: a mean jump at step 5 of a ten-step signal (``gamma = 0`` regresses the signal itself).

>>> import jax, jax.numpy as jnp
>>> from cst_bayes.inference.data import SegmentationData
>>> from cst_bayes.models.bayes_linear import BayesLinear
>>> y = jnp.array([0.1, -0.2, 0.0, 0.2, -0.1, 5.1, 4.9, 5.0, 5.2, 4.8])
>>> data = SegmentationData(jnp.ones((10, 1, 1)), y, jnp.ones((10, 1), bool),
...                         jnp.zeros(10, bool), jnp.ones(10, bool), jnp.zeros(10))
>>> post = SegmentationPosterior.compute(data, BayesLinear(0.01, 0.1, 1.0, 0.0), p=0.1)
>>> post.map_segments
[(0, 5, 'q0'), (5, 10, 'q0')]
>>> round(float(post.num_segments.loc[2]), 3)
0.964
>>> draws = post.sample(jax.random.key(0), 100)
>>> int(draws.changepoints[:, 5].sum())
100
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
import pandas as pd

from cst_bayes.errors import ConfigError, DemonstrationError
from cst_bayes.inference import posterior as _post
from cst_bayes.inference.data import SegmentationData, as_key
from cst_bayes.inference.result import decode
from cst_bayes.inference.score import segmentation_log_map
from cst_bayes.runtime.precision import float64
from cst_bayes.segmentation.chain import SkillChain

__all__ = ["SegmentationPosterior", "online_filter", "check_inputs"]


def check_inputs(data: SegmentationData, p: float) -> None:
    """Reject padded data and a bad ``p`` with a message naming the fix."""
    if not (isinstance(p, int | float) and 0.0 < float(p) <= 1.0):
        raise ConfigError(f"p must be in (0, 1] (p = 1/expected_length), got {p!r}")
    valid = np.asarray(data.valid)
    if not valid.all():
        raise DemonstrationError(
            f"the exact posterior takes one unpadded demonstration; valid is False at step "
            f"{int(np.flatnonzero(~valid)[0])} (slice the padding off first)"
        )
    if data.phi.shape[0] < 1:
        raise DemonstrationError("the demonstration has no steps")


@dataclasses.dataclass(frozen=True)
class SegmentationPosterior:
    """The exact posterior over segmentations and abstraction labels of one demonstration.

    Build it with :meth:`compute` (arrays) or :meth:`from_config` (a config and a
    demonstration).

    Attributes:
        log_evidence: log p(returns) under the model: the log-sum-exp of ``log_map`` over every
            segmentation (:mod:`cst_bayes.inference.score`; no Figure 4 ``1/|Q|``).
        changepoint_prob: ``(T,)`` ``P(a segment starts at t | data)``; 1 at ``t = 0``.
        label_prob: ``(T, Q)`` ``P(the segment covering t has abstraction q | data)``.
        num_segments: ``P(K = k | data)`` as a Series indexed by ``k`` (a window of counts when
            ``T >= 128``; see :mod:`cst_bayes.inference.posterior`).
        num_segments_mean: exact ``E[K | data]``.
        num_segments_var: exact ``Var[K | data]``.
        map_segments: the MAP segmentation ``[(start, end, abstraction name), ...]`` (the exact
            Viterbi's, computed in the same forward scan).
        map_log: its ``log_map``.
        abstractions: the abstraction names, in library order.
        signal: ``(T,)`` the rewards (or the signal, with gamma = 0), for plots.
        arrays: the :class:`~cst_bayes.inference.posterior.PosteriorArrays`.
        data, model, p: what it was computed from (used by :meth:`sample`).
    """

    log_evidence: float
    changepoint_prob: np.ndarray
    label_prob: np.ndarray
    num_segments: pd.Series
    num_segments_mean: float
    num_segments_var: float
    map_segments: list[tuple[int, int, str]]
    map_log: float
    abstractions: tuple[str, ...]
    signal: np.ndarray
    arrays: Any = dataclasses.field(repr=False)
    data: SegmentationData = dataclasses.field(repr=False)
    model: Any = dataclasses.field(repr=False)
    p: float = dataclasses.field(repr=False)

    @classmethod
    @float64
    def compute(
        cls, data: SegmentationData, model, p: float, names: Sequence[str] | None = None,
        count_window: int | None = None, block_size: int | None = None,
    ) -> SegmentationPosterior:
        """Run the forward and backward recursions.

        Args:
            data: from :meth:`~cst_bayes.AbstractionLibrary.prepare` (unpadded).
            model: the segment model (reuse one object to reuse compiled code).
            p: ``1/k``.
            names: abstraction names (default ``q0, q1, ...``).
            count_window: counts covered by :attr:`num_segments` (default: all up to T = 127,
                else 128 around the mean).
            block_size: starts per backward block (memory ``O(block_size * T * |Q|)``).
        """
        check_inputs(data, p)
        T, Q = data.phi.shape[:2]
        names = tuple(names) if names is not None else tuple(f"q{i}" for i in range(Q))
        if len(names) != Q:
            raise ConfigError(f"names has {len(names)} entries, the data has {Q} abstractions")
        arrays = _post.posterior_arrays(data, model, float(p), count_window, block_size)
        arrays = jax.tree.map(np.asarray, arrays)
        if not np.isfinite(arrays.log_evidence):
            raise DemonstrationError(
                "no segmentation is feasible under the motor rule (every path scores -inf): "
                "check the abstractions' motor modes against the demonstration's"
            )
        mapseg = jax.tree.map(np.asarray, _post.viterbi_from_forward(arrays.forward))
        segs = [(s, e, names[q]) for s, e, q in decode(mapseg)]
        ks = int(arrays.count_offset) + np.arange(arrays.count_prob.shape[0])
        counts = pd.Series(arrays.count_prob, index=pd.Index(ks, name="num_segments"),
                           name="probability")
        return cls(
            log_evidence=float(arrays.log_evidence),
            changepoint_prob=arrays.changepoint_prob,
            label_prob=arrays.label_prob,
            num_segments=counts[counts.index >= 1],
            num_segments_mean=float(arrays.count_mean),
            num_segments_var=float(arrays.count_var),
            map_segments=segs,
            map_log=float(mapseg.log_map),
            abstractions=names,
            signal=np.asarray(data.reward),
            arrays=arrays,
            data=data,
            model=model,
            p=float(p),
        )

    @classmethod
    @float64
    def from_config(cls, config, demo, **kw) -> SegmentationPosterior:
        """The posterior of ``demo`` under a :class:`~cst_bayes.CSTConfig`'s model and library."""
        library, model = config.build_library(), config.build_model()
        data = library.prepare(demo, model)
        return cls.compute(data, model, config.p, names=library.names, **kw)

    # -- derived -----------------------------------------------------------------------------
    @property
    def num_steps(self) -> int:
        return int(self.changepoint_prob.shape[0])

    @property
    def map_chain(self) -> SkillChain:
        """The MAP segmentation as a :class:`~cst_bayes.SkillChain` (no statistics)."""
        return SkillChain.from_labels([s for s, _, _ in self.map_segments],
                                      [q for _, _, q in self.map_segments], self.num_steps,
                                      log_map=self.map_log, method="posterior-map")

    @float64
    def log_posterior(self, segments: Sequence[tuple[int, int, Any]]) -> float:
        """``log P(segmentation, labels | data)`` for ``[(start, end, q or name), ...]``."""
        segs = [(int(s), int(e), self._index(q)) for s, e, q in segments]
        return float(segmentation_log_map(self.data, self.model, self.p, segs)) - self.log_evidence

    def _index(self, q) -> int:
        if isinstance(q, str):
            if q not in self.abstractions:
                raise ConfigError(f"no abstraction named {q!r}; have {list(self.abstractions)}")
            return self.abstractions.index(q)
        return int(q)

    @float64
    def sample(self, key: jax.Array, num_samples: int) -> _post.SegmentationSamples:
        """Exact posterior draws (explicit PRNG key): see
        :class:`~cst_bayes.inference.posterior.sampling.SegmentationSamples`."""
        if not (isinstance(num_samples, int | np.integer) and num_samples >= 1):
            raise ConfigError(f"num_samples must be a positive integer, got {num_samples!r}")
        return _post.sample_segmentations(key, self.data, self.model, self.p,
                                          jnp.asarray(self.arrays.log_backward), int(num_samples))

    @float64
    def filtering(self) -> pd.DataFrame:
        """The exact online filtering summaries of every step (from the forward pass)."""
        fw = self.arrays.forward
        out = pd.DataFrame({
            "step": np.arange(self.num_steps),
            "log_evidence": fw.log_evidence_prefix,
            "changepoint_prob": fw.filter_changepoint,
            "run_length": fw.filter_run_length,
        })
        for i, name in enumerate(self.abstractions):
            out[f"p_{name}"] = fw.filter_labels[:, i]
        return out

    def to_dataframe(self) -> pd.DataFrame:
        """One row per step: signal, changepoint probability, label probabilities, MAP label."""
        out = pd.DataFrame({"step": np.arange(self.num_steps), "signal": self.signal,
                            "changepoint_prob": self.changepoint_prob})
        for i, name in enumerate(self.abstractions):
            out[f"p_{name}"] = self.label_prob[:, i]
        lab = np.empty(self.num_steps, dtype=object)
        for s, e, q in self.map_segments:
            lab[s:e] = q
        out["map_abstraction"] = lab
        out["map_changepoint"] = np.isin(out["step"], [s for s, _, _ in self.map_segments])
        return out

    def __repr__(self) -> str:
        return (f"SegmentationPosterior(T={self.num_steps}, log_evidence={self.log_evidence:.3f}, "
                f"E[K]={self.num_segments_mean:.2f}, map={len(self.map_segments)} segments)")


@float64
def online_filter(
    data: SegmentationData, model, p: float, key: jax.Array | int = 0,
    max_particles: int | None = None, resample_to: int | None = None,
    names: Sequence[str] | None = None,
) -> pd.DataFrame:
    """The online filtering distribution of the last changepoint (Fearnhead and Liu 2007).

    Args:
        data: the demonstration's arrays (unpadded).
        model: the segment model.
        p: ``1/k``.
        key: PRNG key (or int seed) of the resampler.
        max_particles: ``N``: keep at most ``N`` candidate changepoints (Stratified Optimal
            Resampling down to ``resample_to``); ``None`` for the exact filter.
        resample_to: ``M < N``.
        names: abstraction names for the label columns.

    Returns:
        One row per step ``t``: ``log_evidence`` (of the data up to ``t``), ``changepoint_prob``
        (a segment starts at ``t``, given the data so far), ``run_length`` (expected length of
        the current segment), ``num_particles`` and ``p_<abstraction>``.
    """
    check_inputs(data, p)
    if max_particles is not None:
        if not (isinstance(max_particles, int) and isinstance(resample_to, int)
                and 1 <= resample_to < max_particles):
            raise ConfigError(
                f"need integers 1 <= resample_to < max_particles, got resample_to="
                f"{resample_to!r}, max_particles={max_particles!r}"
            )
    key = as_key(key)
    out = _post.filter_scan(data, model, float(p), key, max_particles, resample_to)
    Q = data.phi.shape[1]
    names = tuple(names) if names is not None else tuple(f"q{i}" for i in range(Q))
    frame = pd.DataFrame({
        "step": np.arange(data.phi.shape[0]),
        "log_evidence": np.asarray(out.log_evidence),
        "changepoint_prob": np.asarray(out.changepoint_prob),
        "run_length": np.asarray(out.run_length),
        "num_particles": np.asarray(out.num_particles),
    })
    for i, name in enumerate(names):
        frame[f"p_{name}"] = np.asarray(out.label_prob)[:, i]
    return frame
