"""Scaled abstraction states: the space of the overlap test, the alignment bias and the plots.

Each of an abstraction's columns is mapped to [0, 1] by the range it declares, so that one
variance or tolerance means the same in every column.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from cst_bayes.demonstration import Demonstration

__all__ = ["abstraction_states", "ScaledStates"]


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


class ScaledStates:
    """Scaled abstraction states of each (demonstration, abstraction), computed once.

    Args:
        demos: the demonstrations, by name.
        library: the abstraction library.
    """

    def __init__(self, demos: Mapping[str, Demonstration], library) -> None:
        self.demos, self.library, self._cache = demos, library, {}

    def __call__(self, demo: str, abstraction: str) -> np.ndarray:
        """The ``(T, d)`` scaled states of ``demo`` under ``abstraction``."""
        key = (demo, abstraction)
        if key not in self._cache:
            self._cache[key] = abstraction_states(self.library[abstraction], self.demos[demo])
        return self._cache[key]

    def of_node(self, node) -> np.ndarray:
        """The stacked states of every segment merged into a skill node."""
        return np.concatenate([self(s.demo, node.abstraction)[s.start:s.end]
                               for s in node.segments])
