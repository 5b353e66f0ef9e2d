"""Bayesian linear regression of the truncated return on the basis functions (Eqs. 12-15).

Parameterisation (Normal-Inverse-Gamma prior):

* noise: ``sigma^2 ~ InvGamma(v/2, u/2)``;
* weights: ``w | sigma^2 ~ N(0, sigma^2 * lambda^-1 * I)``. The config's ``delta`` is
  ``lambda``, the prior **precision**: ``D = lambda I`` in Eqs. 12 and 14. The paper's text calls
  ``sigma^2 * delta`` a variance, but the value its experiments use (``delta = 1e-4``) only makes
  sense as a precision: as a variance it pins every weight to zero and shatters a demonstration
  into many short segments. Its right size depends on the scale of the returns (returns of -1500
  need far larger weights than returns of -10): ``lambda`` should be small against
  ``(typical weight)^-2`` so that the prior does not shrink the fit;
* targets: ``R = Phi w + eps``, ``eps ~ N(0, sigma^2 I)``, where ``R_i`` is the discounted return
  from step ``i`` truncated at the segment's current end.

Integrating out ``w`` and ``sigma^2`` gives Eq. 12 in log form,

    log P = -n/2 log(pi) + m/2 log(lambda) - 1/2 log|A + lambda I|
            + v/2 log(u) - (n + v)/2 log(y + u) + log Gamma((n + v)/2) - log Gamma(v/2),

with ``A = sum Phi Phi^T`` (Eq. 13), ``b = sum R_i Phi_i`` and
``y = sum R_i^2 - b^T (A + lambda I)^-1 b`` (Eq. 14). The normaliser is
``|D|^(1/2) = lambda^(m/2)``; the printed ``delta^m`` is a typo. This is the density of a
multivariate Student-t with ``v`` degrees of freedom, location 0 and shape
``(u/v)(I + lambda^-1 Phi Phi^T)``, which the tests check against scipy.

The statistics carry ``P = (A + lambda I)^-1`` and ``log|A + lambda I|``, updated by the
Sherman-Morrison formula and the matrix determinant lemma, so a step costs O(m^2), not O(m^3).
With ``gamma = 0`` the target is the reward column itself: that is how the toolkit serves
ordinary changepoint problems (pass the signal as the "reward").
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any, NamedTuple

import jax.numpy as jnp
import jax.scipy.linalg as jsl
import jax.scipy.special as jsp
import numpy as np

from cst_bayes.errors import ConfigError
from cst_bayes.priors import ESTIMATED_BETA_V, noise_prior, robust_noise_variance
from cst_bayes.schema import Option
from cst_bayes.segment_model import SegmentModel, number_option

__all__ = ["BayesLinear", "BayesLinearStats", "WeightPosterior", "ridge_residual"]


def ridge_residual(phi: jnp.ndarray, targets: jnp.ndarray, delta: float):
    """``log|Phi^T Phi + delta I|`` and the ridge residual ``Y^T Y - B^T (Phi^T Phi + delta
    I)^-1 B`` (``B = Phi^T Y``), computed directly from the data: the reference the incremental
    statistics are tested against. ``targets`` is ``(n,)`` (a scalar residual) or ``(n, d)``
    (a ``(d, d)`` matrix)."""
    M = phi.T @ phi + delta * jnp.eye(phi.shape[1])
    B = phi.T @ targets
    _, logdet = jnp.linalg.slogdet(M)
    return logdet, targets.T @ targets - B.T @ jnp.linalg.solve(M, B)


class BayesLinearStats(NamedTuple):
    """Sufficient statistics of one segment (Figure 6), plus the running inverse.

    Attributes:
        A: ``(m, m)`` sum of Phi Phi^T.
        P: ``(m, m)`` (A + lambda I)^-1, kept by rank-one updates.
        logdet: log|A + lambda I|.
        b: ``(m,)`` sum of R_i Phi_i with R_i truncated at the current step.
        z: ``(m,)`` the discounted trace of features (Figure 6's z).
        tr1: sum of gamma^(2(t-i)) (Figure 6's tr1).
        tr2: sum of gamma^(t-i) R_i (Figure 6's tr2).
        sum_r2: sum of R_i^2.
    """

    A: jnp.ndarray
    P: jnp.ndarray
    logdet: jnp.ndarray
    b: jnp.ndarray
    z: jnp.ndarray
    tr1: jnp.ndarray
    tr2: jnp.ndarray
    sum_r2: jnp.ndarray


class WeightPosterior(NamedTuple):
    """Normal-Inverse-Gamma posterior of one segment's ``(w, sigma^2)``.

    ``sigma^2 ~ InvGamma(shape, scale)``; ``w | sigma^2 ~ N(mean, sigma^2 * cov)``.
    """

    mean: jnp.ndarray
    cov: jnp.ndarray
    shape: jnp.ndarray
    scale: jnp.ndarray



class BayesLinear(SegmentModel):
    """Bayesian linear regression segment model (the paper's Eq. 12).

    Args:
        delta: the weight prior precision lambda (> 0).
        u: inverse-gamma scale parameter (> 0); see :func:`cst_bayes.noise_prior`.
        v: inverse-gamma shape parameter (> 0).
        gamma: discount factor in [0, 1].

    >>> import jax.numpy as jnp
    >>> model = BayesLinear(delta=1e-2, u=1.0, v=2.0, gamma=1.0)
    >>> stats = model.stats_of(jnp.ones((4, 1)), -jnp.ones(4))
    >>> stats.b.tolist()  # returns -4, -3, -2, -1 regressed on a constant
    [-10.0]
    """

    def __init__(self, delta: float = 1e-4, u: float = 1.0, v: float = 1.0, gamma: float = 1.0):
        self.delta = number_option("bayes_linear", "delta", delta, 0.0)
        self.u = number_option("bayes_linear", "u", u, 0.0)
        self.v = number_option("bayes_linear", "v", v, 0.0)
        self.gamma = number_option("bayes_linear", "gamma", gamma, 0.0, 1.0, lo_open=False)

    options = (
        Option("delta", "float", "1e-4",
               "lambda, the precision of the weight prior: w | sigma^2 ~ N(0, sigma^2 / lambda "
               "I) (Eq. 12; read as a precision, see docs/paper.md). Choose it small against "
               "(typical weight)^-2. \"auto\" fits it on the data (see sigma2_v).",
               "> 0, or \"auto\""),
        Option("gamma", "float", "1.0",
               "The discount factor of the returns regressed (Figure 6). 0 regresses the reward "
               "column itself: a plain changepoint problem on that signal.", "in [0, 1]"),
        Option("sigma2_v", "float",
               "required when gamma > 0; with gamma = 0, estimated from the data",
               "The expected noise variance of the noise prior (footnote 4, read as a scaled "
               "inverse-chi^2 with beta_v degrees of freedom). Give it with beta_v, or give u "
               "and v instead. With gamma = 0 and no noise prior, sigma2_v is the robust "
               "estimate of cst_bayes.priors.robust_noise_variance (pooled over the "
               "demonstrations of the call) and beta_v is 1; the values used are written "
               "into the output's config. \"auto\" fits it (and any other option set to "
               "\"auto\") by maximising the marginal likelihood of the demonstrations "
               "(cst_bayes.fit_hyperparameters).", "> 0, or \"auto\""),
        Option("beta_v", "float", "required with sigma2_v",
               "The weight of the noise prior, in pseudo-observations: near 0 is flat (the "
               "paper: 1e-6), larger pins the noise variance near sigma2_v.",
               "> 0, or \"auto\""),
        Option("u", "float", "none",
               "Inverse-gamma scale of the noise prior, instead of sigma2_v and beta_v "
               "(u = beta_v * sigma2_v).", "> 0"),
        Option("v", "float", "none",
               "Inverse-gamma shape of the noise prior, with u (v = beta_v).", "> 0"),
    )
    OPTIONS = tuple(o.name for o in options)
    fittable = ("sigma2_v", "beta_v", "delta")
    statistics_options = ("delta",)
    """The fittable options the running statistics depend on (``P`` and ``log|A + lambda
    I|``); the noise prior enters only the closed form of Eq. 12."""

    def with_values(self, values: dict[str, Any]) -> BayesLinear:
        """A copy with ``sigma2_v``, ``beta_v`` (the noise prior, ``u = beta_v sigma2_v``,
        ``v = beta_v``) or ``delta`` replaced; the values may be tracers.

        >>> m = BayesLinear(delta=1.0, u=8.0, v=2.0).with_values({"sigma2_v": 3.0})
        >>> float(m.u), float(m.v), float(m.delta)
        (6.0, 2.0, 1.0)
        """
        out = self._copy_with(values)
        beta = values.get("beta_v", self.v)
        sigma2 = values.get("sigma2_v", self.u / self.v)
        out.u, out.v = beta * sigma2, beta
        out.delta = values.get("delta", self.delta)
        return out

    @classmethod
    def estimated_options(cls, table: dict[str, Any]) -> tuple[str, ...]:
        """``("sigma2_v", "beta_v")`` when ``gamma = 0`` and the table gives no noise prior."""
        given = any(k in table for k in ("sigma2_v", "beta_v", "u", "v"))
        return () if given or table.get("gamma", 1.0) != 0 else ("sigma2_v", "beta_v")

    @classmethod
    def complete_options(cls, table: dict[str, Any],
                         targets: Sequence[np.ndarray] | None) -> dict[str, Any]:
        """Every default written out; with ``gamma = 0`` and no noise prior, the noise prior
        estimated from ``targets`` (:func:`~cst_bayes.priors.robust_noise_variance`).

        Raises:
            ConfigError: no noise prior and ``gamma > 0`` (returns have no noise level to read
                off the data): the message says what to add.

        >>> BayesLinear.complete_options({"gamma": 0.0, "sigma2_v": 4.0, "beta_v": 1.0}, None)
        {'delta': 0.0001, 'gamma': 0.0, 'sigma2_v': 4.0, 'beta_v': 1.0}
        >>> BayesLinear.complete_options({"delta": 1.0}, None)
        Traceback (most recent call last):
        ...
        cst_bayes.errors.ConfigError: noise prior missing: give sigma2_v and beta_v (or u and v) \
in [cst] (gamma defaults to 1: returns are regressed); to segment the reward column as a plain \
signal set gamma = 0, and the noise prior is estimated from the data
        """
        out = {"delta": 1e-4, "gamma": 1.0, **table}
        if any(k in table for k in ("sigma2_v", "beta_v", "u", "v")):
            return out
        gamma = out["gamma"]
        if gamma != 0:
            raise ConfigError(
                "noise prior missing: give sigma2_v and beta_v (or u and v) in [cst]"
                + (f" (gamma = {gamma!r} regresses returns)" if "gamma" in table else
                   " (gamma defaults to 1: returns are regressed)")
                + "; to segment the reward column as a plain signal set gamma = 0, and the "
                "noise prior is estimated from the data")
        if targets is None:  # validation only: any valid prior
            return {**out, "sigma2_v": 1.0, "beta_v": ESTIMATED_BETA_V}
        return {**out, "sigma2_v": robust_noise_variance(targets), "beta_v": ESTIMATED_BETA_V}

    @classmethod
    def from_config(cls, table: dict[str, Any]) -> BayesLinear:
        """Build from ``delta``, ``gamma`` and exactly one of (``sigma2_v``, ``beta_v``), (u, v)."""
        unknown = sorted(set(table) - set(cls.OPTIONS))
        if unknown:
            raise ConfigError(
                f"unknown key(s) {unknown} for model 'bayes_linear'; valid: {sorted(cls.OPTIONS)}"
            )
        has_sb = [k for k in ("sigma2_v", "beta_v") if k in table]
        has_uv = [k for k in ("u", "v") if k in table]
        if has_sb and has_uv:
            raise ConfigError(
                f"give the noise prior either as (sigma2_v, beta_v) or as (u, v), not both "
                f"(found {has_sb + has_uv})"
            )
        if has_sb:
            if len(has_sb) != 2:
                missing = {"sigma2_v", "beta_v"} - set(has_sb)
                raise ConfigError(f"noise prior: {has_sb[0]} given without {missing.pop()}")
            u, v = noise_prior(table["sigma2_v"], table["beta_v"])
        elif has_uv:
            if len(has_uv) != 2:
                missing = {"u", "v"} - set(has_uv)
                raise ConfigError(f"noise prior: {has_uv[0]} given without {missing.pop()}")
            u, v = table["u"], table["v"]
        else:
            cls.complete_options(table, None)  # gamma > 0: raises, saying what to add
            raise ConfigError("noise prior missing: with gamma = 0 it is estimated from the "
                              "demonstrations when a config is resolved on them (segment and "
                              "build_tree do it); to build the model directly give sigma2_v "
                              "and beta_v (or u and v)")
        return cls(delta=table.get("delta", 1e-4), u=u, v=v, gamma=table.get("gamma", 1.0))

    def __repr__(self) -> str:
        return f"BayesLinear(delta={self.delta}, u={self.u}, v={self.v}, gamma={self.gamma})"

    # -- the protocol ------------------------------------------------------------------------
    def init(self, m: int) -> BayesLinearStats:
        eye = jnp.eye(m)
        zero = jnp.zeros(())
        return BayesLinearStats(
            A=jnp.zeros((m, m)),
            P=eye / self.delta,
            logdet=m * jnp.log(jnp.asarray(self.delta, dtype=float)),
            b=jnp.zeros(m),
            z=jnp.zeros(m),
            tr1=zero,
            tr2=zero,
            sum_r2=zero,
        )

    def update(self, stats: BayesLinearStats, phi_t: jnp.ndarray, r_t: jnp.ndarray):
        """One step of Figure 6 plus the rank-one update of ``P`` and ``log|A + lambda I|``."""
        g = self.gamma
        Pphi = stats.P @ phi_t
        denom = 1.0 + phi_t @ Pphi
        P = stats.P - jnp.outer(Pphi, Pphi) / denom
        P = 0.5 * (P + P.T)
        z = g * stats.z + phi_t
        tr1 = 1.0 + g * g * stats.tr1  # updated before use (Figure 6; docs/paper.md)
        sum_r2 = stats.sum_r2 + r_t * r_t * tr1 + 2.0 * g * r_t * stats.tr2
        tr2 = g * stats.tr2 + r_t * tr1
        return BayesLinearStats(
            A=stats.A + jnp.outer(phi_t, phi_t),
            P=P,
            logdet=stats.logdet + jnp.log(denom),
            b=stats.b + r_t * z,
            z=z,
            tr1=tr1,
            tr2=tr2,
            sum_r2=sum_r2,
        )

    def _log_evidence(self, m: int, logdet, y, n) -> jnp.ndarray:
        u, v = self.u, self.v
        y = jnp.maximum(y, 0.0)  # y >= 0 exactly; clip rounding error so log(y + u) is finite
        return (
            -0.5 * n * jnp.log(jnp.pi)
            + 0.5 * m * jnp.log(self.delta)
            - 0.5 * logdet
            + 0.5 * v * jnp.log(u)
            - 0.5 * (n + v) * jnp.log(y + u)
            + jsp.gammaln(0.5 * (n + v))
            - jsp.gammaln(0.5 * v)
        )

    def residual(self, stats: BayesLinearStats) -> jnp.ndarray:
        """Eq. 14: ``y = sum R^2 - b^T (A + lambda I)^-1 b``, computed stably.

        ``y`` is a small difference of large numbers (``sum R^2`` can exceed ``y`` by 10^5), so
        ``sum R^2 - b^T P b`` would amplify the rounding error of the running inverse ``P``.
        Instead ``y`` is evaluated as the quadratic ``sum R^2 - 2 b.x + x.(A + lambda I) x`` at
        ``x = P b``: it is minimised by the exact weights, so its error is second order in the
        error of ``x``, and ``A`` itself is an exact running sum. Cost: two O(m^2) products.
        """
        x = stats.P @ stats.b
        Mx = stats.A @ x + self.delta * x
        return stats.sum_r2 - 2.0 * stats.b @ x + x @ Mx

    def log_evidence(self, stats: BayesLinearStats, n) -> jnp.ndarray:
        """Eq. 12 in log form for a segment of ``n`` steps."""
        return self._log_evidence(stats.A.shape[-1], stats.logdet, self.residual(stats), n)

    def merge(self, a: BayesLinearStats, b: BayesLinearStats) -> BayesLinearStats:
        """Summed statistics of two segments (Section 4); ``P`` and ``logdet`` refactorised."""
        A = a.A + b.A
        eye = jnp.eye(A.shape[-1])
        L = jnp.linalg.cholesky(A + self.delta * eye)  # one factorisation gives P and logdet
        P = jsl.cho_solve((L, True), eye)
        zero = jnp.zeros_like(a.tr1)
        return BayesLinearStats(
            A=A,
            P=0.5 * (P + P.T),
            logdet=2.0 * jnp.sum(jnp.log(jnp.diag(L))),
            b=a.b + b.b,
            z=jnp.zeros_like(a.z),
            tr1=zero,
            tr2=zero,
            sum_r2=a.sum_r2 + b.sum_r2,
        )

    def log_evidence_separate(self, a: BayesLinearStats, b: BayesLinearStats, n_a, n_b):
        """Eq. 15: one noise variance, block-diagonal ``A``, stacked ``b`` (2m basis functions)."""
        return self.log_evidence_blocks([a, b], [n_a, n_b])

    def log_evidence_blocks(self, stats: Sequence[BayesLinearStats], ns: Sequence[Any]):
        """Eq. 15 for ``K`` groups: one noise variance, block-diagonal ``A``, stacked ``b``.

        The block basis ``diag(Phi_1, ..., Phi_K)`` has a block-diagonal ``A + lambda I``, so
        its log-determinant and the residual of Eq. 14 are sums over the groups: the evidence
        costs ``K`` small residuals instead of one over a ``K m``-square matrix (the engine's
        generic :func:`~cst_bayes.trees.evidence.block_diagonal_stats`, which the tests compare
        this with).
        """
        m = sum(s.A.shape[-1] for s in stats)
        y = sum(self.residual(s) for s in stats)
        logdet = sum(s.logdet for s in stats)
        return self._log_evidence(m, logdet, y, sum(ns))

    # -- oracles and posteriors --------------------------------------------------------------
    example_config = {"delta": 0.5, "u": 2.0, "v": 3.0, "gamma": 0.7}
    """Options :mod:`cst_bayes.testing` and ``cst-bayes check-plugin bayes_linear`` use."""

    def batch_stats(self, phi: jnp.ndarray, reward: jnp.ndarray) -> BayesLinearStats:
        """The statistics recomputed from a segment's data in one pass, without the running
        updates (a pure function): the oracle of :mod:`cst_bayes.testing`'s
        incremental-versus-batch property. ``phi`` ``(n, m)``, ``reward`` ``(n,)``."""
        phi, reward = jnp.asarray(phi), jnp.asarray(reward)
        n, m = phi.shape
        g = self.gamma
        age = jnp.arange(n - 1, -1, -1.0)  # t - i for i = 0..n-1, t = n - 1
        w = g**age
        R = jnp.triu(g ** jnp.maximum(age[:, None] - age[None, :], 0.0)) @ reward  # Eq. 13's R
        A = phi.T @ phi
        L = jnp.linalg.cholesky(A + self.delta * jnp.eye(m))
        return BayesLinearStats(A=A, P=jsl.cho_solve((L, True), jnp.eye(m)),
                                logdet=2.0 * jnp.sum(jnp.log(jnp.diag(L))), b=phi.T @ R,
                                z=w @ phi, tr1=jnp.sum(w * w), tr2=w @ R, sum_r2=R @ R)

    def direct_log_evidence(self, phi: jnp.ndarray, targets: jnp.ndarray) -> jnp.ndarray:
        """Eq. 12 recomputed from data in O(n m^2 + m^3): features ``(n, m)``, targets ``(n,)``."""
        phi = jnp.asarray(phi, jnp.float64)
        logdet, y = ridge_residual(phi, jnp.asarray(targets, jnp.float64), self.delta)
        return self._log_evidence(phi.shape[1], logdet, y, phi.shape[0])

    def weight_posterior(self, stats: BayesLinearStats, n) -> WeightPosterior:
        """The conjugate posterior of ``(w, sigma^2)`` given one segment's statistics."""
        return WeightPosterior(
            mean=self.value_weights(stats),
            cov=stats.P,
            shape=0.5 * (self.v + n),
            scale=0.5 * (self.u + jnp.maximum(self.residual(stats), 0.0)),
        )

    def value_weights(self, stats: BayesLinearStats) -> jnp.ndarray:
        """Posterior-mean weights ``(A + lambda I)^-1 b`` of the value-function fit (ridge least
        squares), with one step of iterative refinement against the exact ``A``."""
        A = stats.A + self.delta * jnp.eye(stats.A.shape[-1])
        x = stats.P @ stats.b
        return x + stats.P @ (stats.b - A @ x)
