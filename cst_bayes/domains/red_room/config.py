"""The Red Room's CST configuration (Section 7): seven abstractions, the motor rule, the priors.

Abstractions (Section 6.1: a salient object paired with a motor set):

* ``torso-{o}`` for o in button, handle, entrance, switch: the torso's (distance, angle) to
  the object, motor mode ``torso``;
* ``hand-{o}`` for o in button, handle, switch: the hand's 3-D difference to the object,
  motor mode ``hand``.

Each is a 1st-order Fourier basis (m = 4 for the torso, 8 for the hand) over declared ranges;
the motor column is on, so a change of motor mode forces a changepoint and only the abstractions
of the current mode may explain a step.
"""

from __future__ import annotations

import math
from typing import Any

from cst_bayes.config import CSTConfig, MergeConfig
from cst_bayes.domains.red_room.room import OBJECTS, TOUCHABLE

__all__ = ["TORSO_RANGES", "HAND_RANGES", "SEGMENTATION", "MERGE", "abstraction_tables",
           "red_room_config"]

TORSO_RANGES: dict[str, tuple[tuple[float, float], tuple[float, float]]] = {
    o: ((0.0, 720.0), (-math.pi, math.pi)) for o in OBJECTS}
"""Declared (distance cm, angle rad) ranges of each torso abstraction."""
HAND_RANGES: dict[str, tuple[tuple[float, float], ...]] = {
    o: ((-720.0, 720.0), (-720.0, 720.0), (-720.0, 720.0)) for o in TOUCHABLE}
"""Declared (dx, dy, dz) ranges (cm) of each hand abstraction."""

SEGMENTATION: dict[str, Any] = {
    "expected_length": 150.0, "max_particles": 120, "resample_to": 60,
    "delta": 1e-4, "gamma": 1.0, "sigma2_v": 60.0**2, "beta_v": 1e-6,
}
"""The segmentation settings (the paper's Section 7 values)."""
MERGE: dict[str, Any] = {"order": 5, "delta": 1e-4, "sigma2_v": 500.0**2, "beta_v": 1e-6}
"""The merge settings (the paper's Section 7 values)."""


def abstraction_tables(order: int = 1, torso_ranges=None, hand_ranges=None
                       ) -> list[dict[str, Any]]:
    """The seven ``[[abstraction]]`` tables."""
    torso_ranges = TORSO_RANGES if torso_ranges is None else torso_ranges
    hand_ranges = HAND_RANGES if hand_ranges is None else hand_ranges
    out = []
    for o in OBJECTS:
        out.append({"name": f"torso-{o}", "columns": [f"torso_{o}_dist", f"torso_{o}_angle"],
                    "basis": "fourier", "order": order, "motor": "torso",
                    "ranges": [list(r) for r in torso_ranges[o]]})
    for o in TOUCHABLE:
        out.append({"name": f"hand-{o}",
                    "columns": [f"hand_{o}_dx", f"hand_{o}_dy", f"hand_{o}_dz"],
                    "basis": "fourier", "order": order, "motor": "hand",
                    "ranges": [list(r) for r in hand_ranges[o]]})
    return out


def red_room_config(seed: int = 0, merge: dict[str, Any] | None = None,
                    torso_ranges=None, hand_ranges=None, **settings: Any) -> CSTConfig:
    """The Red Room :class:`~cst_bayes.CSTConfig`.

    Args:
        seed: the online detector's seed.
        merge: overrides of :data:`MERGE`.
        torso_ranges, hand_ranges: overrides of the declared ranges.
        **settings: overrides of :data:`SEGMENTATION` (``expected_length``, ``delta``, ...).
    """
    seg = {**SEGMENTATION, **settings}
    engine = {k: seg.pop(k) for k in ("expected_length", "max_particles", "resample_to")}
    mrg = {**MERGE, **(merge or {})}
    order = mrg.pop("order")
    return CSTConfig(
        **engine, model_options=seg, seed=seed, reward_column="reward",
        motor_column="motor_mode",
        abstractions=tuple(abstraction_tables(1, torso_ranges, hand_ranges)),
        merge=MergeConfig(order=order, model_options=mrg))
