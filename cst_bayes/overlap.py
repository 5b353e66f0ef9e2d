"""The boundary (overlap) test that gates every merge (Section 4).

Before two segments are compared by Eq. 12 versus Eq. 15, the paper runs "a fast boundary test
to ensure that the trajectory pairs actually overlap in state space": two spatially disjoint
segments can often be fit simultaneously by one flexible value function with very low error, so
the evidence alone may wrongly suggest a merge.

An overlap test is any function ``test(states_a, states_b) -> bool`` of two ``(n, d)`` arrays of
abstraction states (the states of every segment already in a skill, stacked, against the states
of the candidate segment). The states are the abstraction's *scaled* state: each column mapped
to [0, 1] by the range the abstraction declares (:func:`abstraction_states`), or the raw column
values for an abstraction that declares no ranges. The alignment bias and the tree plots use the
same space.

Built in (the ``[merge] overlap`` config key names one):

* ``bounding_box`` (the default): the axis-aligned bounding boxes of the two state sets
  intersect, i.e. for every state variable the intervals ``[min, max]`` of the two sets share at
  least one point. It needs only each segment's per-column minimum and maximum.
* ``none``: always passes (no boundary test; Eq. 12 decides alone, with the paper's caveat).

A third-party test is named ``"package.module:function"`` in the config, or registered at run
time with :func:`register_overlap_test`.

>>> import numpy as np
>>> a = np.array([[0.0, 0.0], [0.4, 0.5]])
>>> bounding_box(a, np.array([[0.3, 0.4], [0.9, 0.9]]))
True
>>> bounding_box(a, np.array([[0.6, 0.0], [0.9, 0.5]]))
False
>>> get_overlap_test("bounding_box") is bounding_box
True
"""

from __future__ import annotations

import importlib
from collections.abc import Callable

import numpy as np

from cst_bayes.errors import ConfigError, PluginError

__all__ = ["abstraction_states", "OverlapTest", "bounding_box", "no_overlap_test",
           "get_overlap_test", "register_overlap_test", "OVERLAP_TESTS"]

def abstraction_states(abstraction, demo) -> np.ndarray:
    """The abstraction's scaled state ``(T, d)`` along a demonstration.

    Each of the abstraction's columns is mapped to [0, 1] by the ``ranges`` the abstraction
    declares (the Fourier and polynomial bases do), so that one variance or tolerance means the
    same in every column. An abstraction without ``ranges`` gives its raw column values.

    Args:
        abstraction: an :class:`~cst_bayes.Abstraction`.
        demo: a :class:`~cst_bayes.Demonstration` that has the abstraction's columns.
    """
    states = np.asarray(demo.states(abstraction.columns), dtype=float)
    ranges = getattr(abstraction, "ranges", None)
    if ranges is None or len(ranges) != len(abstraction.columns):
        return states
    lo = np.array([r[0] for r in ranges], dtype=float)
    hi = np.array([r[1] for r in ranges], dtype=float)
    return (states - lo) / (hi - lo)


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
        raise ValueError(f"bounding_box needs two (n, d) arrays with equal d, got {a.shape} "
                         f"and {b.shape}")
    if a.shape[0] == 0 or b.shape[0] == 0:
        return False
    lo = np.maximum(a.min(axis=0), b.min(axis=0))
    hi = np.minimum(a.max(axis=0), b.max(axis=0))
    return bool(np.all(lo <= hi))


def no_overlap_test(states_a: np.ndarray, states_b: np.ndarray) -> bool:
    """Always True: merging is decided by the evidence alone (no boundary test)."""
    return True


OVERLAP_TESTS: dict[str, OverlapTest] = {"bounding_box": bounding_box, "none": no_overlap_test}
"""The registered overlap tests, by config name."""


def register_overlap_test(name: str, test: OverlapTest) -> None:
    """Make ``test`` available as ``[merge] overlap = "<name>"``."""
    if not isinstance(name, str) or not name or ":" in name:
        raise ConfigError(f"overlap test name must be a non-empty string without ':', got {name!r}")
    if not callable(test):
        raise PluginError(f"overlap test {name!r} must be callable, got {test!r}")
    OVERLAP_TESTS[name] = test


def get_overlap_test(spec: str | OverlapTest) -> OverlapTest:
    """Resolve ``[merge] overlap``: a registered name, ``"module:function"``, or a callable.

    Raises:
        ConfigError: an unknown name.
        PluginError: a ``module:function`` that cannot be imported or is not callable.
    """
    if callable(spec):
        return spec
    if not isinstance(spec, str):
        raise ConfigError(f"[merge] overlap must be a name or 'module:function', got {spec!r}")
    if spec in OVERLAP_TESTS:
        return OVERLAP_TESTS[spec]
    if ":" not in spec:
        raise ConfigError(f"[merge] overlap: unknown test {spec!r}; built in: "
                          f"{sorted(OVERLAP_TESTS)}, or give 'package.module:function'")
    module, _, attr = spec.partition(":")
    try:
        fn = getattr(importlib.import_module(module), attr)
    except (ImportError, AttributeError) as exc:
        raise PluginError(f"[merge] overlap: cannot load {spec!r}: {exc}") from exc
    if not callable(fn):
        raise PluginError(f"[merge] overlap: {spec!r} is {fn!r}, not a function")
    return fn
