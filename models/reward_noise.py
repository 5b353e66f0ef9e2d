"""Return regression with the noise in the rewards: the Discussion's length model (Section 8).

``bayes_linear`` (Eq. 12) treats a segment's returns truncated at its end,
``R_i = sum_{k=i}^{e-1} gamma^(k-i) r_k``, as ``R = Phi w + eps`` with independent noise of one
variance. Here the noise enters the rewards instead: ``R = Phi w + L eta``, ``eta ~ N(0, sigma^2
I)``, ``L_ik = gamma^(k-i)`` for ``k >= i``. The return's noise variance, ``sigma^2 (1 + gamma^2 +
... + gamma^(2(e-1-i)))``, then grows with the length of the remaining trajectory, and
neighbouring returns share most of their noise.

``L`` is unit upper triangular and ``L^-1`` bidiagonal, so with ``L^-1 R = r`` (the rewards)

    p(R | w, sigma^2) = N(r ; Psi w, sigma^2 I),  psi_i = phi_i - gamma phi_{i+1} (i < e-1),
                                                  psi_{e-1} = phi_{e-1}:

Eq. 12 with targets ``r_i`` and features ``psi_i``, under the same Normal-inverse-gamma prior.
The rows before the last are final once the next step's features are seen; the last row is
provisional. The statistics keep the final rows (``A``, ``P = (A + lambda I)^-1``, the
log-determinant, ``b``, ``sum r^2``, by rank-one updates as in ``bayes_linear``) and the last
step's ``(phi_t, r_t)``; the evidence adds that row on the fly (Sherman-Morrison and the
determinant lemma). A step costs ``O(m^2)``. With ``gamma = 0`` the model is ``bayes_linear``.

The union of two segments (merging, Section 4) is the union of their rows, each segment's last
row included: merging sums the statistics. Its options, prior and closed form are
``bayes_linear``'s (``docs/priors.md`` derives the model).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import NamedTuple

import jax.numpy as jnp

from cst_bayes.models.bayes_linear import BayesLinear, BayesLinearStats

__all__ = ["RewardNoise", "RewardNoiseStats"]


class RewardNoiseStats(NamedTuple):
    """The final rows' statistics and the provisional last row.

    Attributes:
        A: ``(m, m)`` sum of psi psi^T over the final rows.
        P: ``(m, m)`` (A + lambda I)^-1.
        logdet: log|A + lambda I|.
        b: ``(m,)`` sum of r psi over the final rows.
        sum_r2: sum of r^2 over the final rows.
        last_phi: ``(m,)`` the features of the last step (the provisional row), zeros if none.
        last_r: its reward (0 if none).
        started: 1.0 once the segment has a step, else 0.0.
    """

    A: jnp.ndarray
    P: jnp.ndarray
    logdet: jnp.ndarray
    b: jnp.ndarray
    sum_r2: jnp.ndarray
    last_phi: jnp.ndarray
    last_r: jnp.ndarray
    started: jnp.ndarray


def _add_row(A, P, logdet, b, sum_r2, psi, r):
    """One row added to the regression statistics (rank-one updates)."""
    Ppsi = P @ psi
    denom = 1.0 + psi @ Ppsi
    P = P - jnp.outer(Ppsi, Ppsi) / denom
    return (A + jnp.outer(psi, psi), 0.5 * (P + P.T), logdet + jnp.log(denom), b + r * psi,
            sum_r2 + r * r)


class RewardNoise(BayesLinear):
    """Eq. 12 on the rewards with differenced features: return noise that grows with the
    remaining length (the options of :class:`~cst_bayes.models.bayes_linear.BayesLinear`).

    >>> import jax.numpy as jnp, numpy as np
    >>> m = RewardNoise(delta=0.5, u=2.0, v=3.0, gamma=0.7)
    >>> phi, r = jnp.asarray(np.eye(3)[[0, 1, 2, 0]]), jnp.asarray([1.0, -2.0, 0.5, 3.0])
    >>> rows, targets = m.regression_rows(phi, r)
    >>> bool(jnp.isclose(m.log_evidence(m.stats_of(phi, r), 4),
    ...                  BayesLinear(delta=0.5, u=2.0, v=3.0, gamma=0.0)
    ...                  .direct_log_evidence(rows, targets)))
    True
    """

    def __repr__(self) -> str:
        return f"RewardNoise(delta={self.delta}, u={self.u}, v={self.v}, gamma={self.gamma})"

    def init(self, m: int) -> RewardNoiseStats:
        zero = jnp.zeros(())
        return RewardNoiseStats(A=jnp.zeros((m, m)), P=jnp.eye(m) / self.delta,
                                logdet=m * jnp.log(jnp.asarray(self.delta, dtype=float)),
                                b=jnp.zeros(m), sum_r2=zero, last_phi=jnp.zeros(m), last_r=zero,
                                started=zero)

    def update(self, stats: RewardNoiseStats, phi_t, r_t) -> RewardNoiseStats:
        """Commit the previous last row with ``psi = phi_prev - gamma phi_t``; ``phi_t`` becomes
        the provisional row. (An empty segment has no row to commit: a zero row, which
        changes nothing.)"""
        psi = stats.started * (stats.last_phi - self.gamma * phi_t)
        A, P, logdet, b, sum_r2 = _add_row(stats.A, stats.P, stats.logdet, stats.b,
                                           stats.sum_r2, psi, stats.last_r)
        return RewardNoiseStats(A=A, P=P, logdet=logdet, b=b, sum_r2=sum_r2,
                                last_phi=jnp.asarray(phi_t, stats.last_phi.dtype),
                                last_r=jnp.asarray(r_t, stats.last_r.dtype),
                                started=jnp.ones_like(stats.started))

    def _closed(self, stats: RewardNoiseStats) -> BayesLinearStats:
        """Every row, the provisional one committed with ``psi = phi_t``, as ``bayes_linear``
        statistics (the traces, unused by its evidence, zero)."""
        A, P, logdet, b, sum_r2 = _add_row(stats.A, stats.P, stats.logdet, stats.b,
                                           stats.sum_r2, stats.last_phi, stats.last_r)
        zero = jnp.zeros_like(sum_r2)
        return BayesLinearStats(A=A, P=P, logdet=logdet, b=b, z=jnp.zeros_like(b), tr1=zero,
                                tr2=zero, sum_r2=sum_r2)

    def log_evidence(self, stats: RewardNoiseStats, n) -> jnp.ndarray:
        """Eq. 12 over every row of an ``n``-step segment."""
        return BayesLinear.log_evidence(self, self._closed(stats), n)

    def _open(self, s: BayesLinearStats) -> RewardNoiseStats:
        m = s.b.shape[-1]
        zero = jnp.zeros_like(s.sum_r2)
        return RewardNoiseStats(A=s.A, P=s.P, logdet=s.logdet, b=s.b, sum_r2=s.sum_r2,
                                last_phi=jnp.zeros(m), last_r=zero, started=zero)

    def merge(self, a: RewardNoiseStats, b: RewardNoiseStats) -> RewardNoiseStats:
        """The union of both segments' rows (each with its last row final)."""
        return self._open(BayesLinear.merge(self, self._closed(a), self._closed(b)))

    def log_evidence_separate(self, a: RewardNoiseStats, b: RewardNoiseStats, n_a, n_b):
        """Eq. 15: one noise variance, each segment its own weights."""
        return self.log_evidence_blocks([a, b], [n_a, n_b])

    def log_evidence_blocks(self, stats: Sequence[RewardNoiseStats], ns):
        return BayesLinear.log_evidence_blocks(self, [self._closed(s) for s in stats], ns)

    # -- oracles and posteriors --------------------------------------------------------------
    example_config = {"delta": 0.5, "u": 2.0, "v": 3.0, "gamma": 0.7}

    def regression_rows(self, phi, reward):
        """The independent-noise regression a segment's data amount to: ``(Psi, r)``, the
        conformance kit's oracle of merging (``Psi`` ``(n, m)``)."""
        phi, reward = jnp.asarray(phi), jnp.asarray(reward)
        nxt = jnp.concatenate([phi[1:], jnp.zeros_like(phi[:1])])
        return phi - self.gamma * nxt, reward

    def rows_log_evidence(self, rows, targets) -> jnp.ndarray:
        """Eq. 12 of independent-noise rows, computed directly (the kit's oracle)."""
        return BayesLinear(delta=float(self.delta), u=float(self.u), v=float(self.v),
                           gamma=0.0).direct_log_evidence(rows, targets)

    def batch_stats(self, phi, reward) -> RewardNoiseStats:
        """The statistics recomputed from the data in one pass (the kit's oracle)."""
        phi, reward = jnp.asarray(phi), jnp.asarray(reward)
        m = phi.shape[1]
        psi = phi[:-1] - self.gamma * phi[1:]
        A = psi.T @ psi
        M = A + self.delta * jnp.eye(m)
        _, logdet = jnp.linalg.slogdet(M)
        return RewardNoiseStats(A=A, P=jnp.linalg.inv(M), logdet=logdet,
                                b=psi.T @ reward[:-1], sum_r2=reward[:-1] @ reward[:-1],
                                last_phi=phi[-1], last_r=reward[-1], started=jnp.ones(()))

    def direct_log_evidence(self, phi, targets) -> jnp.ndarray:
        """Eq. 12 recomputed from a segment's features ``(n, m)`` and rewards ``(n,)``."""
        return self.rows_log_evidence(*self.regression_rows(phi, targets))

    def weight_posterior(self, stats, n):
        return BayesLinear.weight_posterior(self, self._closed(stats), n)

    def value_weights(self, stats) -> jnp.ndarray:
        return BayesLinear.value_weights(self, self._closed(stats))

    def residual(self, stats) -> jnp.ndarray:
        s = self._closed(stats) if isinstance(stats, RewardNoiseStats) else stats
        return BayesLinear.residual(self, s)
