"""The Pinball CST configuration (Section 5.2 of the paper).

* Segmentation: k = 100, N = 50 particles resampled to M = 30 (the paper prints "N = 30 and
  M = 50", which cannot be: M is what N resamples down to; docs/paper.md), a first-order Fourier
  basis over the four state variables (``2^4 = 16`` functions), noise prior sigma_v^2 = 15^2
  with beta_v = 1e-4, gamma = 1, weight-prior precision delta = 1e-4 (docs/paper.md).
* One abstraction (``ball``: x, y, xdot, ydot); no abstraction library.
* Merging: the full 3rd-order Fourier basis (``4^4 = 256`` functions), delta = 1e-4, and an
  informative noise prior (:data:`MERGE_PRIOR`: sigma_v^2 = 15^2, beta_v = 1000) in place of
  the flat one (:data:`PAPER_MERGE_PRIOR`), with which no pair merges.
* Alignment bias: isotropic Gaussians of variance 0.5^2 at the first demonstration's
  changepoint states, in the abstraction's *scaled* state space (each column mapped to [0, 1]
  by its declared range: x and y are already board units in [0, 1]; velocities are declared
  over [-1.5, 1.5], so one scaled unit is 3 velocity units).

**Ranges.** Positions lie in [0, 1]. A velocity component is clipped to [-1, 1] before each
move, but a bounce can turn a speed of up to sqrt 2 onto one axis, and the logged state is the
post-drag velocity of the last step: every logged component lies in (-1.41, 1.41), inside the
declared [-1.5, 1.5].

**delta on this return scale.** Returns here are near +9,000 (the +10,000 of the hole minus
the step costs). With delta read as the precision of weights whose prior variance is
sigma^2 / delta, the prior standard deviation of a weight is sqrt(225 / 1e-4) = 1,500 at the
noise prior's mean: weights of order 10^4 cost about (10^4 / 1,500)^2 / 2 = 22 nats per
segment, the same for every segment, so it scales the per-segment penalty without forcing
short segments. docs/pinball.md records the segment counts this gives.

>>> config = pinball_config()
>>> config.build_library().num_features, config.build_merge_library().num_features
(16, 256)
>>> config.expected_length, config.max_particles, config.resample_to
(100.0, 50, 30)
"""

from __future__ import annotations

from typing import Any

from cst_bayes.config import CSTConfig

__all__ = ["SEGMENTATION", "MERGE", "MERGE_PRIOR", "PAPER_MERGE_PRIOR", "RANGES",
           "ALIGNMENT_VARIANCE", "pinball_config"]

SEGMENTATION: dict[str, Any] = {
    "expected_length": 100.0, "max_particles": 50, "resample_to": 30,
    "delta": 1e-4, "gamma": 1.0, "sigma2_v": 15.0**2, "beta_v": 1e-4,
}
"""Section 5.2's segmentation settings (N and M as corrected above)."""

ALIGNMENT_VARIANCE = 0.5**2
"""Variance of the alignment bias's isotropic Gaussians (scaled state space)."""

PAPER_MERGE_PRIOR: dict[str, float] = {"sigma2_v": 15.0**2, "beta_v": 1e-4}
"""The segmentation's noise prior, which Section 5.2 implies for merging too (it names no other).
With it no pair merges, with or without the bias: on noise-free simulated returns a flat prior
lets each hypothesis fit its own noise variance (docs/paper.md, "What the merge prior sees";
docs/pinball.md)."""

MERGE_PRIOR: dict[str, float] = {"sigma2_v": 15.0**2, "beta_v": 1000.0}
"""The merge noise prior used: the same expected noise variance (15^2) held with confidence
(beta_v = 1000 pseudo-observations), so that "merged" and "separate" are judged against the same
noise level rather than each fitting its own (docs/paper.md; the Red Room uses the same
device)."""

MERGE: dict[str, Any] = {"order": 3, "delta": 1e-4, **MERGE_PRIOR,
                         "alignment_variance": ALIGNMENT_VARIANCE}
"""Merging: the 3rd-order Fourier basis, :data:`MERGE_PRIOR`, the alignment bias's variance."""

RANGES = [[0.0, 1.0], [0.0, 1.0], [-1.5, 1.5], [-1.5, 1.5]]
"""Declared ranges of x, y, xdot, ydot."""


def pinball_config(seed: int = 0, merge: dict[str, Any] | None = None,
                   **settings: Any) -> CSTConfig:
    """The Pinball :class:`~cst_bayes.CSTConfig`.

    Args:
        seed: the online detector's seed.
        merge: overrides of :data:`MERGE`.
        **settings: overrides of :data:`SEGMENTATION`.
    """
    ball = {"name": "ball", "columns": ["x", "y", "xdot", "ydot"], "basis": "fourier",
            "order": 1, "ranges": RANGES}
    return CSTConfig.from_defaults(SEGMENTATION, MERGE, overrides=settings,
                                   merge_overrides=merge, seed=seed, abstractions=(ball,))
