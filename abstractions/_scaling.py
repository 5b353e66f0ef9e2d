"""Range declaration and [0, 1] scaling shared by the bounded bases (Fourier, polynomial)."""

from __future__ import annotations

from collections.abc import Sequence

import jax.numpy as jnp
import numpy as np

from cst_bayes.errors import ConfigError, DemonstrationError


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
    if ranges is None or isinstance(ranges, str | bytes) or len(ranges) != len(columns):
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
        if not (np.isfinite(lo) and np.isfinite(hi) and lo < hi):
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
