"""Deliberately broken plugins, each with one subtle bug, for the conformance kit's own tests.

Not installed: ``tests/test_testing.py`` puts ``tests/broken_plugins`` on ``sys.path``, where
``cst_broken-0.1.dist-info/entry_points.txt`` registers them. Each one passes every property of
:mod:`cst_bayes.testing` but one, named in its docstring.
"""

import jax.numpy as jnp
import numpy as np

from cst_bayes.abstractions.fourier import Fourier
from cst_bayes.errors import DemonstrationError
from cst_bayes.models.bayes_linear import BayesLinear, BayesLinearStats


class DroppedDiscount(BayesLinear):
    """Figure 6 with the discount dropped from the feature trace (``z = phi_t`` instead of
    ``gamma z + phi_t``): returns regress on the current features only. Caught by
    ``incremental_matches_batch`` (the statistic ``b``)."""

    example_config = BayesLinear.example_config

    def update(self, stats, phi_t, r_t):
        out = super().update(stats, phi_t, r_t)
        z = phi_t  # the bug: the trace forgets earlier steps
        return out._replace(z=z, b=stats.b + r_t * z)


class PaddingSensitive(BayesLinear):
    """Eq. 12 with the normaliser as printed, ``delta^m`` instead of ``|D|^(1/2) =
    delta^(m/2)`` (errata): a zero-padded column changes the evidence by ``log(delta) / 2``.
    Caught by ``zero_padding_invariance``."""

    example_config = BayesLinear.example_config

    def _log_evidence(self, m, logdet, y, n):
        return super()._log_evidence(m, logdet, y, n) + 0.5 * m * jnp.log(self.delta)


class FirstColumnRange(Fourier):
    """A Fourier basis whose range check reads only the first column: a value outside the
    second column's declared range is silently extrapolated. Caught by
    ``out_of_range_rejected_unless_clip``."""

    example_config = {"name": "kit", "columns": ["a", "b"], "order": 2,
                      "ranges": [[0.0, 1.0], [-2.0, 3.0]]}

    def check_states(self, states):
        lo, hi = self.ranges[0]
        column = np.asarray(states)[:, 0]
        if not self.clip and ((column < lo) | (column > hi)).any():
            raise DemonstrationError(f"abstraction {self.name!r}: column {self.columns[0]!r} "
                                     f"leaves its declared range [{lo}, {hi}]")


__all__ = ["BayesLinearStats", "DroppedDiscount", "FirstColumnRange", "PaddingSensitive"]
