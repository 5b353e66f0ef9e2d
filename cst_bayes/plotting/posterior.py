"""Figures of the exact segmentation posterior (free functions over ``SegmentationPosterior``)."""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from cst_bayes.segmentation.posterior import SegmentationPosterior

__all__ = ["plot_posterior", "plot_num_segments"]


def plot_posterior(post: SegmentationPosterior, signal=None, axes=None, title=None):
    """Three stacked panels sharing the step axis.

    1. the data (``signal``, default the rewards) with the MAP changepoints as dashed lines;
    2. ``P(changepoint at t | data)`` as bars;
    3. ``P(abstraction of the segment covering t | data)`` as stacked areas.

    Returns:
        The figure.
    """
    import matplotlib.pyplot as plt

    if axes is None:
        fig, axes = plt.subplots(3, 1, figsize=(9, 6.5), sharex=True,
                                 gridspec_kw={"height_ratios": [2, 1, 1]})
    else:
        fig = axes[0].figure
    T = post.num_steps
    steps = np.arange(T)
    y = post.signal if signal is None else np.asarray(signal)
    ax = axes[0]
    ax.plot(steps, y, color="0.2", lw=1)
    for s, _, _ in post.map_segments[1:]:
        ax.axvline(s - 0.5, color="tab:red", ls="--", lw=1)
    ax.set_ylabel("data")
    ax.set_title(title or "data and MAP changepoints (dashed)")
    ax = axes[1]
    cp = np.asarray(post.changepoint_prob).copy()
    cp[0] = 0.0  # a segment always starts at 0: not informative
    ax.bar(steps, cp, width=1.0, color="tab:blue")
    ax.set_ylim(0, 1.05)
    ax.set_ylabel("P(changepoint)")
    ax = axes[2]
    probs = np.asarray(post.label_prob).T
    ax.stackplot(steps, probs, labels=list(post.abstractions), step="mid", alpha=0.85)
    ax.set_ylim(0, 1)
    ax.set_ylabel("P(abstraction)")
    ax.set_xlabel("step")
    if len(post.abstractions) > 1:
        ax.legend(loc="upper left", fontsize=8, ncol=min(4, len(post.abstractions)))
    fig.tight_layout()
    return fig


def plot_num_segments(post: SegmentationPosterior, ax=None, samples=None):
    """Bar chart of ``P(K = k | data)``; with ``samples`` also their histogram (dots)."""
    import matplotlib.pyplot as plt

    if ax is None:
        _, ax = plt.subplots(figsize=(5, 3))
    dist = post.num_segments[post.num_segments > 1e-6]
    ax.bar(dist.index, dist.to_numpy(), color="tab:blue", label="exact")
    if samples is not None:
        ks, n = np.unique(np.asarray(samples.num_segments), return_counts=True)
        ax.plot(ks, n / n.sum(), "o", color="tab:orange", label="samples")
        ax.legend()
    ax.set_xlabel("number of segments K")
    ax.set_ylabel("P(K | data)")
    return ax.figure
