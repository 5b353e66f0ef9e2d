"""The Red Room's CST configuration (Section 7 of the paper): seven abstractions, the motor
rule, the priors of segmentation and merging.

Abstractions (Section 6.1: a salient object paired with a motor set):

* ``torso-{o}`` for o in button, handle, entrance, switch: the torso's (distance, angle) to the
  object, motor mode ``torso``;
* ``hand-{o}`` for o in button, handle, switch: the hand's 3-D difference to the object, motor
  mode ``hand``.

Each is a 1st-order Fourier basis (m = 4 for the torso, 8 for the hand) over its declared
ranges; the motor column is on, so a change of motor mode forces a changepoint and only the
abstractions of the current mode may explain a step.

**Declared ranges.** A 1st-order Fourier feature ``cos(pi x)`` of a variable scaled to
``x in [0, 1]`` is closest to linear around ``x = 1/2`` and flat at the ends. Every logged
distance lies in ``[0, D]`` (``D``, the world's diagonal, from
:func:`~cst_bayes.domains.red_room.declared_ranges`) and every hand difference in ``[-D, D]``;
declaring distances over ``[-D, D]`` and angles over ``[-2 pi, 2 pi]`` (ranges that contain
every value, symmetric about zero) puts all visited values in the middle half of each range,
where the basis is close to ``{1, d, angle, (d/D + angle/2pi)^2}``: a return that is affine in
the object's distance and angle, which each phase of the innate controllers produces, is then
fitted by one segment. Over ``[0, D] x [-pi, pi]`` the same returns are curved in the features
and long phases split (docs/red_room.md, "Sensitivity").

**Settings.** The paper's: k = 150, N = 120, M = 60, sigma_v^2 = 60^2, beta_v = 1e-6, gamma = 1
and the weight-prior precision delta = 1e-4 for segmentation; a 5th-order Fourier basis with
sigma_v^2 = 500^2, beta_v = 1e-6 for merging.

>>> config = red_room_config()
>>> [a["name"] for a in config.abstractions][:2], config.motor_column
(['torso-button', 'torso-handle'], 'motor_mode')
>>> config.build_library().num_features, config.build_merge_library().num_features
(8, 216)
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

from cst_bayes.config import CSTConfig
from cst_bayes.domains.red_room.recorder import declared_ranges
from cst_bayes.domains.red_room.room import OBJECTS, TOUCHABLE

__all__ = ["SEGMENTATION", "MERGE", "PAPER_SEGMENTATION", "torso_ranges", "hand_ranges",
           "abstraction_tables", "red_room_config", "WORLD_DIAGONAL"]

WORLD_DIAGONAL = float(declared_ranges()["torso_button_dist"][1])
"""D: no logged distance or hand difference exceeds it (cm)."""

PAPER_SEGMENTATION: dict[str, Any] = {
    "expected_length": 150.0, "max_particles": 120, "resample_to": 60,
    "delta": 1e-4, "gamma": 1.0, "sigma2_v": 60.0**2, "beta_v": 1e-6,
}
"""The paper's Section 7 segmentation settings (``delta`` from Section 6.1's experiments)."""

SEGMENTATION: dict[str, Any] = dict(PAPER_SEGMENTATION)
"""The segmentation settings used: the paper's, unchanged (docs/red_room.md gives the grid of
neighbouring settings and how many demonstrations each reproduces)."""

MERGE: dict[str, Any] = {"order": 5, "delta": 1e-4, "sigma2_v": 500.0**2, "beta_v": 1e-6}
"""The merge settings (the paper's Section 7 values)."""


DISTANCE_SCALE = 2.0
"""Distances and hand differences are declared over ``[-s D, s D]`` with ``s`` this scale."""


def torso_ranges() -> dict[str, tuple[tuple[float, float], tuple[float, float]]]:
    """Declared (distance cm, angle rad) ranges of each torso abstraction: ``[-2D, 2D]`` and
    ``[-2 pi, 2 pi]``."""
    d = DISTANCE_SCALE * WORLD_DIAGONAL
    return {o: ((-d, d), (-2 * math.pi, 2 * math.pi)) for o in OBJECTS}


def hand_ranges() -> dict[str, tuple[tuple[float, float], ...]]:
    """Declared (dx, dy, dz) ranges (cm) of each hand abstraction: ``[-2D, 2D]`` each."""
    d = DISTANCE_SCALE * WORLD_DIAGONAL
    return {o: ((-d, d),) * 3 for o in TOUCHABLE}


def abstraction_tables(order: int = 1,
                       torso: Mapping[str, Sequence[Sequence[float]]] | None = None,
                       hand: Mapping[str, Sequence[Sequence[float]]] | None = None
                       ) -> list[dict[str, Any]]:
    """The seven ``[[abstraction]]`` tables (Fourier basis of ``order``).

    Args:
        order: the Fourier order.
        torso: per-object (distance, angle) ranges (default :func:`torso_ranges`).
        hand: per-object (dx, dy, dz) ranges (default :func:`hand_ranges`).
    """
    torso = torso_ranges() if torso is None else torso
    hand = hand_ranges() if hand is None else hand
    out = []
    for o in OBJECTS:
        out.append({"name": f"torso-{o}", "columns": [f"torso_{o}_dist", f"torso_{o}_angle"],
                    "basis": "fourier", "order": order, "motor": "torso",
                    "ranges": [[float(lo), float(hi)] for lo, hi in torso[o]]})
    for o in TOUCHABLE:
        out.append({"name": f"hand-{o}",
                    "columns": [f"hand_{o}_dx", f"hand_{o}_dy", f"hand_{o}_dz"],
                    "basis": "fourier", "order": order, "motor": "hand",
                    "ranges": [[float(lo), float(hi)] for lo, hi in hand[o]]})
    return out


def red_room_config(seed: int = 0, merge: Mapping[str, Any] | None = None,
                    torso: Mapping[str, Sequence[Sequence[float]]] | None = None,
                    hand: Mapping[str, Sequence[Sequence[float]]] | None = None,
                    **settings: Any) -> CSTConfig:
    """The Red Room :class:`~cst_bayes.CSTConfig`.

    Args:
        seed: the online detector's seed.
        merge: overrides of :data:`MERGE` (``order``, ``delta``, ``sigma2_v``, ``beta_v``, and
            the other ``[merge]`` keys).
        torso: per-object torso ranges (default :func:`torso_ranges`).
        hand: per-object hand ranges (default :func:`hand_ranges`).
        **settings: overrides of :data:`SEGMENTATION` (``expected_length``, ``delta``, ...).
    """
    return CSTConfig.from_defaults(
        SEGMENTATION, MERGE, overrides=settings, merge_overrides=merge, seed=seed,
        motor_column="motor_mode", abstractions=tuple(abstraction_tables(1, torso, hand)))
