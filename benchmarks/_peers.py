"""Peer changepoint detectors for ``bench_segment.py`` (the optional ``bench`` extra only).

* ruptures 1.1.10: ``Pelt`` and ``Dynp`` with ``CostLinear`` (least squares of the signal on
  the covariates, the same piecewise-linear model as cst_bayes' ``linear`` abstraction).
* hildensia's bayesian-changepoint-detection 0.2.dev1 (the pinned PyPI release): the offline
  recursion of Fearnhead (2006) and the online run-length filter of Adams and MacKay (2007), both
  with the Student-t (Normal-Gamma) likelihood of a segment's mean and variance, and a
  geometric / constant-hazard prior of expected length 150. That release predates its torch
  rewrite and imports names SciPy has since removed (``scipy.misc.comb``,
  ``scipy.misc.logsumexp``) and the ``decorator`` package; :func:`_shim_hildensia` supplies
  those three names (nothing else is patched).

Every function takes the benchmark's ``(y, x)`` arrays and returns the changepoints (segment
starts after 0) as a sorted list.
"""

from __future__ import annotations

import sys
import types
from functools import partial

import numpy as np


def _shim_hildensia() -> None:
    import scipy.misc
    import scipy.special

    for name in ("comb", "logsumexp"):
        if not hasattr(scipy.misc, name):
            setattr(scipy.misc, name, getattr(scipy.special, name))
    if "decorator" not in sys.modules:
        try:
            import decorator  # noqa: F401
        except ImportError:
            mod = types.ModuleType("decorator")

            def decorate(caller, func):
                def wrapped(*args, **kwargs):
                    return caller(func, *args, **kwargs)

                wrapped.__wrapped__ = func
                return wrapped

            mod.decorator = decorate
            sys.modules["decorator"] = mod


def import_all() -> None:
    """Import every peer module (so that a timed call does not pay for its imports)."""
    _shim_hildensia()
    import ruptures  # noqa: F401
    from bayesian_changepoint_detection import (  # noqa: F401
        offline_changepoint_detection,
        online_changepoint_detection,
    )


def ruptures_pelt(y, x, pen: float, jump: int = 5) -> list[int]:
    """ruptures ``Pelt(model="linear")`` (default ``min_size=2``; ``jump=5`` is ruptures'
    default, changepoints on multiples of 5; ``jump=1`` allows every position)."""
    import ruptures as rpt

    signal = np.column_stack([y, np.ones_like(x), x])
    ends = rpt.Pelt(model="linear", jump=jump).fit(signal).predict(pen=pen)
    return sorted(int(e) for e in ends[:-1])


def ruptures_dynp(y, x, n_bkps: int) -> list[int]:
    """ruptures ``Dynp(model="linear")`` given the true number of changepoints."""
    import ruptures as rpt

    signal = np.column_stack([y, np.ones_like(x), x])
    ends = rpt.Dynp(model="linear").fit(signal).predict(n_bkps=n_bkps)
    return sorted(int(e) for e in ends[:-1])


def hildensia_offline(y, x, expected_length: float = 150.0, truncate: float = -40.0) -> list[int]:
    """Fearnhead's offline recursion; changepoints where the posterior mass in a +-5 window
    around a local maximum of ``P(changepoint at t)`` exceeds 1/2."""
    _shim_hildensia()
    from bayesian_changepoint_detection import offline_changepoint_detection as off

    def prior(t):  # g[k] = P(length k + 1): keeps the package's cumulative G below 1
        return off.geometric_prior(t + 1, 1.0 / expected_length)

    _, _, pcp = off.offline_changepoint_detection(
        np.asarray(y, float), prior, off.gaussian_obs_log_likelihood, truncate=truncate
    )
    prob = np.exp(pcp).sum(axis=0)  # P(a changepoint after step t): a new segment at t + 1
    out = []
    for t in range(len(prob)):
        lo, hi = max(0, t - 5), min(len(prob), t + 6)
        if prob[t] == prob[lo:hi].max() and prob[lo:hi].sum() > 0.5 and prob[t] > 0:
            if not out or t + 1 - out[-1] > 5:
                out.append(t + 1)
    return out


def hildensia_online(y, x, expected_length: float = 150.0) -> list[int]:
    """Adams-MacKay BOCPD; the segmentation read back from the MAP run length at the last step,
    then at that segment's start, and so on (no tuning threshold)."""
    _shim_hildensia()
    from bayesian_changepoint_detection import online_changepoint_detection as onl

    y = np.asarray(y, float)
    likelihood = onl.StudentT(alpha=1.0, beta=1.0, kappa=0.01, mu=float(np.mean(y)))
    hazard = partial(onl.constant_hazard, expected_length)
    R, _ = onl.online_changepoint_detection(y, hazard, likelihood)
    run_length = R.argmax(axis=0)  # MAP run length after observing the first i points
    cps, i = [], len(y)
    while i > 0:
        start = i - int(run_length[i])
        if start >= i:  # a changepoint has just been declared: read the step before
            i -= 1
            continue
        if start <= 0:
            break
        cps.append(start)
        i = start
    return sorted(cps)
