"""A seasonal basis: a level plus the first harmonics of a given period in one time column."""

from __future__ import annotations

from collections.abc import Sequence

import jax.numpy as jnp
import numpy as np

from cst_bayes.abstraction import Abstraction
from cst_bayes.errors import ConfigError
from cst_bayes.schema import REQUIRED, Option


class Seasonal(Abstraction):
    """``[1, cos(2 pi k t / P), sin(2 pi k t / P)]`` for ``k = 1..harmonics``: a level and a
    periodic pattern of period ``P`` in the time column ``t`` (a truncated Fourier series in
    time, ``m = 1 + 2 harmonics``). A segment under it has its own level, amplitudes and
    phases, so a seasonal series is not read as a change at every swing.

    Args:
        name: abstraction name.
        columns: exactly one column, the time (in any unit; the period is in the same unit).
        motor: the motor mode it belongs to, or None.
        period: ``P`` (> 0).
        harmonics: how many harmonics (>= 1).

    >>> import jax.numpy as jnp
    >>> s = Seasonal("year", ["month"], period=12.0, harmonics=1)
    >>> s.features(jnp.array([[0.0], [3.0]])).round(6).tolist()
    [[1.0, 1.0, 0.0], [1.0, 0.0, 1.0]]
    """

    example_config = {"name": "kit", "columns": ["t"], "period": 7.0, "harmonics": 2}
    """What ``cst-bayes check-plugin`` builds it from."""

    @classmethod
    def documented(cls) -> tuple[Option, ...]:
        return (Option("period", "float", REQUIRED,
                       "The period P, in the unit of the time column.", "> 0"),
                Option("harmonics", "integer", "1",
                       "Harmonics of the period in the basis (m = 1 + 2 harmonics).", ">= 1"))

    def __init__(self, name: str, columns: Sequence[str], motor: str | None = None,
                 period: float | None = None, harmonics: int = 1) -> None:
        super().__init__(name, columns, motor)
        if len(self.columns) != 1:
            raise ConfigError(f"abstraction {name!r}: 'columns' must name exactly one column "
                              f"(the time), got {list(self.columns)}")
        ok = isinstance(period, int | float) and not isinstance(period, bool)
        if not ok or not np.isfinite(period) or period <= 0:
            raise ConfigError(f"abstraction {name!r}: 'period' must be a finite number > 0, "
                              f"got {period!r}")
        if isinstance(harmonics, bool) or not isinstance(harmonics, int) or harmonics < 1:
            raise ConfigError(f"abstraction {name!r}: 'harmonics' must be an integer >= 1, "
                              f"got {harmonics!r}")
        self.period = float(period)
        self.harmonics = harmonics

    @property
    def num_features(self) -> int:
        return 1 + 2 * self.harmonics

    def features(self, states: jnp.ndarray) -> jnp.ndarray:
        k = jnp.arange(1, self.harmonics + 1, dtype=states.dtype)
        angle = (2 * jnp.pi / self.period) * states[:, :1] * k[None, :]
        return jnp.concatenate([jnp.ones_like(states[:, :1]), jnp.cos(angle), jnp.sin(angle)],
                               axis=1)
