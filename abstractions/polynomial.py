"""Polynomial basis: every monomial of total degree <= n (order 0 is the constant)."""

from __future__ import annotations

import jax.numpy as jnp

from cst_bayes.abstractions._scaling import ScaledBasis, exponents


class Polynomial(ScaledBasis):
    """Monomials ``prod_j x_j^(c_j)`` with ``sum_j c_j <= order``.

    With ``ranges`` each variable is first scaled to [0, 1] (recommended: raw values such as
    distances in centimetres make high powers badly conditioned); without, raw values are used.

    Args:
        name: abstraction name.
        columns: the state variables it reads.
        motor: the motor mode it belongs to, or None.
        order: the largest total degree (>= 0).
        ranges: optional ``[lo, hi]`` per column.
        clip: clip values outside their range instead of raising (needs ``ranges``).

    >>> import jax.numpy as jnp
    >>> p = Polynomial("line", ["x", "y"], order=1)
    >>> p.num_features, p.features(jnp.array([[2.0, 3.0]])).tolist()
    (3, [[1.0, 3.0, 2.0]])
    """

    example_config = {"name": "kit", "columns": ["a", "b"], "order": 2,
                      "ranges": [[0.0, 1.0], [-2.0, 3.0]]}
    """What ``cst-bayes check-plugin`` builds it from."""

    ranges_optional = True

    def _build(self) -> None:
        self._powers = exponents(self.order, len(self.columns), total_degree=True)

    @property
    def num_features(self) -> int:
        return len(self._powers)

    def features(self, states: jnp.ndarray) -> jnp.ndarray:
        x = self.scaled(states)
        powers = jnp.asarray(self._powers)
        return jnp.prod(x[:, None, :] ** powers[None, :, :], axis=-1)
