"""The boundary (overlap) test that gates every merge (Section 4).

Before two segments are compared by Eq. 12 versus Eq. 15, the paper runs "a fast boundary test
to ensure that the trajectory pairs actually overlap in state space": two spatially disjoint
segments can often be fit simultaneously by one flexible value function with very low error, so
the evidence alone may wrongly suggest a merge.

An overlap test is any function ``test(states_a, states_b) -> bool`` of two ``(n, d)`` arrays of
abstraction states (the states of every segment already in a skill, stacked, against the states
of the candidate segment). The states are the abstraction's *scaled* state: each column mapped
to [0, 1] by the range the abstraction declares
(:func:`~cst_bayes.trees.states.abstraction_states`), or the raw column
values for an abstraction that declares no ranges. The alignment bias and the tree plots use the
same space.

Built in (the ``[merge] overlap`` config key names one):

* ``bounding_box`` (the default): the axis-aligned bounding boxes of the two state sets
  intersect, i.e. for every state variable the intervals ``[min, max]`` of the two sets share at
  least one point. It needs only each segment's per-column minimum and maximum.
* ``none``: always passes (no boundary test; Eq. 12 decides alone, with the paper's caveat).

Both are entries of the ``cst_bayes.overlap_tests`` entry-point group; a third-party package adds
one there and a config names it (``[merge] overlap = "my_test"``). The Python API also takes a
callable directly (``merge_chain(..., overlap=fn)``).

>>> import numpy as np
>>> a = np.array([[0.0, 0.0], [0.4, 0.5]])
>>> bounding_box(a, np.array([[0.3, 0.4], [0.9, 0.9]]))
True
>>> bounding_box(a, np.array([[0.6, 0.0], [0.9, 0.5]]))
False
>>> overlap_test("bounding_box") is bounding_box
True
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from cst_bayes import plugins
from cst_bayes.errors import ConfigError, DemonstrationError, PluginError

__all__ = ["OverlapTest", "bounding_box", "no_overlap_test", "overlap_test"]

OverlapTest = Callable[[np.ndarray, np.ndarray], bool]
"""``test(states_a (n_a, d), states_b (n_b, d)) -> bool``: may the two segments merge?"""


def bounding_box(states_a: np.ndarray, states_b: np.ndarray) -> bool:
    """True when the axis-aligned bounding boxes of the two state sets intersect.

    Args:
        states_a: ``(n_a, d)`` states of one skill's segments.
        states_b: ``(n_b, d)`` states of the candidate segment.

    Returns:
        True iff ``max(min_a, min_b) <= min(max_a, max_b)`` in every column (touching boxes
        intersect). A state set with no rows overlaps nothing.
    """
    a = np.asarray(states_a, dtype=float)
    b = np.asarray(states_b, dtype=float)
    if a.ndim != 2 or b.ndim != 2 or a.shape[1] != b.shape[1]:
        raise DemonstrationError(f"bounding_box needs two (n, d) state arrays with equal d (the "
                                 f"same abstraction's columns), got {a.shape} and {b.shape}")
    if a.shape[0] == 0 or b.shape[0] == 0:
        return False
    lo = np.maximum(a.min(axis=0), b.min(axis=0))
    hi = np.minimum(a.max(axis=0), b.max(axis=0))
    return bool(np.all(lo <= hi))


def no_overlap_test(states_a: np.ndarray, states_b: np.ndarray) -> bool:
    """Always True: merging is decided by the evidence alone (no boundary test)."""
    return True


def overlap_test(spec: str | OverlapTest) -> OverlapTest:
    """Resolve ``[merge] overlap``: the name of a ``cst_bayes.overlap_tests`` entry, or a callable.

    Raises:
        ConfigError: neither a name nor a callable.
        PluginError: an unknown name (the message lists the installed ones) or a broken plugin.
    """
    if callable(spec):
        return spec
    if not isinstance(spec, str):
        raise ConfigError(f"[merge] overlap must be the name of an overlap test, got {spec!r}")
    return plugins.load(plugins.OVERLAP_TESTS, spec, error=PluginError)
