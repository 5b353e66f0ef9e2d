"""The full Fourier basis (Konidaris, Osentoski and Thomas 2011; the paper's Eq. 5)."""

from __future__ import annotations

import jax.numpy as jnp

from cst_bayes.abstractions._scaling import ScaledBasis, exponents


class Fourier(ScaledBasis):
    """Full Fourier basis of order ``n`` over ``d`` variables: ``cos(pi c . x)``.

    Every coefficient vector ``c`` in ``{0, ..., n}^d`` gives one feature, so
    ``m = (n + 1)^d``; ``c = 0`` is the constant. Each variable is scaled to [0, 1] by the range
    declared for it.

    Args:
        name: abstraction name.
        columns: the state variables it reads.
        motor: the motor mode it belongs to, or None.
        order: ``n`` (>= 0).
        ranges: one ``[lo, hi]`` per column.
        clip: clip values outside their range instead of raising.

    >>> import jax.numpy as jnp
    >>> f = Fourier("door", ["dist"], order=2, ranges=[[0.0, 10.0]])
    >>> f.features(jnp.array([[0.0], [5.0]])).round(6).tolist()
    [[1.0, 1.0, 1.0], [1.0, 0.0, -1.0]]
    """

    example_config = {"name": "kit", "columns": ["a", "b"], "order": 2,
                      "ranges": [[0.0, 1.0], [-2.0, 3.0]]}
    """What ``cst-bayes check-plugin`` builds it from."""

    def _build(self) -> None:
        self._coeffs = exponents(self.order, len(self.columns))

    @property
    def num_features(self) -> int:
        return (self.order + 1) ** len(self.columns)

    def features(self, states: jnp.ndarray) -> jnp.ndarray:
        x = self.scaled(states)
        return jnp.cos(jnp.pi * x @ jnp.asarray(self._coeffs).T)
