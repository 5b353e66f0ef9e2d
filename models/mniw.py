"""Bayesian multivariate linear regression (matrix-normal inverse-Wishart): vector targets.

The paper segments by value: the return is regressed on each abstraction's features (Eq. 12).
Segmenting by *policy* regresses the actions (or any ``d`` columns) on the features instead,
which needs vector targets. This model is Eq. 12 with a ``d``-column target matrix:

* targets: ``Y = Phi W + E`` with ``Y`` ``(n, d)``, ``W`` ``(m, d)``, rows of ``E`` i.i.d.
  ``N(0, Sigma)``. With ``gamma > 0`` row ``i`` of ``Y`` is the discounted sum of the target
  columns from step ``i`` to the segment's current end, exactly as ``bayes_linear`` treats the
  reward (``gamma = 0``, the default here, regresses the columns themselves: a policy);
* weights: ``W | Sigma ~ MN(0, lambda^-1 I_m, Sigma)`` (``delta`` is ``lambda``, a precision,
  as for ``bayes_linear``);
* noise: ``Sigma ~ IW(psi I_d, nu)`` (``nu > d - 1``).

Integrating out ``W`` and ``Sigma`` gives the matrix-t density (Gupta and Nagar 2000, 4.2;
Minka's "Bayesian linear regression" note), in log form

    log P = -n d/2 log(pi) + d/2 (m log(lambda) - log|A + lambda I|) + nu d/2 log(psi)
            - (nu + n)/2 log|psi I + S| + log Gamma_d((nu + n)/2) - log Gamma_d(nu/2),

with ``A = Phi^T Phi``, ``B = Phi^T Y`` and ``S = Y^T Y - B^T (A + lambda I)^-1 B``. For
``d = 1`` this is Eq. 12 with ``v = nu``, ``u = psi`` (``IW(psi, nu)`` on a scalar is
``InvGamma(nu/2, psi/2)``); the tests check it against ``bayes_linear`` and, for ``d >= 2``,
against the product of the sequential multivariate Student-t predictives of the rows.

Cost: an update is O(m^2 + m d + d^2) (Sherman-Morrison on ``P = (A + lambda I)^-1``, the
determinant lemma on ``log|A + lambda I|``, a rank-one ``B`` and a rank-two ``Y^T Y`` update);
an evidence is O(m^2 d + m d^2 + d^3) (``S`` and its eigenvalues).

Choices the paper leaves open: ``gamma`` defaults to 0 (a policy is regressed on the
state, not a return); ``targets``, ``nu`` and ``psi`` must be given (the noise scale must match
the data's, as ``bayes_linear`` requires its noise prior); the evidence clips the eigenvalues
of ``S`` (positive semi-definite exactly) at zero against rounding, as ``bayes_linear`` clips
its scalar ``y``.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any, NamedTuple

import jax.numpy as jnp
import jax.scipy.linalg as jsl
import jax.scipy.special as jsp
import numpy as np

from cst_bayes.errors import ConfigError, DemonstrationError
from cst_bayes.models.bayes_linear import ridge_residual
from cst_bayes.runtime.precision import float64
from cst_bayes.schema import REQUIRED, Option
from cst_bayes.segment_model import SegmentModel, number_option

__all__ = ["MNIW", "MNIWStats", "MNIWPosterior"]


class MNIWStats(NamedTuple):
    """Sufficient statistics of one segment (Figure 6 with vector targets).

    The fields of :class:`~cst_bayes.models.bayes_linear.BayesLinearStats` (``A``, ``P``,
    ``logdet``, ``z``, ``tr1``), with the target sums in matrix form: ``B`` ``(m, d)`` is the
    sum of Phi_i Y_i^T (Y_i truncated at the current step), ``tr2`` ``(d,)`` the sum of
    gamma^(t-i) Y_i, and ``S`` ``(d, d)`` the sum of Y_i Y_i^T.
    """

    A: jnp.ndarray
    P: jnp.ndarray
    logdet: jnp.ndarray
    B: jnp.ndarray
    z: jnp.ndarray
    tr1: jnp.ndarray
    tr2: jnp.ndarray
    S: jnp.ndarray


class MNIWPosterior(NamedTuple):
    """The conjugate posterior: ``Sigma ~ IW(scale, df)``, ``W | Sigma ~ MN(mean, row_cov,
    Sigma)``."""

    mean: jnp.ndarray
    row_cov: jnp.ndarray
    scale: jnp.ndarray
    df: jnp.ndarray



def _columns(targets: Any) -> tuple[str, ...]:
    if isinstance(targets, str) or not isinstance(targets, Sequence) or not targets or not all(
            isinstance(c, str) and c for c in targets):
        raise ConfigError(f"model 'mniw': targets must be a non-empty list of column names, "
                          f"got {targets!r}")
    dupes = sorted({c for c in targets if list(targets).count(c) > 1})
    if dupes:
        raise ConfigError(f"model 'mniw': targets has duplicate column(s) {dupes}")
    return tuple(targets)


class MNIW(SegmentModel):
    """Matrix-normal inverse-Wishart regression of ``d`` target columns on the features.

    Args:
        targets: the target column names (``d = len(targets)``).
        delta: the weight prior precision lambda (> 0).
        nu: inverse-Wishart degrees of freedom (> d - 1).
        psi: inverse-Wishart scale, ``psi I_d`` (> 0): about ``nu`` times the prior guess of
            each target's noise variance.
        gamma: discount in [0, 1]; > 0 regresses each target's discounted sum.

    With one target it is ``bayes_linear`` with ``v = nu`` and ``u = psi``:

    >>> import jax.numpy as jnp, numpy as np
    >>> from cst_bayes.models.bayes_linear import BayesLinear
    >>> phi = jnp.asarray(np.random.default_rng(0).normal(size=(5, 2)))
    >>> y = jnp.asarray(np.random.default_rng(1).normal(size=5))
    >>> mniw = MNIW(["a"], delta=0.1, nu=3.0, psi=2.0, gamma=0.5)
    >>> bl = BayesLinear(delta=0.1, u=2.0, v=3.0, gamma=0.5)
    >>> import jax
    >>> with jax.enable_x64(True):  # a plugin's pure functions run in the caller's precision
    ...     ours = mniw.log_evidence(mniw.stats_of(phi, y[:, None]), 5)
    ...     theirs = bl.log_evidence(bl.stats_of(phi, y), 5)
    >>> bool(abs(float(ours) - float(theirs)) < 1e-10)
    True
    """

    options = (
        Option("targets", "array of strings", REQUIRED,
               "The target columns regressed jointly (d = their number).",
               "columns of the demonstration, no duplicates"),
        Option("nu", "float", REQUIRED,
               "Degrees of freedom of the inverse-Wishart noise prior.", "> d - 1 and > 0"),
        Option("psi", "float", REQUIRED,
               "Scale of the inverse-Wishart noise prior, psi I_d: about nu times the prior "
               "guess of each target's noise variance.", "> 0"),
        Option("delta", "float", "1e-4", "lambda, the precision of the weight prior.", "> 0"),
        Option("gamma", "float", "0.0",
               "Discount factor; > 0 regresses each target's discounted sum.", "in [0, 1]"),
    )
    OPTIONS = tuple(o.name for o in options)

    @classmethod
    def complete_options(cls, table: dict[str, Any],
                         targets: Sequence[np.ndarray] | None) -> dict[str, Any]:
        """Every default written out (``delta``, ``gamma``); nothing is estimated."""
        return {"delta": 1e-4, "gamma": 0.0, **table}

    def __init__(self, targets: Sequence[str] = ("y",), delta: float = 1e-4, nu: float = 3.0,
                 psi: float = 1.0, gamma: float = 0.0) -> None:
        self.targets = _columns(targets)
        self.delta = number_option("mniw", "delta", delta, 0.0)
        self.psi = number_option("mniw", "psi", psi, 0.0)
        self.gamma = number_option("mniw", "gamma", gamma, 0.0, 1.0, lo_open=False)
        d = len(self.targets)
        ok = isinstance(nu, int | float) and not isinstance(nu, bool) and np.isfinite(nu)
        if not ok or nu <= d - 1 or nu <= 0:
            raise ConfigError(f"model 'mniw': nu must be a finite number > d - 1 = {d - 1} "
                              f"(and > 0) for the {d} targets {list(self.targets)} (an "
                              f"inverse-Wishart needs it), got {nu!r}")
        self.nu = float(nu)

    example_config = {"targets": ["a", "b"], "delta": 0.5, "nu": 4.0, "psi": 2.0, "gamma": 0.7}
    """Options :mod:`cst_bayes.testing` and ``cst-bayes check-plugin mniw`` check it with."""

    @classmethod
    def from_config(cls, table: dict[str, Any]) -> MNIW:
        """Build from ``targets``, ``nu``, ``psi`` (required), ``delta`` and ``gamma``."""
        unknown = sorted(set(table) - set(cls.OPTIONS))
        if unknown:
            hint = (" (mniw's noise prior is nu and psi, not sigma2_v/beta_v or u/v)"
                    if set(unknown) & {"sigma2_v", "beta_v", "u", "v"} else "")
            raise ConfigError(f"unknown key(s) {unknown} for model 'mniw'; valid: "
                              f"{sorted(cls.OPTIONS)}{hint}")
        missing = [k for k in ("targets", "nu", "psi") if k not in table]
        if missing:
            raise ConfigError(f"model 'mniw': missing key(s) {missing} (targets: the target "
                              "columns; nu, psi: the inverse-Wishart noise prior)")
        return cls(**table)

    def __repr__(self) -> str:
        return (f"MNIW(targets={list(self.targets)}, delta={self.delta}, nu={self.nu}, "
                f"psi={self.psi}, gamma={self.gamma})")

    @property
    def target_shape(self) -> tuple[int, ...]:  # type: ignore[override]
        """``(d,)``: one value per target column."""
        return (len(self.targets),)

    def targets_of(self, demo: Any) -> np.ndarray:
        """The ``(T, d)`` target columns of ``demo``.

        Raises:
            DemonstrationError: a target column is missing or holds a non-numeric value.
        """
        missing = [c for c in self.targets if c not in demo.frame.columns]
        if missing:
            raise DemonstrationError(
                f"{demo.name}: [cst] targets names column(s) {missing} that the demonstration "
                f"lacks; it has {list(demo.frame.columns)}")
        return demo.states(self.targets)

    # -- the protocol ------------------------------------------------------------------------
    def init(self, m: int) -> MNIWStats:
        d = len(self.targets)
        zero = jnp.zeros(())
        return MNIWStats(A=jnp.zeros((m, m)), P=jnp.eye(m) / self.delta,
                         logdet=jnp.asarray(m * np.log(self.delta)), B=jnp.zeros((m, d)),
                         z=jnp.zeros(m), tr1=zero, tr2=jnp.zeros(d), S=jnp.zeros((d, d)))

    def update(self, stats: MNIWStats, phi_t: jnp.ndarray, r_t: jnp.ndarray) -> MNIWStats:
        """One step: rank-one ``P``, determinant lemma, discounted traces (O(m^2+md+d^2))."""
        g = self.gamma
        r_t = jnp.reshape(r_t, stats.tr2.shape)
        Pphi = stats.P @ phi_t
        denom = 1.0 + phi_t @ Pphi
        P = stats.P - jnp.outer(Pphi, Pphi) / denom
        z = g * stats.z + phi_t
        tr1 = 1.0 + g * g * stats.tr1
        cross = jnp.outer(r_t, stats.tr2)
        S = stats.S + tr1 * jnp.outer(r_t, r_t) + g * (cross + cross.T)
        return MNIWStats(A=stats.A + jnp.outer(phi_t, phi_t), P=0.5 * (P + P.T),
                         logdet=stats.logdet + jnp.log(denom), B=stats.B + jnp.outer(z, r_t),
                         z=z, tr1=tr1, tr2=g * stats.tr2 + tr1 * r_t, S=S)

    def residual(self, stats: MNIWStats) -> jnp.ndarray:
        """``S = Y^T Y - B^T (A + lambda I)^-1 B`` ``(d, d)``, computed stably.

        As in ``BayesLinear.residual``: the quadratic ``Y^T Y - B^T X - X^T B + X^T (A + lambda
        I) X`` at ``X = P B`` is minimised by the exact ``X``, so the rounding error of ``P``
        enters at second order.
        """
        X = stats.P @ stats.B
        MX = stats.A @ X + self.delta * X
        BX = stats.B.T @ X
        S = stats.S - BX - BX.T + X.T @ MX
        return 0.5 * (S + S.T)

    def _log_evidence(self, m, logdet, S, n) -> jnp.ndarray:
        d = S.shape[-1]
        nu, psi = self.nu, self.psi
        eig = jnp.maximum(jnp.linalg.eigvalsh(S), 0.0)
        return (-0.5 * n * d * jnp.log(jnp.pi)
                + 0.5 * d * (m * jnp.log(self.delta) - logdet)
                + 0.5 * nu * d * jnp.log(psi)
                - 0.5 * (nu + n) * jnp.sum(jnp.log(psi + eig))
                + jsp.multigammaln(0.5 * (nu + n), d) - jsp.multigammaln(0.5 * nu, d))

    def log_evidence(self, stats: MNIWStats, n) -> jnp.ndarray:
        """The matrix-t log density of a segment's ``n`` target rows."""
        return self._log_evidence(stats.A.shape[-1], stats.logdet, self.residual(stats), n)

    def merge(self, a: MNIWStats, b: MNIWStats) -> MNIWStats:
        """Summed statistics of two segments; ``P`` and ``logdet`` refactorised, traces reset."""
        A = a.A + b.A
        eye = jnp.eye(A.shape[-1])
        L = jnp.linalg.cholesky(A + self.delta * eye)
        P = jsl.cho_solve((L, True), eye)
        return MNIWStats(A=A, P=0.5 * (P + P.T), logdet=2.0 * jnp.sum(jnp.log(jnp.diag(L))),
                         B=a.B + b.B, z=jnp.zeros_like(a.z), tr1=jnp.zeros_like(a.tr1),
                         tr2=jnp.zeros_like(a.tr2), S=a.S + b.S)

    def log_evidence_separate(self, a: MNIWStats, b: MNIWStats, n_a, n_b) -> jnp.ndarray:
        """Eq. 15: own weights per segment, one ``Sigma`` (the block basis diag(Phi_a, Phi_b))."""
        return self.log_evidence_blocks([a, b], [n_a, n_b])

    def log_evidence_blocks(self, stats: Sequence[MNIWStats], ns: Sequence[Any]) -> jnp.ndarray:
        """Eq. 15 for ``K`` groups: the block basis ``diag(Phi_1, ..., Phi_K)``, one ``Sigma``.

        Its ``B`` stacks the groups' rows, so ``S`` is the sum of the groups' residuals and
        ``log|A + lambda I|`` the sum of theirs (the generic block-diagonal statistics of
        :mod:`cst_bayes.trees.evidence` would wrongly block-diagonalise ``B`` and ``S``).
        """
        m = sum(s.A.shape[-1] for s in stats)
        S = sum(self.residual(s) for s in stats)
        logdet = sum(s.logdet for s in stats)
        return self._log_evidence(m, logdet, S, sum(ns))

    # -- oracles and posteriors --------------------------------------------------------------
    def batch_stats(self, phi: jnp.ndarray, reward: jnp.ndarray) -> MNIWStats:
        """The statistics recomputed from a segment's data in one pass (no running updates),
        a pure function: the oracle of :mod:`cst_bayes.testing`'s incremental-versus-batch
        property. ``phi`` ``(n, m)``, ``reward`` ``(n, d)``."""
        phi = jnp.asarray(phi)
        reward = jnp.reshape(jnp.asarray(reward), (phi.shape[0], len(self.targets)))
        n, m = phi.shape
        g = self.gamma
        age = jnp.arange(n - 1, -1, -1.0)  # t - i for i = 0..n-1, t = n - 1
        w = g**age  # 0**0 = 1: the current step only, when gamma = 0
        upper = jnp.triu(g ** jnp.maximum(age[:, None] - age[None, :], 0.0))
        Y = upper @ reward  # Y_i = sum_{k >= i} gamma^(k-i) r_k
        A = phi.T @ phi
        M = A + self.delta * jnp.eye(m)
        L = jnp.linalg.cholesky(M)
        P = jsl.cho_solve((L, True), jnp.eye(m))
        return MNIWStats(A=A, P=P, logdet=2.0 * jnp.sum(jnp.log(jnp.diag(L))), B=phi.T @ Y,
                         z=w @ phi, tr1=jnp.sum(w * w), tr2=w @ Y, S=Y.T @ Y)

    @float64
    def direct_log_evidence(self, phi: jnp.ndarray, targets: jnp.ndarray) -> jnp.ndarray:
        """The matrix-t log density recomputed from features ``(n, m)`` and the (already
        discounted) targets ``(n, d)``, in O(n m^2 + m^3 + d^3)."""
        phi = jnp.asarray(phi, jnp.float64)
        logdet, S = ridge_residual(phi, jnp.asarray(targets, jnp.float64), self.delta)
        return self._log_evidence(phi.shape[1], logdet, 0.5 * (S + S.T), phi.shape[0])

    def posterior(self, stats: MNIWStats, n) -> MNIWPosterior:
        """The conjugate posterior of ``(W, Sigma)`` given one segment's statistics."""
        return MNIWPosterior(mean=stats.P @ stats.B, row_cov=stats.P,
                             scale=self.psi * jnp.eye(len(self.targets)) + self.residual(stats),
                             df=jnp.asarray(self.nu + n, jnp.float64))
