"""Evidence of a partition of segments into skills: Eq. 12 per group, Eq. 15 across groups.

When a new segment could join one of several skills, every hypothesis is scored as the
probability of the data of all the segments involved, each group of segments with its own weights
and one noise variance: a block basis ``diag(Phi_1, ..., Phi_K)`` (Eq. 15 for ``K = 2``), so
that every case is over the same data and the cases compare directly (Section 4).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import jax.numpy as jnp
import numpy as np

from cst_bayes.errors import PluginError, SegmentationError
from cst_bayes.runtime.precision import float64

__all__ = ["block_diagonal_stats", "log_evidence_blocks"]


def block_diagonal_stats(stats: Sequence[Any]) -> Any:
    """The statistics of the block basis ``diag(Phi_1, ..., Phi_K)`` (Eq. 15 for ``K = 2``).

    Each segment gets its own copy of the basis, non-zero only on its own steps. For additive
    statistics (sums over steps) this is exact field by field: matrices (``A``, and the inverse
    ``P`` of ``A + lambda I``, which is block diagonal too) become block diagonal, vectors
    (``b``) are stacked, scalars (``logdet``, ``sum_r2``) add. Per-step traces (``z``, ``tr1``,
    ``tr2``) are carried along the same way but no evidence reads them.
    """
    import scipy.linalg  # slow to import: only where a merge has three or more groups

    first = stats[0]
    if not hasattr(first, "_fields"):
        raise PluginError(f"block statistics need NamedTuple statistics, got {type(first)}")
    out = {}
    for name in first._fields:
        xs = [np.asarray(getattr(s, name), dtype=float) for s in stats]
        nd = xs[0].ndim
        if nd == 0:
            out[name] = np.sum(xs)
        elif nd == 1:
            out[name] = np.concatenate(xs)
        elif nd == 2:
            out[name] = scipy.linalg.block_diag(*xs)
        else:
            raise PluginError(f"statistic {name!r} has {nd} dimensions; block statistics "
                              "handle scalars, vectors and matrices")
    return type(first)(**out)


@float64
def log_evidence_blocks(model, stats: Sequence[Any], ns: Sequence[int]) -> float:
    """log P(data of all groups), each group with its own weights and one noise variance.

    One group is Eq. 12; two are the model's Eq. 15 (``log_evidence_separate``); more use
    :func:`block_diagonal_stats` (a model may provide ``log_evidence_blocks(stats, ns)`` to
    override). This is the quantity compared between merge hypotheses at a branch.
    """
    if len(stats) != len(ns) or not stats:
        raise SegmentationError(f"log_evidence_blocks: give one length in ns per statistics "
                                f"group and at least one group; got {len(stats)} groups and "
                                f"{len(ns)} lengths")
    if len(stats) == 1:
        return float(model.log_evidence(stats[0], ns[0]))
    if len(stats) == 2:
        return float(model.log_evidence_separate(stats[0], stats[1], ns[0], ns[1]))
    custom = getattr(model, "log_evidence_blocks", None)
    if custom is not None:
        return float(custom(list(stats), list(ns)))
    block = block_diagonal_stats(stats)
    block = type(block)(*(jnp.asarray(x) for x in block))
    return float(model.log_evidence(block, float(np.sum(ns))))

