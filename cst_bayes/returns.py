"""Discounted returns truncated at a segment's end: the regression target of Eq. 12."""

from __future__ import annotations

import numpy as np

__all__ = ["truncated_returns"]


def truncated_returns(reward: np.ndarray, gamma: float) -> np.ndarray:
    """Returns truncated at the end of the array: ``R_i = sum_{k >= i} gamma^(k-i) r_k``.

    This is the regression target of a segment (what Figure 6 accumulates incrementally),
    computed as the IIR filter ``R_i = r_i + gamma R_{i+1}`` run backwards
    (:func:`scipy.signal.lfilter`).

    >>> truncated_returns(np.array([-1.0, -1.0, -1.0]), 1.0).tolist()
    [-3.0, -2.0, -1.0]
    """
    from scipy.signal import lfilter  # scipy.signal costs ~1 s to import: only when used

    reward = np.asarray(reward, dtype=float)
    return lfilter([1.0], [1.0, -float(gamma)], reward[::-1])[::-1].copy()
