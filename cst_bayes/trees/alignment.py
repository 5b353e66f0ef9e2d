"""The alignment bias for segmenting a demonstration in anticipation of a merge (Section 4).

:func:`~cst_bayes.trees.build.build_tree` segments the demonstrations one
after another; from the second on, the changepoint prior is multiplied by a mixture of isotropic
Gaussians (:class:`~cst_bayes.inference.bias.GaussianMixtureBias`, variance ``[merge]
alignment_variance``) centred at every changepoint of the chains already in the forest. The space
is each abstraction's *scaled* state (columns mapped to [0, 1] by their declared ranges,
:func:`~cst_bayes.trees.states.abstraction_states`): a changepoint at step ``c`` of an earlier
demonstration, ending a segment of abstraction ``a``, gives a centre at that demonstration's
scaled ``a``-state at ``c`` (the place that skill's goal was reached), and the new
demonstration's density at step ``t`` is evaluated on its own scaled ``a``-state at ``t``. All
centres have equal weight: ``log_bias[t] = log (1/K) sum_k N(sigma_{a_k}(s_t); c_k, var I)``.
"""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np
from jax.scipy.special import logsumexp

from cst_bayes.demonstration import Demonstration
from cst_bayes.errors import DemonstrationError
from cst_bayes.inference.bias import GaussianMixtureBias
from cst_bayes.runtime.precision import float64
from cst_bayes.trees.forest import SkillForest
from cst_bayes.trees.states import ScaledStates

__all__ = ["alignment_log_bias"]


@float64
def alignment_log_bias(forest: SkillForest, demo: Demonstration, library,
                       variance: float) -> np.ndarray:
    """The alignment bias for segmenting ``demo`` in anticipation of a merge (Section 4).

    Centres: every changepoint of every demonstration in ``forest`` (wait segments included),
    each in the scaled state space of the abstraction of the segment that ends there; see the
    module docstring. Returns ``(T,)`` log densities (zeros when there are no changepoints).
    """
    if demo.name in forest.demos:
        raise DemonstrationError(f"a demonstration named {demo.name!r} is already in the "
                                 "forest; give each demonstration a unique name")
    states = ScaledStates({**forest.demos, demo.name: demo}, library)
    per_demo: dict[str, list[tuple[int, int, str]]] = {}
    for node in forest.nodes.values():
        for s in node.segments:
            per_demo.setdefault(s.demo, []).append((s.start, s.end, node.abstraction))
    for w in forest.excised:
        per_demo.setdefault(w.demo, []).append((w.start, w.end, w.abstraction))
    centres: dict[str, list[np.ndarray]] = {}
    for name, segs in per_demo.items():
        segs.sort()
        for (_, end, abstraction), (start_next, _, _) in zip(segs[:-1], segs[1:], strict=True):
            c = start_next if start_next == end else end
            centres.setdefault(abstraction, []).append(states(name, abstraction)[c])
    K = sum(len(v) for v in centres.values())
    T = demo.num_steps
    if K == 0:
        return np.zeros(T)
    parts = []
    for abstraction, cs in centres.items():
        mix = GaussianMixtureBias(np.stack(cs), float(variance))
        own = states(demo.name, abstraction)
        parts.append(np.asarray(mix(own)) + np.log(len(cs) / K))
    return np.asarray(logsumexp(jnp.asarray(np.stack(parts)), axis=0))
