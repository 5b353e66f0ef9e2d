"""Generate tests/fixtures/hildensia_changepoint.npz with hildensia's changepoint library.

Run once, with the optional ``bench`` extra installed (``bayesian-changepoint-detection==0.2.dev1``
and its undeclared dependency ``decorator``; this release is pure numpy/scipy, torch is not
used)::

    python benchmarks/make_hildensia_fixture.py

Nothing of cst_bayes is imported: every number in the fixture comes from the peer library (its
Fearnhead backward recursion ``offline_changepoint_detection``, its Adams-MacKay online
recursion ``online_changepoint_detection`` and its conjugate Normal-Gamma ``StudentT``
predictive). Peculiarities of 0.2.dev1, and how this script handles them:

* it imports ``scipy.misc.comb`` and ``scipy.misc.logsumexp``, removed from SciPy years ago: a
  stub module ``scipy.misc`` pointing at ``scipy.special`` is installed before the import;
* its offline Gaussian likelihood is not a marginal likelihood (it scores every point with the
  predictive of the *whole* segment) and its off-by-one slicing (``s += 1`` on top of the
  caller's ``s + 1``) adds a point: we do not use it. The offline likelihood of a segment is
  instead the chain rule over the library's own ``StudentT`` predictive densities (exact for the
  Normal-Gamma model);
* its changepoint-position output ``Pcp`` pairs the segment-length prior with reversed indices
  (``g[0:t-j+1]`` against segment starts ``j..t``) and uses ``g[t]`` for a first segment of
  length ``t + 1``; both are harmless for its constant prior only, so ``Pcp`` is not stored.
  The changepoint probabilities are computed from the library's backward messages ``Q`` and
  its log evidence of every prefix, ``P(changepoint at t) = p * exp(Z[0:t] + Q[t] - Q[0])``
  (for a geometric prior, a changepoint at t is independent of the data before t).
* the segment-length prior function is called at length 0 when building the cumulative ``G``;
  we return 0 there, so that ``1 - G`` is the survival of the last segment.
"""

from __future__ import annotations

import json
import sys
import types
import warnings
from functools import partial
from pathlib import Path

import numpy as np
import scipy
import scipy.special

_stub = types.ModuleType("scipy.misc")
_stub.comb = scipy.special.comb
_stub.logsumexp = scipy.special.logsumexp
sys.modules["scipy.misc"] = _stub

from bayesian_changepoint_detection import __version__ as bcd_version  # noqa: E402
from bayesian_changepoint_detection.offline_changepoint_detection import (  # noqa: E402
    offline_changepoint_detection,
)
from bayesian_changepoint_detection.online_changepoint_detection import (  # noqa: E402
    StudentT,
    constant_hazard,
    online_changepoint_detection,
)

OUT = Path(__file__).resolve().parents[1] / "tests" / "fixtures" / "hildensia_changepoint.npz"

# The series: a constant mean with two jumps, seeded.
SEED, N = 20121213, 120
P = 1 / 40  # geometric changepoint probability (hazard)
ALPHA, BETA, KAPPA, MU = 1.0, 1.0, 0.1, 0.0  # Normal-Gamma prior of the library's StudentT


def series() -> np.ndarray:
    rng = np.random.default_rng(SEED)
    means = np.repeat([0.0, 2.5, -1.0], [45, 35, 40])
    return means + rng.normal(0.0, 1.0, N)


def log_predictive_table(data: np.ndarray) -> np.ndarray:
    """``LP[i, r]`` = log density of ``data[i]`` given the ``r`` points before it (StudentT)."""
    model = StudentT(ALPHA, BETA, KAPPA, MU)
    table = np.full((len(data), len(data)), -np.inf)
    for i, x in enumerate(data):
        table[i, : i + 1] = np.log(model.pdf(x))
        model.update_theta(x)
    return table


def main() -> None:
    data = series()
    lp = log_predictive_table(data)

    def segment_log_likelihood(_data, t, s):
        # log p(data[t:s]) by the chain rule over the library's predictive densities
        i = np.arange(t, s)
        return float(np.sum(lp[i, i - t]))

    def geometric(length):
        return 0.0 if length == 0 else P * (1 - P) ** (length - 1)

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # log(0) at length 0 is intended
        Q, _, _ = offline_changepoint_detection(data, geometric, segment_log_likelihood)
        prefix = np.zeros(N)  # log p(data[0:t]) for t = 1..N-1 (index t)
        for t in range(1, N):
            q_t, _, _ = offline_changepoint_detection(data[:t], geometric,
                                                      segment_log_likelihood)
            prefix[t] = q_t[0]
    cp = np.ones(N)
    cp[1:] = P * np.exp(prefix[1:] + Q[1:] - Q[0])
    R, _ = online_changepoint_detection(data, partial(constant_hazard, 1 / P),
                                        StudentT(ALPHA, BETA, KAPPA, MU))
    provenance = {
        "package": "bayesian-changepoint-detection", "version": bcd_version,
        "numpy": np.__version__, "scipy": scipy.__version__, "python": sys.version.split()[0],
        "script": "benchmarks/make_hildensia_fixture.py", "seed": SEED, "n": N, "p": P,
        "alpha": ALPHA, "beta": BETA, "kappa": KAPPA, "mu": MU,
    }
    OUT.parent.mkdir(parents=True, exist_ok=True)
    np.savez_compressed(OUT, data=data, log_backward=Q, log_evidence=Q[0],
                        log_evidence_prefix=prefix, changepoint_prob=cp, run_length=R,
                        provenance=json.dumps(provenance))
    print(f"wrote {OUT}: log evidence {Q[0]:.6f}, top changepoints "
          f"{np.argsort(cp[1:])[::-1][:4] + 1}")


if __name__ == "__main__":
    main()
