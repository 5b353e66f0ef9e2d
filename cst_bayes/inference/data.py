"""The arrays every detector reads (:class:`SegmentationData`), batching and the bias column.

Inference sees arrays only: no DataFrame, no config, no plugin object's Python state.
:meth:`cst_bayes.AbstractionLibrary.prepare` builds one :class:`SegmentationData` per
demonstration; :func:`stack_padded` pads several to a common length for a batched detector.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from cst_bayes.errors import DemonstrationError
from cst_bayes.runtime.precision import float64

__all__ = ["SegmentationData", "stack_padded", "with_log_bias", "as_key"]


class SegmentationData(NamedTuple):
    """The arrays inference sees: features, rewards and the motor rule, nothing else.

    Attributes:
        phi: ``(T, Q, m)`` features of every abstraction, zero-padded to the largest ``m``
            (segment models are invariant to zero feature columns; see ``SegmentModel``).
        reward: ``(T,)`` rewards (or the signal itself, with gamma = 0).
        allowed: ``(T, Q)`` bool; abstraction ``q`` may explain step ``t`` (motor rule).
        forced: ``(T,)`` bool; a changepoint is forced at ``t`` (the motor mode switched between
            ``t - 1`` and ``t``). ``forced[0]`` is False.
        valid: ``(T,)`` bool; False for padding steps appended by :func:`stack_padded`.
        log_bias: ``(T,)`` log of the alignment-bias density at each step's state (added to
            the log probability of a changepoint at ``t``; zeros when there is no bias).
    """

    phi: jnp.ndarray
    reward: jnp.ndarray
    allowed: jnp.ndarray
    forced: jnp.ndarray
    valid: jnp.ndarray
    log_bias: jnp.ndarray


@float64
def with_log_bias(data: SegmentationData, log_bias, name: str = "demonstration"
                  ) -> SegmentationData:
    """``data`` with its ``log_bias`` replaced (e.g. by a bias density of the states).

    Args:
        data: the arrays.
        log_bias: ``(T,)`` log densities, finite or ``-inf`` (forbids a changepoint there);
            ``None`` returns ``data`` unchanged.
        name: the demonstration's name, for messages.

    Raises:
        DemonstrationError: when ``log_bias`` is not a ``(T,)`` array or holds NaN or ``+inf``.
    """
    if log_bias is None:
        return data
    bias = np.asarray(log_bias, dtype=float)
    T = data.phi.shape[0]
    if bias.shape != (T,):
        raise DemonstrationError(f"{name}: log_bias must have shape ({T},) (one value per "
                                 f"step), got {bias.shape}")
    bad = np.flatnonzero(np.isnan(bias) | np.isposinf(bias))
    if bad.size:
        raise DemonstrationError(f"{name}: log_bias is NaN or +inf at step {int(bad[0])}; a bias "
                                 "must be a finite log density (or -inf to forbid a changepoint)")
    return data._replace(log_bias=jnp.asarray(bias))


@float64
def stack_padded(
    datas: Sequence[SegmentationData], length: int | None = None
) -> SegmentationData:
    """Pad demonstrations to a common length and stack them (a leading batch axis).

    Padding steps have ``valid = False`` (the detectors skip them), zero features and rewards,
    every abstraction allowed, no forced changepoint and no bias.

    Args:
        datas: the demonstrations; they must share ``Q`` and ``m``.
        length: the common length (default: the longest); a fixed value such as a power of
            two avoids recompiling for every new maximum.
    """
    if not datas:
        raise DemonstrationError("stack_padded: no demonstrations given")
    shapes = {tuple(d.phi.shape[1:]) for d in datas}
    if len(shapes) != 1:
        raise DemonstrationError(
            f"stack_padded: demonstrations disagree on (Q, m) of phi: {sorted(shapes)}; "
            "build them all with the same AbstractionLibrary"
        )
    T = max(int(d.phi.shape[0]) for d in datas)
    length = T if length is None else int(length)
    if length < T:
        raise DemonstrationError(f"stack_padded: length={length} is shorter than the longest "
                                 f"demonstration ({T} steps)")

    def pad(x, value):
        x = np.asarray(x)
        width = [(0, length - x.shape[0])] + [(0, 0)] * (x.ndim - 1)
        return np.pad(x, width, constant_values=value)

    fields = {"phi": 0.0, "reward": 0.0, "allowed": True, "forced": False, "valid": False,
              "log_bias": 0.0}
    out = {f: jnp.asarray(np.stack([pad(getattr(d, f), v) for d in datas]))
           for f, v in fields.items()}
    return SegmentationData(**out)


def as_key(key) -> jax.Array:
    """A PRNG key from a key or an int seed."""
    if isinstance(key, int | np.integer):
        return jax.random.key(int(key))
    return key
