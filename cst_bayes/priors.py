"""The noise prior of the segment models: footnote 4, read as a scaled inverse-chi^2."""

from __future__ import annotations

import numpy as np

from cst_bayes.errors import ConfigError

__all__ = ["noise_prior"]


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

