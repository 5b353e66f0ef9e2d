"""The twelve teleoperated demonstrations, some with perceptual data loss, and its detection.

Section 6.2: "Of the 12 demonstration trajectories gathered from the uBot, 3 had to be
discarded because of data loss due to excess perceptual noise." Here each run has, with
probability :data:`LOSS_PROBABILITY`, one or two stretches of 3-8 s in which the stereo matcher
fails (:mod:`.sensing`'s dropouts); which runs do is drawn from the seed, so the count varies
with it (the paper's 3 of 12 is one outcome; seeds 0-5 give 1, 5, 2, 3, 2, 2 of 12).

**Detection** (:func:`data_loss`) reads only what the robot logged: a run is discarded when no
marker was measured for more than :data:`MAX_BLIND` consecutive seconds. In the task every
phase has a marker in view (the door's before it opens, orange through the doorway, yellow
and then the panel through the turn), so a complete run is never blind for longer than a
second or so (the tests check the longest blind stretch of clean runs).

>>> runs = plan_runs(12, seed=0)
>>> len(runs), sum(bool(r.dropouts) for r in runs)
(12, 1)
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import pandas as pd

from cst_bayes.domains.corridor.operator import (
    Operator,
    OperatorFailed,
    draw_operator,
    draw_start,
    teleoperate,
)
from cst_bayes.domains.corridor.sim import Corridor
from cst_bayes.domains.corridor.world import COLOURS

__all__ = ["LOSS_PROBABILITY", "MAX_BLIND", "RunPlan", "Recorded", "plan_runs", "data_loss",
           "longest_blind", "record_demonstrations"]

LOSS_PROBABILITY = 0.25
"""Probability that a run suffers perceptual data loss."""
MAX_BLIND = 2.0
"""Longest tolerated stretch (s) with no marker measured."""


@dataclass(frozen=True)
class RunPlan:
    """What one run will be: operator, start pose, sensor seed, data-loss intervals."""

    index: int
    operator: Operator
    start: tuple[float, float, float]
    sensor_seed: int
    dropouts: tuple[tuple[int, int], ...]


@dataclass
class Recorded:
    """One recorded run.

    Attributes:
        name: ``demo{index}``.
        plan: how it was made.
        frame: the logged 8 Hz frame (None if the operator failed).
        usable: kept for CST.
        discard_reason: why not ("" when usable).
    """

    name: str
    plan: RunPlan
    frame: pd.DataFrame | None
    usable: bool
    discard_reason: str = ""
    extra: dict = field(default_factory=dict)


def plan_runs(n: int, seed: int = 0) -> list[RunPlan]:
    """Draw ``n`` runs (deterministic given ``seed``; run ``k`` does not depend on ``n``)."""
    plans = []
    for k, ss in enumerate(np.random.SeedSequence([seed, 16]).spawn(n)):
        rng = np.random.default_rng(ss)
        op = draw_operator(rng)
        start = draw_start(rng)
        dropouts: list[tuple[int, int]] = []
        if rng.random() < LOSS_PROBABILITY:
            for _ in range(int(rng.integers(1, 3))):
                a = int(rng.integers(30, 260))
                dropouts.append((a, a + int(rng.uniform(3.0, 8.0) * 8)))
        plans.append(RunPlan(k, op, start, int(rng.integers(2**31)), tuple(dropouts)))
    return plans


def longest_blind(frame: pd.DataFrame) -> tuple[int, int]:
    """The longest run of steps ``[start, end)`` with no marker measured."""
    blind = (frame[[f"{c}_visible" for c in COLOURS]].to_numpy() == 0).all(axis=1)
    best, start = (0, 0), None
    for t, b in enumerate([*blind, False]):
        if b and start is None:
            start = t
        elif not b and start is not None:
            if t - start > best[1] - best[0]:
                best = (start, t)
            start = None
    return best


def data_loss(frame: pd.DataFrame, hz: int = 8) -> str:
    """Why a run must be discarded for perceptual data loss ("" if it need not)."""
    a, b = longest_blind(frame)
    if (b - a) / hz > MAX_BLIND:
        return (f"perceptual data loss: no marker measured for {(b - a) / hz:.1f} s "
                f"(steps {a}-{b}; at most {MAX_BLIND:.0f} s allowed)")
    return ""


def record_demonstrations(n: int = 12, seed: int = 0) -> list[Recorded]:
    """Teleoperate ``n`` runs and judge each (see the module docstring)."""
    out = []
    for plan in plan_runs(n, seed):
        name = f"demo{plan.index}"
        with Corridor(seed=plan.sensor_seed, pose=plan.start, dropouts=plan.dropouts) as sim:
            try:
                frame = teleoperate(sim, plan.operator)
            except OperatorFailed as exc:
                out.append(Recorded(name, plan, None, False, f"operator failed: {exc}"))
                continue
        reason = data_loss(frame)
        out.append(Recorded(name, plan, frame, not reason, reason))
    return out
