"""Range declaration, [0, 1] scaling, exponent vectors and the common base class
(:class:`ScaledBasis`) shared by the bounded bases (Fourier, polynomial)."""

from __future__ import annotations

import itertools
from collections.abc import Sequence
from typing import ClassVar

import jax.numpy as jnp
import numpy as np

from cst_bayes.abstraction import Abstraction
from cst_bayes.errors import ConfigError, DemonstrationError
from cst_bayes.schema import REQUIRED, Option

MAX_EXPONENT_VECTORS = 2**16
"""The most exponent vectors ``(order + 1)^d`` a bounded basis enumerates."""


def parse_order(name: str, order) -> int:
    """Validate a basis order: an integer >= 0."""
    if isinstance(order, bool) or not isinstance(order, int) or order < 0:
        raise ConfigError(f"abstraction {name!r}: 'order' must be an integer >= 0, got {order!r}")
    return order


def parse_clip(name: str, clip) -> bool:
    """Validate the ``clip`` flag."""
    if not isinstance(clip, bool):
        raise ConfigError(f"abstraction {name!r}: 'clip' must be true or false, got {clip!r}")
    return clip


def parse_ranges(name: str, columns: Sequence[str], ranges) -> tuple[tuple[float, float], ...]:
    """Validate ``ranges``: one finite ``[lo, hi]`` with ``lo < hi`` per column."""
    if not isinstance(ranges, list | tuple) or len(ranges) != len(columns):
        raise ConfigError(
            f"abstraction {name!r}: 'ranges' must give one [lo, hi] per column "
            f"({len(columns)} columns: {list(columns)}), got {ranges!r}"
        )
    out = []
    for col, r in zip(columns, ranges, strict=True):
        try:
            lo, hi = (float(x) for x in r)
        except (TypeError, ValueError):
            raise ConfigError(
                f"abstraction {name!r}: range of column {col!r} must be [lo, hi], got {r!r}"
            ) from None
        if not (np.isfinite(lo) and np.isfinite(hi) and lo < hi and np.isfinite(hi - lo)):
            raise ConfigError(
                f"abstraction {name!r}: range of column {col!r} must be finite with lo < hi, "
                f"got {[lo, hi]}"
            )
        out.append((lo, hi))
    return tuple(out)


def check_in_range(name, columns, ranges, states: np.ndarray, clip: bool) -> None:
    """Raise naming column, row, value and range if a state leaves its declared range."""
    if clip or states.shape[1] == 0:
        return
    lo = np.array([r[0] for r in ranges])
    hi = np.array([r[1] for r in ranges])
    bad = (states < lo) | (states > hi)
    if bad.any():
        row, j = (int(i) for i in np.argwhere(bad)[0])
        raise DemonstrationError(
            f"abstraction {name!r}: column {columns[j]!r} has value {states[row, j]:.6g} at row "
            f"{row}, outside its declared range [{lo[j]:.6g}, {hi[j]:.6g}] (widen 'ranges' or "
            f"set clip = true); {int(bad[:, j].sum())} value(s) out of range in that column"
        )


def scale_unit(states: jnp.ndarray, ranges, clip: bool) -> jnp.ndarray:
    """Scale each column to [0, 1] by its declared range."""
    lo = jnp.asarray([r[0] for r in ranges])
    hi = jnp.asarray([r[1] for r in ranges])
    x = (states - lo) / (hi - lo)
    return jnp.clip(x, 0.0, 1.0) if clip else x


def exponents(order: int, dim: int, total_degree: bool = False) -> np.ndarray:
    """Every exponent vector in ``{0, ..., order}^dim`` as a ``(count, dim)`` float array.

    Args:
        order: the largest exponent of any variable (>= 0).
        dim: the number of variables.
        total_degree: keep only vectors whose sum is at most ``order``, sorted by total degree
            and then lexicographically (the polynomial basis); otherwise all of them in
            ``itertools.product`` order (the full Fourier basis).

    >>> exponents(1, 2).tolist()
    [[0.0, 0.0], [0.0, 1.0], [1.0, 0.0], [1.0, 1.0]]
    >>> exponents(1, 2, total_degree=True).tolist()
    [[0.0, 0.0], [0.0, 1.0], [1.0, 0.0]]
    """
    vectors = list(itertools.product(range(order + 1), repeat=dim))
    if total_degree:
        vectors = sorted((c for c in vectors if sum(c) <= order), key=lambda c: (sum(c), c))
    return np.array(vectors, dtype=float).reshape(-1, dim)


class ScaledBasis(Abstraction):
    """Common part of the bounded bases: ``order``, ``ranges`` and ``clip``, validated.

    A subclass sets :attr:`ranges_optional`, implements :meth:`_build` (what it derives from
    the validated options) and the basis itself (``num_features``, ``features``).

    Args:
        name: abstraction name.
        columns: the state variables it reads.
        motor: the motor mode it belongs to, or None.
        order: the basis order (>= 0).
        ranges: one ``[lo, hi]`` per column, or None when :attr:`ranges_optional`.
        clip: clip values outside their range instead of raising (needs ``ranges``).

    Raises:
        ConfigError: naming the abstraction and the key.
    """

    order: int
    ranges: tuple[tuple[float, float], ...] | None
    clip: bool
    ranges_optional: ClassVar[bool] = False
    """Whether ``ranges`` may be left out (raw values are then used)."""

    @classmethod
    def documented(cls) -> tuple[Option, ...]:
        ranges = (Option("ranges", "array of [lo, hi] pairs", "none (raw values)",
                         "One [lo, hi] per column; each variable is scaled to [0, 1] by it "
                         "(recommended: raw values make high powers badly conditioned).",
                         "finite, lo < hi")
                  if cls.ranges_optional else
                  Option("ranges", "array of [lo, hi] pairs", REQUIRED,
                         "One [lo, hi] per column; each variable is scaled to [0, 1] by it. A "
                         "value outside its range is an error unless clip = true.",
                         "finite, lo < hi"))
        return (Option("order", "integer", "1", "The basis order n.", ">= 0"), ranges,
                Option("clip", "boolean", "false",
                       "Clip values outside their range instead of raising (needs ranges)."))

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
        if not self.columns:
            raise ConfigError(f"abstraction {name!r}: 'columns' must name at least one column "
                              "(a basis without state variables is the 'constant' basis)")
        if self.ranges_optional and clip and ranges is None:
            raise ConfigError(f"abstraction {name!r}: 'clip' needs 'ranges'")
        self.order = parse_order(name, order)
        if (self.order + 1) ** len(self.columns) > MAX_EXPONENT_VECTORS:
            raise ConfigError(f"abstraction {name!r}: order {self.order} over "
                              f"{len(self.columns)} column(s) gives more than "
                              f"{MAX_EXPONENT_VECTORS:,} basis functions; lower 'order'")
        if self.ranges_optional and ranges is None:
            self.ranges = None
        else:
            self.ranges = parse_ranges(name, self.columns, ranges)
        self.clip = parse_clip(name, clip)
        self._build()

    def _build(self) -> None:
        """Derive what the basis needs from the validated options (a subclass's hook)."""

    def check_states(self, states: np.ndarray) -> None:
        if self.ranges is not None:
            check_in_range(self.name, self.columns, self.ranges, states, self.clip)

    def scaled(self, states: jnp.ndarray) -> jnp.ndarray:
        """``states`` scaled to [0, 1] by ``ranges`` (unchanged when there are none)."""
        return states if self.ranges is None else scale_unit(states, self.ranges, self.clip)
