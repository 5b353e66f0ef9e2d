"""The corridor task's CST configuration (Section 6.1 of the paper).

Six abstractions, one per pairing of a marker colour with a motor set:

* ``torso-{c}``: the torso's (distance cm, angle rad) to the colour's marker, motor ``torso``;
* ``hand-{c}``: the hand-to-marker difference (dx, dy, dz) cm, motor ``hand``;

for c in purple, orange, yellow; each a 1st-order Fourier basis. The motor column is on (a
switch of motor mode is a changepoint, footnote 6), the reward is -1 per 1/8 s step.

**Declared ranges** as in the Red Room (:mod:`cst_bayes.domains.red_room.config`):
distances and hand differences over ``[-2D, 2D]`` (``D`` the world's diagonal), angles over
``[-2 pi, 2 pi]``, so that every visited value lies in the middle of its range, where the
1st-order basis is close to linear.

**Settings** (:data:`PAPER_SEGMENTATION`, :data:`PAPER_MERGE`): k = 50, N = 120, M = 60,
sigma_v^2 = 8^2, beta_v = 1e-5 with a 1st-order basis for segmentation; a 5th-order basis with
sigma_v^2 = 90^2, beta_v = 1e-5 for merging. Section 6.1 gives no weight-prior ``delta``; the
Red Room's 1e-4 (the weight prior's precision, docs/paper.md) is used. The wait-skill
tolerance is in cm / rad of the abstraction's columns: noisy sensors need a tolerance above the
noise's spread.

>>> config = corridor_config()
>>> [a["name"] for a in config.abstractions]
['torso-purple', 'torso-orange', 'torso-yellow', 'hand-purple', 'hand-orange', 'hand-yellow']
>>> config.expected_length, config.model_options["sigma2_v"], config.merge.order
(50.0, 64.0, 5)
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

from cst_bayes.config import CSTConfig
from cst_bayes.domains.corridor.sim import ACTION_COLUMNS
from cst_bayes.domains.corridor.world import COLOURS, WORLD_BOUNDS_CM

__all__ = ["PAPER_SEGMENTATION", "PAPER_MERGE", "SEGMENTATION", "MERGE", "WORLD_DIAGONAL",
           "abstraction_tables", "corridor_config"]

(_x0, _x1), (_y0, _y1), (_z0, _z1) = WORLD_BOUNDS_CM
WORLD_DIAGONAL = float(math.ceil(math.sqrt((_x1 - _x0) ** 2 + (_y1 - _y0) ** 2
                                           + (_z1 - _z0) ** 2) / 10) * 10)
"""D (cm): no logged distance or hand difference exceeds it."""

PAPER_SEGMENTATION: dict[str, Any] = {
    "expected_length": 50.0, "max_particles": 120, "resample_to": 60,
    "delta": 1e-4, "gamma": 1.0, "sigma2_v": 8.0**2, "beta_v": 1e-5,
}
"""Section 6.1's segmentation settings (``delta`` from the Red Room, see the module doc)."""
PAPER_MERGE: dict[str, Any] = {"order": 5, "delta": 1e-4, "sigma2_v": 90.0**2, "beta_v": 1e-5}
"""Section 6.1's merge settings."""
SEGMENTATION: dict[str, Any] = dict(PAPER_SEGMENTATION)
"""The segmentation settings used."""
MERGE: dict[str, Any] = {**PAPER_MERGE, "beta_v": 1000.0, "wait_tolerance": 6.0}
"""The merge settings used: the paper's basis and sigma_v^2 = 90^2, an informative noise prior
(beta_v = 1000 instead of 1e-5), and the wait tolerance (cm or rad of an abstraction's
columns: a standing robot's filtered readings move by 2-4 cm at most; a moving one covers
more than 6 cm in three steps).

Why beta_v: with the paper's flat prior each hypothesis fits its own noise variance, and the
separate hypothesis (twice the weights) fits nearly noise-free simulated returns so much more
tightly that chains which should merge do not. An informative prior judges both hypotheses
against the same expected noise (docs/paper.md, "What the merge prior sees"; the evidence for
this domain is in docs/corridor.md)."""


def abstraction_tables(order: int = 1) -> list[dict[str, Any]]:
    """The six ``[[abstraction]]`` tables with a Fourier basis of ``order``."""
    d = 2.0 * WORLD_DIAGONAL
    out = []
    for c in COLOURS:
        out.append({"name": f"torso-{c}", "columns": [f"torso_{c}_dist", f"torso_{c}_angle"],
                    "basis": "fourier", "order": order, "motor": "torso",
                    "ranges": [[-d, d], [-2 * math.pi, 2 * math.pi]]})
    for c in COLOURS:
        out.append({"name": f"hand-{c}",
                    "columns": [f"hand_{c}_dx", f"hand_{c}_dy", f"hand_{c}_dz"],
                    "basis": "fourier", "order": order, "motor": "hand",
                    "ranges": [[-d, d]] * 3})
    return out


def corridor_config(seed: int = 0, merge: Mapping[str, Any] | None = None,
                    **settings: Any) -> CSTConfig:
    """The corridor :class:`~cst_bayes.CSTConfig`.

    Args:
        seed: the online detector's seed.
        merge: overrides of :data:`MERGE`.
        **settings: overrides of :data:`SEGMENTATION` (``expected_length``, ``sigma2_v``, ...).
    """
    return CSTConfig.from_defaults(
        SEGMENTATION, MERGE, overrides=settings, merge_overrides=merge, seed=seed,
        motor_column="motor_mode", action_columns=tuple(ACTION_COLUMNS),
        abstractions=tuple(abstraction_tables(1)))
