"""Polynomial basis: every monomial of total degree <= n (order 0 is the constant)."""

from __future__ import annotations

import itertools
from collections.abc import Sequence

import jax.numpy as jnp
import numpy as np

from abstractions._scaling import (
    check_in_range,
    parse_clip,
    parse_order,
    parse_ranges,
    scale_unit,
)
from cst_bayes.abstraction import Abstraction
from cst_bayes.errors import ConfigError


class Polynomial(Abstraction):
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

    def __init__(
        self,
        name: str,
        columns: Sequence[str],
        motor: str | None = None,
        order: int = 1,
        ranges: Sequence[Sequence[float]] | None = None,
        clip: bool = False,
    ) -> None:
        super().__init__(name, columns, motor)
        if clip and ranges is None:
            raise ConfigError(f"abstraction {name!r}: 'clip' needs 'ranges'")
        self.order = parse_order(name, order)
        self.ranges = None if ranges is None else parse_ranges(name, self.columns, ranges)
        self.clip = parse_clip(name, clip)
        d = len(self.columns)
        powers = [c for c in itertools.product(range(order + 1), repeat=d) if sum(c) <= order]
        powers.sort(key=lambda c: (sum(c), c))
        self._powers = np.array(powers, dtype=float).reshape(-1, d)

    @property
    def num_features(self) -> int:
        return len(self._powers)

    def check_states(self, states: np.ndarray) -> None:
        if self.ranges is not None:
            check_in_range(self.name, self.columns, self.ranges, states, self.clip)

    def features(self, states: jnp.ndarray) -> jnp.ndarray:
        x = states if self.ranges is None else scale_unit(states, self.ranges, self.clip)
        powers = jnp.asarray(self._powers)
        return jnp.prod(x[:, None, :] ** powers[None, :, :], axis=-1)
