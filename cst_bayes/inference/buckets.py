"""Length buckets: demonstrations of similar length share one compiled detector.

Every jitted kernel compiles once per input shape, and a demonstration's length ``T`` is part
of the shape: without buckets, five demonstrations of 1,548-1,572 steps compile the detector
five times. :func:`bucket_length` rounds ``T`` up to one of a few lengths
per octave and :func:`pad_steps` pads the arrays there with steps marked ``valid = False``,
which the detectors skip (state unchanged), so the result on the real steps is identical to the
unpadded run; callers cut the ``(T,)`` result buffers back to ``T``.

Choice: :data:`PER_OCTAVE` = 16 buckets per octave, i.e. lengths that are multiples of
``2^(floor(log2 T) - 4)``: at most 1/16 (6.25%) of padding, which costs the online detector
almost nothing (a padding step is a skipped ``lax.cond``) and the O(T^2) exact pass at most
13%; finer buckets would compile more often, coarser ones waste more of the exact pass.
Lengths up to :data:`MIN_BUCKET` share one bucket.

>>> [bucket_length(T) for T in (1, 100, 1548, 1572, 10_000)]
[64, 100, 1600, 1600, 10240]
"""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np

from cst_bayes.inference.data import SegmentationData

__all__ = ["PER_OCTAVE", "MIN_BUCKET", "bucket_length", "pad_steps", "bucket_count"]

PER_OCTAVE = 16
"""Buckets per doubling of the length (log2 of it must be an integer)."""

MIN_BUCKET = 64
"""Every length up to this shares the bucket ``MIN_BUCKET``."""


def bucket_length(T: int) -> int:
    """The smallest bucket length ``>= T`` (see the module docstring)."""
    T = int(T)
    if T <= MIN_BUCKET:
        return MIN_BUCKET
    step = max(1, (1 << (T.bit_length() - 1)) // PER_OCTAVE)
    return -(-T // step) * step


def bucket_count(n: int) -> int:
    """A static count (e.g. of segments) rounded up to a power of two, at least 8."""
    return max(8, 1 << (max(int(n), 1) - 1).bit_length())


def pad_steps(data: SegmentationData, length: int, axis: int = 0) -> SegmentationData:
    """``data`` padded along its step axis (0, or 1 for a batch) to ``length`` invalid steps.

    The padding is that of :func:`~cst_bayes.inference.data.stack_padded`: ``valid = False``,
    zero features and rewards, every abstraction allowed, nothing forced, no bias.
    """
    T = int(data.phi.shape[axis])
    if length == T:
        return data
    if length < T:
        raise ValueError(f"pad_steps: length {length} < {T} steps")
    fill = {"phi": 0.0, "reward": 0.0, "allowed": True, "forced": False, "valid": False,
            "log_bias": 0.0}

    def pad(x, value):
        width = [(0, 0)] * x.ndim
        width[axis] = (0, length - T)
        return jnp.asarray(np.pad(x, width, constant_values=value))

    return SegmentationData(**{f: pad(np.asarray(getattr(data, f)), v) for f, v in fill.items()})
