"""Alignment bias on changepoint positions (the end of the paper's Section 4).

When a second demonstration is segmented in anticipation of merging it with a first, its
changepoints should fall where the first chain's did. The paper multiplies Eq. 10 (for a
changepoint at step ``t``) by a density of the state at ``t``: a mixture of isotropic Gaussians
centred at the states where the earlier chain had its changepoints. The detectors read that
density as ``SegmentationData.log_bias`` (set it with
:func:`~cst_bayes.inference.data.with_log_bias`), added to the log probability of a changepoint at
``t`` (the convention of :mod:`cst_bayes.inference.score`).

A bias is any callable ``log_density(states (T, d)) -> (T,)``, pure ``jax.numpy``. The states
are in whatever space the caller chooses, as long as centres and states share it (the skill-tree
code uses each abstraction's scaled state space); the variance is in that space's units.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import jax.numpy as jnp
import numpy as np
from jax.scipy.special import logsumexp

from cst_bayes.errors import ConfigError, PluginError
from cst_bayes.runtime.precision import float64

__all__ = ["Bias", "GaussianMixtureBias"]

Bias = Callable[[jnp.ndarray], jnp.ndarray]
"""A bias: ``log_density(states (T, d)) -> (T,)``."""


class GaussianMixtureBias:
    """Log density of an equal-weight mixture of isotropic Gaussians.

    ``log_density(x) = log (1/K) sum_k N(x; centre_k, variance * I)``.

    Args:
        centres: ``(K, d)`` the states at the earlier chain's changepoints. With ``K = 0``
            there is nothing to align to and the bias is zero (no effect).
        variance: the variance of every component (> 0), in the units of the states; the
            paper uses 0.5^2 in its scaled state space (config ``[merge] alignment_variance``).

    >>> import numpy as np
    >>> from scipy.stats import multivariate_normal
    >>> bias = GaussianMixtureBias(np.array([[0.0, 0.0], [1.0, 1.0]]), variance=0.25)
    >>> x = np.array([[0.2, -0.1]])
    >>> ref = np.log(0.5 * multivariate_normal([0, 0], 0.25).pdf(x[0])
    ...              + 0.5 * multivariate_normal([1, 1], 0.25).pdf(x[0]))
    >>> bool(np.isclose(bias(x)[0], ref))
    True
    """

    def __init__(self, centres, variance: float) -> None:
        centres = np.asarray(centres, dtype=float)
        if centres.ndim == 1 and centres.size == 0:
            centres = centres.reshape(0, 0)
        if centres.ndim != 2:
            raise ConfigError(f"bias centres must be a (K, d) array, got shape {centres.shape}")
        if not np.all(np.isfinite(centres)):
            raise ConfigError("bias centres contain NaN or inf; pass finite states")
        ok = isinstance(variance, int | float) and not isinstance(variance, bool)
        if not (ok and np.isfinite(variance) and variance > 0):
            raise ConfigError(
                f"alignment_variance must be a finite number > 0, got {variance!r}"
            )
        self.centres = centres
        self.variance = float(variance)

    @classmethod
    def from_changepoints(
        cls, states, changepoints: Sequence[int], variance: float
    ) -> GaussianMixtureBias:
        """Centres at ``states[c]`` for every changepoint ``c`` of an earlier chain.

        Args:
            states: ``(T, d)`` the earlier demonstration's states (in the bias space).
            changepoints: segment starts after 0.
            variance: the component variance.
        """
        states = np.asarray(states, dtype=float)
        if states.ndim != 2:
            raise ConfigError(f"states must be a (T, d) array, got shape {states.shape}")
        idx = np.asarray(list(changepoints), dtype=int)
        if idx.size and (idx.min() < 0 or idx.max() >= states.shape[0]):
            raise ConfigError(
                f"changepoints must lie in [0, {states.shape[0]}), got {idx.tolist()}"
            )
        return cls(states[idx].reshape(idx.size, states.shape[1]), variance)

    @float64
    def __call__(self, states) -> jnp.ndarray:
        states = jnp.asarray(states, dtype=jnp.float64)
        K = self.centres.shape[0]
        if K == 0:
            return jnp.zeros(states.shape[0])
        if states.ndim != 2 or states.shape[1] != self.centres.shape[1]:
            raise PluginError(
                f"bias states must have shape (T, {self.centres.shape[1]}), got {states.shape}"
            )
        d = states.shape[1]
        sq = jnp.sum((states[:, None, :] - jnp.asarray(self.centres)[None]) ** 2, axis=-1)
        log_comp = -0.5 * sq / self.variance - 0.5 * d * jnp.log(2 * jnp.pi * self.variance)
        return logsumexp(log_comp, axis=1) - jnp.log(K)

    def __repr__(self) -> str:
        return f"GaussianMixtureBias(K={self.centres.shape[0]}, variance={self.variance})"

