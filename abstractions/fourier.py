"""The full Fourier basis (Konidaris, Osentoski and Thomas 2011; the paper's Eq. 5)."""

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


class Fourier(Abstraction):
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
        self.order = parse_order(name, order)
        self.ranges = parse_ranges(name, self.columns, ranges)
        self.clip = parse_clip(name, clip)
        self._coeffs = np.array(
            list(itertools.product(range(order + 1), repeat=len(self.columns))), dtype=float
        ).reshape(-1, len(self.columns))

    @property
    def num_features(self) -> int:
        return (self.order + 1) ** len(self.columns)

    def check_states(self, states: np.ndarray) -> None:
        check_in_range(self.name, self.columns, self.ranges, states, self.clip)

    def features(self, states: jnp.ndarray) -> jnp.ndarray:
        x = scale_unit(states, self.ranges, self.clip)
        return jnp.cos(jnp.pi * x @ jnp.asarray(self._coeffs).T)
