"""The constant basis: one feature equal to 1 (a piecewise-constant value model)."""

from __future__ import annotations

from collections.abc import Sequence

import jax.numpy as jnp

from cst_bayes.abstraction import Abstraction


class Constant(Abstraction):
    """A single constant feature; ``columns`` may be empty.

    >>> import jax.numpy as jnp
    >>> Constant("flat", []).features(jnp.zeros((2, 0))).tolist()
    [[1.0], [1.0]]
    """

    example_config = {"name": "kit", "columns": []}
    """What ``cst-bayes check-plugin`` builds it from."""

    def __init__(self, name: str, columns: Sequence[str] = (), motor: str | None = None) -> None:
        super().__init__(name, columns, motor)

    @property
    def num_features(self) -> int:
        return 1

    def features(self, states: jnp.ndarray) -> jnp.ndarray:
        return jnp.ones((states.shape[0], 1), dtype=jnp.float64)
