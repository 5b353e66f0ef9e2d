"""The noise prior of the segment models: footnote 4, read as a scaled inverse-chi^2."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from cst_bayes.errors import ConfigError

__all__ = ["ESTIMATED_BETA_V", "noise_prior", "robust_noise_variance"]

ESTIMATED_BETA_V = 1.0
"""``beta_v`` of a noise prior estimated from the data: one pseudo-observation at the
estimate, so the data of every segment still decide its own noise level."""


def noise_prior(sigma2_v: float, beta_v: float) -> tuple[float, float]:
    """Inverse-gamma noise prior ``(u, v)`` from an expected variance and a scaling parameter.

    The paper's footnote 4 prints ``u = sigma2_v + beta_v`` and ``v = beta_v / sigma2_v - 1``;
    for every setting the paper reports that gives ``v < 0`` (sigma2_v = 60^2, beta_v = 1e-6
    gives v = -1), which is not a valid inverse-gamma shape. We read it as a scaled
    inverse-chi^2 prior with ``beta_v`` degrees of freedom and scale ``sigma2_v``:
    ``sigma^2 ~ InvGamma(v/2, u/2)`` with ``v = beta_v`` and ``u = beta_v * sigma2_v``. The
    prior is centred on ``sigma2_v`` and flattens as ``beta_v -> 0``, which is exactly what the
    footnote describes.

    Args:
        sigma2_v: expected noise variance (> 0).
        beta_v: scaling parameter (> 0); smaller is flatter.

    Returns:
        ``(u, v)``.

    >>> noise_prior(3600.0, 1e-6)
    (0.0036, 1e-06)
    """
    for key, val in (("sigma2_v", sigma2_v), ("beta_v", beta_v)):
        if not (isinstance(val, int | float) and np.isfinite(val) and val > 0):
            raise ConfigError(f"{key} must be a finite number > 0, got {val!r}")
    return float(beta_v) * float(sigma2_v), float(beta_v)



def robust_noise_variance(signals: Sequence[np.ndarray]) -> float:
    """The noise variance of piecewise-smooth signals, from their step-to-step differences.

    Within a segment the difference ``y[t+1] - y[t]`` of a constant (or slowly varying) signal
    plus white noise of variance ``s2`` has variance ``2 s2``; a changepoint adds one outlying
    difference. The normal-consistent median absolute deviation of the differences
    (:func:`scipy.stats.median_abs_deviation`, ``scale="normal"``), pooled over the signals,
    ignores those outliers, and half its square estimates ``s2``.

    Args:
        signals: one 1-D array per demonstration (each with at least two steps).

    Returns:
        The estimate of ``s2``.

    Raises:
        ConfigError: no signal has two steps, or the differences have no spread (a constant or
            coarsely quantised signal), so no noise level can be read from them.

    >>> rng = np.random.default_rng(0)
    >>> y = np.r_[np.zeros(500), 5 * np.ones(500)] + rng.normal(0, 2.0, 1000)
    >>> round(robust_noise_variance([y]), 1)  # the true variance is 4
    3.7
    """
    from scipy.stats import median_abs_deviation

    diffs = [np.diff(np.asarray(y, dtype=float)) for y in signals]
    diffs = np.concatenate([d for d in diffs if d.size] or [np.empty(0)])
    if diffs.size == 0:
        raise ConfigError("cannot estimate the noise prior: no demonstration has two steps")
    s2 = float(median_abs_deviation(diffs, scale="normal")) ** 2 / 2.0
    if not (np.isfinite(s2) and s2 > 0):
        raise ConfigError("cannot estimate the noise prior from the data: the reward column's "
                          "step-to-step changes have no spread (a constant or quantised "
                          "signal); give sigma2_v and beta_v in [cst]")
    return s2
