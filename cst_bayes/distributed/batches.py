"""Grouping demonstrations of similar length into batches for the vmapped detector.

:func:`~cst_bayes.segmentation.pipeline.segment_many` pads a batch to its longest member, so a
batch of similar lengths wastes little work on padding, and equal batch shapes reuse one
compiled program per worker.
"""

from __future__ import annotations

from collections.abc import Sequence

from cst_bayes.errors import ConfigError

__all__ = ["plan_batches"]


def plan_batches(lengths: Sequence[int], batch_size: int) -> list[list[int]]:
    """Indices of the demonstrations in batches of at most ``batch_size``, by length.

    The demonstrations are sorted by length (ties by index, so the plan is deterministic) and
    cut into consecutive runs; each batch then spans a narrow range of lengths.

    >>> plan_batches([500, 90, 510, 100, 95], batch_size=2)
    [[1, 4], [3, 0], [2]]

    Raises:
        ConfigError: ``batch_size`` is not a positive integer.
    """
    if int(batch_size) != batch_size or batch_size < 1:
        raise ConfigError(f"batch size must be a positive integer, got {batch_size!r}")
    order = sorted(range(len(lengths)), key=lambda i: (int(lengths[i]), i))
    return [order[lo:lo + int(batch_size)] for lo in range(0, len(order), int(batch_size))]
