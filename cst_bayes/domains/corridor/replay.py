"""Replaying the corridor skills with their own ridge policies (Section 6.1, Table 1's last column).

For each skill a-f (the segments of the demonstrations that segmented into Table 1's six
skills, in order) and each count ``n`` = 1, 2, ...: a :class:`~cst_bayes.trees.skill.Skill`
is fitted from the skill's segments in the first ``n`` demonstrations (ridge regression over a
5th-order Fourier basis of the abstraction's state to the demonstrated actions, lambda by 10-fold
cross-validation; its initiation set a logistic regression), and replayed from ``trials`` start
states. The policy's Fourier basis spans the ranges the skill's training states visit
(:func:`visited_basis`, :func:`fit_skill`), not the abstraction's declared ranges: over
those, chosen for the 1st-order segmentation basis, the 5th-order fit is nearly collinear
and arbitrary off the demonstrated curves. Each state is paired with the command logged a
reaction time (:data:`REACTION_LAG`) later, the command that answered it. Far from its
training states a policy acts as at the nearest one (:func:`policy_action`). The replay
rates with and without each of the three are in docs/corridor.md.
``demos_needed[s]`` is the smallest ``n`` at which at least 9 of 10 replays succeed (None if
no count up to all the demonstrations does).

**Start states** are a demonstration's state at the skill's first step (the door shut for a and
b, open for c-f; the markers out of view hold the values the demonstration held there, the
robot's memory of them), with the robot put down by hand elsewhere: for the torso skills
(a, c, d, e) moved uniformly by up to :data:`TORSO_PERTURBATION` (+-30 cm in x and in y,
+-20 degrees), redrawn when it would stand in a wall; for the hand skills (b, f) by up to
:data:`HAND_PERTURBATION` (+-8 cm, +-10 degrees), since the arm reaches only 20 cm past its
retracted pose: a robot put down 30 cm away is outside the hand skill's initiation set (the
skill before it is what brings it there). The start demonstration is drawn from all the
demonstrations, so most replays start away from every training demonstration.

**Actions** are the policy's, clipped to the range of the actions in the skill's training
segments (:func:`fit_skill` stores it as ``action_range``): each demonstration of a skill is a
curve in its abstraction's state space, and a 5th-order ridge fit, exact on the curves,
extrapolates off them to commands no operator gave (turn rates of -11 rad/s at a start moved
20 cm off the demonstrated turn); the clip is the robot's own actuator envelope as
demonstrated. A state farther than :data:`SUPPORT_RADIUS` from every training state of the
policy (columns scaled to their visited ranges) is first replaced by the nearest one
(:func:`policy_action`): the visited basis clips per column, to a box whose corners hold no
data, and there the fit is as arbitrary as over the declared ranges (a robot put down turned
right of c's drive would be sent at full speed further right, into the wall;
docs/corridor.md).

**Stopping**: two conditions are measured from the same rollouts (:func:`replay_skill`):
*learned*, when the *next* skill's learned initiation classifier (fitted from the same ``n``
demonstrations) claims the state for two consecutive steps (the last skill, f: when the panel
registers the press); and *goal*, the paper's hand-coded stop, as soon as the skill's goal
holds. Every replay also ends at a timeout (twice the skill's longest demonstrated duration
plus 2 s). ``demos_needed`` is for the learned stop, ``goal_stop`` for the other.

"Claims" is the *relative* rule (:func:`_hands_over`): the next skill's initiation probability
exceeds the current skill's own at the state. Why not the classifier's own decision
(probability above 0.5, ``rule="absolute"``): each classifier is trained with its skill's
states against every other demonstration state, with balanced class weights, so its 0.5 line
is placed by how many states of *all* the other skills lie near it, not by where the current
skill ends; comparing the two skills that meet at the boundary asks the question the stop is
for (which skill's states does this one resemble more) with no threshold to choose. Neither
rule makes c's stop work from perturbed starts (docs/corridor.md: d's classifier reads the
yellow marker, which comes into view only once c has turned past its last demonstrated state,
and claims states seen from starts no demonstration covered).

A replay starts with the markers out of view holding the demonstration's values
(:meth:`~cst_bayes.domains.corridor.sensing.CorridorSensor.remember`): the robot's memory,
from an unknown marker, so their next measurement restarts the track. (Stored as ordinary
estimates, the held door value would be filtered into the panel's first measurements, giving
it a bearing 30 degrees off, and e's classifier would claim d's states 20-25 degrees before the
turn is done.)

**Whole chain** (:func:`replay_chain`): the six skills fitted from all the demonstrations
run in turn from a perturbed start of a, each until its learned stop (or its goal), the next
starting from wherever it stopped.

**Success** is judged on the ground truth, per skill (:func:`succeeded`): a ends within the
door-pushing standoff, b has released the door's latch, c ends in the junction before the back
wall, d faces down the second corridor, e ends within the panel-pressing standoff, f has
pressed the panel.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from typing import Any

import numpy as np
import pandas as pd

from cst_bayes.domains.corridor.operator import DOOR_STANDOFF, PANEL_STANDOFF
from cst_bayes.domains.corridor.sensing import feature_columns
from cst_bayes.domains.corridor.sim import Corridor
from cst_bayes.domains.corridor.world import (
    BACK_WALL_X,
    COLOURS,
    CORRIDOR1_Y,
    DOOR_LINK,
    DOOR_WALL_X,
    END_WALL_Y,
    MARKERS,
    OPEN_ANGLE,
    PANEL_CENTRE,
)
from cst_bayes.domains.red_room.sensing import wrap

__all__ = ["TORSO_PERTURBATION", "HAND_PERTURBATION", "LETTERS", "fit_skill", "replay_skill",
           "succeeded", "demos_needed", "replay_chain", "visited_basis", "REACTION_LAG",
           "policy_action", "SUPPORT_RADIUS"]

TORSO_PERTURBATION = (30.0, 30.0, float(np.deg2rad(20.0)))
"""Half-widths (x cm, y cm, heading rad) of a torso skill's start perturbation."""
HAND_PERTURBATION = (8.0, 8.0, float(np.deg2rad(10.0)))
"""Half-widths (x cm, y cm, heading rad) of a hand skill's start perturbation."""
LETTERS = ("a", "b", "c", "d", "e", "f")
TARGET_RATE = 0.9
SUPPORT_RADIUS = 0.05
"""A policy state farther than this from every training state (each column scaled by its
visited range) is replaced by the nearest training state (:func:`policy_action`)."""
REACTION_LAG = 3
"""Steps (3/8 s) between a state and the operator's command that answers it (see
:func:`fit_skill`): a person's reaction time; the simulated operator's delays are 2-4 steps."""
_IDLE_ACTION = 1e-9
"""An action within this of zero is no action: the threshold of
:data:`~cst_bayes.domains.corridor.experiment.IDLE_ACTION` (not imported from there: the
experiment imports this module; ``tests/domains/test_corridor_replay.py`` checks they agree)."""


def _segments(rows: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """The six kept segments of a demonstration's summary row."""
    return [r for r in rows if not (r["transient"] or r["wait"])]


def visited_basis(abstraction, states: np.ndarray, order: int = 5):
    """The policy basis: ``abstraction``'s Fourier basis of ``order`` over the ranges
    ``states`` visit (each column's min to max), states outside clipped to them.

    The abstraction's declared ranges (``[-2D, 2D]`` cm and ``[-2 pi, 2 pi]``, chosen for the
    1st-order segmentation basis, see :mod:`.config`) put every state a skill visits in about
    a tenth of each axis, where the 5th-order basis functions are nearly collinear: the ridge
    fit then needs coefficients of 1e3-1e5 and a penalty of 1e-10 (what the cross-validation
    picks), and between and beyond the demonstrated curves it is unconstrained. Over the
    visited ranges the same basis spans the skill's own domain (as the Fourier basis is meant
    to, Konidaris et al. 2011), and a state outside it is clipped to the boundary, so the
    policy continues the demonstrated action at the edge of its data instead of extrapolating
    the polynomial. A column that does not vary is given a range of +-0.5 around its value.

    >>> from cst_bayes.domains.corridor.config import corridor_config
    >>> lib = corridor_config().build_library()
    >>> b = visited_basis(lib["torso-orange"], np.array([[70.0, 0.0], [160.0, 0.2]]))
    >>> b.ranges, b.order, b.clip
    (((70.0, 160.0), (0.0, 0.2)), 5, True)
    """
    lo, hi = np.min(states, axis=0), np.max(states, axis=0)
    flat = hi - lo < 1e-9
    lo, hi = np.where(flat, lo - 0.5, lo), np.where(flat, hi + 0.5, hi)
    ranges = [[float(a), float(b)] for a, b in zip(lo, hi, strict=True)]
    return abstraction.with_options(order=int(order), clip=True, ranges=ranges)


def fit_skill(letter: int, data: list[tuple[Any, pd.DataFrame, dict[str, Any]]], library,
              seed: int = 0, drop_idle: bool = False, basis: str = "visited",
              lag: int | None = None, support: float | None = SUPPORT_RADIUS):
    """Fit skill ``LETTERS[letter]`` from the demonstrations in ``data``.

    The initiation classifier is the tree's (:meth:`~cst_bayes.trees.skill.Skill.fit`: the
    segments' states against every other demonstration state, on the merge basis). The policy
    is the ridge regression of Section 6.1 (5th-order Fourier basis, lambda by 10-fold shuffled
    cross-validation, :func:`~cst_bayes.trees.skill.fit_policy`) over :func:`visited_basis`
    (``basis="visited"``, the default) or over the abstraction's declared ranges as the tree
    fits it (``"declared"``). ``drop_idle`` leaves out of the regression the steps at which
    every commanded action is zero (:data:`_IDLE_ACTION`); not the default: it removes
    the rest point that the standing steps at the start of every c put into c's policy, but
    those steps are also the operator waiting for the door to swing clear and stopping before
    the turn, and without them the whole chain presses the panel less often.

    **Reaction lag**: the state at step ``t`` of a segment is paired with the command logged
    at ``t + lag`` (:data:`REACTION_LAG` = 3 steps by default; ``lag=0``: the tree's own
    pairing), also where ``t + lag`` lies past the segment's end. A person at the controls
    answers what he saw a reaction time earlier, so the logged command at ``t`` answers the
    state at ``t - lag``; paired with the state at ``t``, the demonstrations teach e.g. to go
    on turning right with the panel already to the left (the operator's overshoot at the
    start of every e) and to stand in the junction where the operator, still reacting to
    the drive, had not begun the turn. Paired across the segment's end, a skill's last states
    get the commands that answered them (c's: the turn that brings yellow into view, where
    c's learned stop can fire). The commands of the last ``lag`` steps of a demonstration
    answer states past its end and are dropped.

    Args:
        letter: 0-5.
        data: ``(demonstration, frame, summary row)`` triples.
        library: the merge-basis library (its abstractions give the features).
        seed: shuffles the cross-validation folds.
        drop_idle: leave the idle steps out of the policy's regression (see above).
        lag: steps between a state and the command paired with it (None:
            :data:`REACTION_LAG`).
        basis: ``"visited"`` or ``"declared"``: the ranges of the policy's Fourier basis.
        support: act at the nearest training state when a state lies farther than this from
            every one (distances in the training states scaled to their visited ranges; see
            :func:`policy_action`; default :data:`SUPPORT_RADIUS`); None: never (only the
            basis's clip to the box of the visited ranges).

    Returns:
        The :class:`~cst_bayes.trees.skill.Skill` (policy actions: the motor mode's columns),
        with ``action_range``, the range of every action demonstrated in its segments, and
        ``policy_support``: ``None`` or ``(training states, their minima, their maxima,
        radius)``.

    Raises:
        ValueError: ``basis`` is neither.
    """
    from cst_bayes.trees.skill import Skill, fit_policy, policy_basis, skill_features

    if basis not in ("visited", "declared"):
        raise ValueError(f"basis must be 'visited' or 'declared', got {basis!r}")
    inside, outside, every, kept_states, kept_actions = [], [], [], [], []
    abstraction = None
    for demo, frame, row in data:
        seg = _segments(row["raw"])[letter]
        abstraction = library[seg["abstraction"]]
        states = demo.states(list(abstraction.columns))
        mask = np.zeros(len(frame), bool)
        mask[seg["start"]:seg["end"]] = True
        inside.append(states[mask])
        outside.append(states[~mask])
        acts = frame[_action_columns(abstraction)].to_numpy(float)[mask]
        every.append(acts)
        keep = (~np.all(np.abs(acts) <= _IDLE_ACTION, axis=1) if drop_idle
                else np.ones(len(acts), bool))
        st = states[mask]
        if lag is None:
            lag = REACTION_LAG
        if lag:
            allacts = frame[_action_columns(abstraction)].to_numpy(float)
            end = min(seg["end"] + lag, len(frame))
            acts = allacts[seg["start"] + lag:end]
            st = st[:len(acts)]
            keep = (~np.all(np.abs(acts) <= _IDLE_ACTION, axis=1) if drop_idle
                    else np.ones(len(acts), bool))
        kept_states.append(st[keep])
        kept_actions.append(acts[keep])
    skill = Skill.fit(letter, abstraction, np.concatenate(inside), np.concatenate(outside),
                      seed=seed)
    xs, ys = np.concatenate(kept_states), np.concatenate(kept_actions)
    pb = visited_basis(abstraction, xs) if basis == "visited" else policy_basis(abstraction, 5)
    skill = dataclasses.replace(skill, policy=fit_policy(skill_features(pb, xs), ys, seed=seed),
                                policy_abstraction=pb,
                                actions=tuple(_action_columns(abstraction)))
    every = np.concatenate(every)
    object.__setattr__(skill, "action_range", (every.min(axis=0), every.max(axis=0)))
    object.__setattr__(skill, "policy_support", None if support is None else
                       (xs, xs.min(axis=0), xs.max(axis=0), float(support)))
    return skill


def policy_action(skill, state: np.ndarray) -> np.ndarray:
    """The action ``skill``'s policy takes at one raw state ``(d,)``, as the replays run it.

    The policy's output is clipped to ``skill.action_range`` (the demonstrated actions). With a
    ``policy_support`` (:func:`fit_skill`'s ``support``), a state farther than its radius
    from every training state (each column scaled by its visited range) is replaced by the
    nearest training state first: the policy acts as demonstrated at the edge of its data.
    The visited basis's own clip is per column, to the box of the visited ranges, and the
    box's corners hold no data (c: orange at +8 degrees only at the end of the drive, 70 cm
    from it; at 160 cm and +8 degrees, a start turned right, c's fit asked for 220 cm/s and
    -4.5 rad/s, clipped to full speed and the fastest demonstrated right turn).
    """
    x = np.asarray(state, dtype=float).reshape(1, -1)
    sup = getattr(skill, "policy_support", None)
    if sup is not None:
        xs, lo, hi, radius = sup
        span = np.where(hi - lo > 1e-9, hi - lo, 1.0)
        dist = np.sqrt((((xs - x) / span) ** 2).sum(axis=1))
        i = int(np.argmin(dist))
        if dist[i] > radius:
            x = xs[i:i + 1]
    lo_a, hi_a = skill.action_range
    return np.clip(skill.act(x)[0], lo_a, hi_a)


def _action_columns(abstraction) -> list[str]:
    return (["act_v", "act_w"] if abstraction.name.startswith("torso")
            else ["act_hand_dx", "act_hand_dy", "act_hand_dz"])


def succeeded(letter: str, sim: Corridor) -> bool:
    """Whether skill ``letter``'s goal holds in ``sim`` (ground truth)."""
    x, y, th = sim.robot.pose()
    if letter == "a":
        gap = DOOR_WALL_X[0] - x
        return bool(DOOR_STANDOFF - 0.12 < gap < DOOR_STANDOFF + 0.10
                    and abs(y - MARKERS["door"].centre[1]) < 0.15 and abs(th) < 0.3)
    if letter == "b":
        return bool(sim.logic.unlatched)
    if letter == "c":
        return bool(DOOR_WALL_X[1] + 0.15 < x < BACK_WALL_X - 0.35
                    and 0.2 < y < CORRIDOR1_Y[1] - 0.15)
    if letter == "d":
        return bool(abs(float(wrap(th + np.pi / 2))) < 0.3 and x > DOOR_WALL_X[1] + 0.25
                    and x < BACK_WALL_X - 0.25)
    if letter == "e":
        gap = y - END_WALL_Y
        return bool(PANEL_STANDOFF - 0.12 < gap < PANEL_STANDOFF + 0.10
                    and abs(x - PANEL_CENTRE[0]) < 0.10 and abs(float(wrap(th + np.pi / 2))) < 0.3)
    if letter == "f":
        return bool(sim.done)
    raise ValueError(f"unknown skill {letter!r}")


def _free(x: float, y: float) -> bool:
    """Whether the torso (radius 0.25 m) at (x, y) m stands clear of the walls."""
    r = 0.25
    in1 = r < x < DOOR_WALL_X[0] - r and CORRIDOR1_Y[0] + r < y < CORRIDOR1_Y[1] - r
    in2 = DOOR_WALL_X[1] + r < x < BACK_WALL_X - r and END_WALL_Y + r < y < CORRIDOR1_Y[1] - r
    return bool(in1 or in2)


def _start(sim: Corridor, letter: int, frame: pd.DataFrame, row: dict[str, Any],
           rng: np.random.Generator) -> None:
    """Put the world and the robot at a perturbed start of the skill (see the module doc)."""
    seg = _segments(row["raw"])[letter]
    t0 = seg["start"]
    x, y, th = (float(frame[c].iloc[t0]) for c in ("x", "y", "theta"))
    hand = LETTERS[letter] in ("b", "f")
    px, py, pth = HAND_PERTURBATION if hand else TORSO_PERTURBATION
    for _ in range(100):
        nx, ny = x + rng.uniform(-px, px), y + rng.uniform(-py, py)
        if _free(nx / 100, ny / 100):
            break
    else:
        nx, ny = x, y
    sim.reset(pose=(nx, ny, th + rng.uniform(-pth, pth)))
    if LETTERS[letter] not in ("a", "b"):
        sim.bc.resetJointState(sim.room, DOOR_LINK, OPEN_ANGLE, 0.0)
        sim.logic.unlatched = True
        sim.logic.latch()
    sim.sensor.reset()
    # what the robot remembers of the markers out of view: the demonstration's held values
    sen = sim.sensor
    for colour in COLOURS:
        if not sen.visible[colour]:
            sen.remember(colour, frame[feature_columns(colour)].iloc[t0].to_numpy(float))
    for _ in range(2):
        sim.step("torso", (0.0, 0.0))


def _hands_over(skill, stop, row: dict[str, float], rule: str) -> bool:
    """Whether the learned stop accepts this step: ``stop`` (the next skill) claims the state.

    ``"absolute"``: the next skill's initiation classifier puts the state in its set
    (probability above 0.5); ``"relative"``: its probability exceeds the current skill's own
    initiation probability at the state; ``"both"``: the two together (the next skill's
    probability above 0.5 and above the current skill's).
    """
    if rule not in ("absolute", "relative", "both"):
        raise ValueError(f"rule must be 'absolute', 'relative' or 'both', got {rule!r}")
    nxt = np.array([[row[c] for c in stop.abstraction.columns]])
    p_next = float(stop.initiation_probability(nxt)[0])
    if rule == "absolute" or (rule == "both" and p_next <= 0.5):
        return p_next > 0.5
    cur = np.array([[row[c] for c in skill.abstraction.columns]])
    return p_next > float(skill.initiation_probability(cur)[0])


def replay_skill(sim: Corridor, skill, stop, letter: str, max_steps: int,
                 rule: str = "relative") -> tuple[bool, bool]:
    """Run ``skill``'s policy from the current state, judged with two stopping conditions.

    * *learned*: stop when ``stop`` (the next skill's initiation classifier) accepts the state
      twice in a row (f: when the panel is pressed); success if the goal holds then.
    * *goal*: stop as soon as the skill's goal holds (:func:`succeeded`), the paper's
      hand-coded stopping condition.

    One rollout serves both: it runs until the learned stop has fired and the goal has been
    decided (reached, or ``max_steps`` passed). After the learned stop the policy keeps
    running only to see whether the goal stop would have succeeded.

    Returns:
        ``(learned_success, goal_success)``.
    """
    mode = "torso" if skill.abstraction.name.startswith("torso") else "hand"
    cols = list(skill.abstraction.columns)
    accepted = 0
    learned: bool | None = None
    goal = False
    for _ in range(max_steps):
        if succeeded(letter, sim):
            goal = True
        row = sim.observe()
        if learned is None:
            if letter == "f":
                if sim.done:
                    learned = True
            elif stop is not None:
                accepted = accepted + 1 if _hands_over(skill, stop, row, rule) else 0
                if accepted >= 2:
                    learned = succeeded(letter, sim)
        if learned is not None and goal:
            break
        action = policy_action(skill, np.array([row[c] for c in cols]))
        sim.step(mode, tuple(float(a) for a in action))
    if succeeded(letter, sim):
        goal = True
    if learned is None:  # the learned stop never fired: the rollout timed out
        learned = succeeded(letter, sim) if letter == "f" else False
    return bool(learned), bool(goal)


def demos_needed(data: list[tuple[Any, pd.DataFrame, dict[str, Any]]], config,
                 trials: int = 10, seed: int = 0,
                 progress: Callable[[str], None] | None = None,
                 fit_options: dict[str, Any] | None = None) -> dict[str, Any]:
    """How many demonstrations each skill needs to replay ``TARGET_RATE`` of ``trials`` times.

    Args:
        data: ``(demonstration, frame, summary row)`` of the demonstrations that segmented into
            a-f, in order (the first ``n`` are used for count ``n``).
        config: the corridor config (its merge-order library gives the skills' features).
        trials: replays per skill and count.
        seed: seeds the start perturbations.
        progress: called with one line per skill.

    Returns:
        ``{"demos_needed": {letter: n or None}, "rates": {letter: rate at that n (or at the
        largest n tried)}, "curve": {letter: [rate at n=1, ...]}, "note": str}``.
    """
    say = progress or (lambda msg: None)
    library = config.build_library().with_options(order=config.merge_settings.order)
    needed: dict[str, int | None] = {}
    rates: dict[str, float] = {}
    curve: dict[str, list[float]] = {}
    g_needed: dict[str, int | None] = {}
    g_rates: dict[str, float] = {}
    g_curve: dict[str, list[float]] = {}
    if not data:
        return {"demos_needed": {}, "rates": {}, "curve": {}, "note": "no demonstration "
                "segmented into a-f: nothing to replay"}
    opts = dict(fit_options or {})
    rule = opts.pop("rule", "relative")
    with Corridor(seed=seed) as sim:
        for k, letter in enumerate(LETTERS):
            curve[letter], g_curve[letter] = [], []
            needed[letter] = g_needed[letter] = None
            longest = max(_segments(r["raw"])[k]["end"] - _segments(r["raw"])[k]["start"]
                          for _, _, r in data)
            for n in range(1, len(data) + 1):
                skill = fit_skill(k, data[:n], library, seed=seed, **opts)
                stop = fit_skill(k + 1, data[:n], library, seed=seed, **opts) if k < 5 else None
                rng = np.random.default_rng([seed, k, n])
                wins = goals = 0
                for _ in range(trials):
                    _, frame, row = data[int(rng.integers(len(data)))]
                    _start(sim, k, frame, row, rng)
                    won, reached = replay_skill(sim, skill, stop, letter, 2 * longest + 16,
                                                rule=rule)
                    wins, goals = wins + won, goals + reached
                if needed[letter] is None:
                    curve[letter].append(wins / trials)
                    rates[letter] = wins / trials
                    if wins / trials >= TARGET_RATE:
                        needed[letter] = n
                if g_needed[letter] is None:
                    g_curve[letter].append(goals / trials)
                    g_rates[letter] = goals / trials
                    if goals / trials >= TARGET_RATE:
                        g_needed[letter] = n
                if needed[letter] is not None and g_needed[letter] is not None:
                    break
            say(f"  skill {letter}: learned stop: rates by count {curve[letter]}, needed "
                f"{needed[letter]}; goal stop: {g_curve[letter]}, needed {g_needed[letter]}")
    tp = TORSO_PERTURBATION
    hp = HAND_PERTURBATION
    note = (f"Replays: {trials} per skill and demonstration count, start states of a random "
            f"demonstration perturbed by up to +-{tp[0]:.0f} cm in x and y and "
            f"+-{np.rad2deg(tp[2]):.0f} degrees (torso skills) or +-{hp[0]:.0f} cm and "
            f"+-{np.rad2deg(hp[2]):.0f} degrees (hand skills); policies: the skills' ridge "
            "regressions (5th-order Fourier over the ranges each skill's states visit, lambda by "
            f"10-fold CV, each state paired with the command {REACTION_LAG} steps later: the "
            f"operator's reaction lag; a state farther than {SUPPORT_RADIUS} from every "
            "training state, columns scaled to their visited ranges, acts as at the nearest "
            "one); stop: the next skill's "
            "learned initiation probability exceeding the current skill's, two steps in a row "
            "(the panel press for f), and beside it the paper's "
            "hand-coded stop (stop when the skill's goal holds); success judged on the "
            "ground truth (cst_bayes/domains/corridor/replay.py). '-' / None: not reached "
            "with every usable demonstration.")
    return {"demos_needed": needed, "rates": rates, "curve": curve,
            "goal_stop": {"demos_needed": g_needed, "rates": g_rates, "curve": g_curve},
            "note": note, "trials": trials}


def _execute(sim: Corridor, skill, stop, letter: str, max_steps: int, learned: bool,
             rule: str = "relative") -> bool:
    """Run one skill of a chain until it terminates; False if it timed out.

    Terminates as in :func:`replay_skill`: *learned*, when ``stop`` (the next skill's
    initiation classifier) accepts twice in a row, or for f when the panel registers the
    press; otherwise (``learned=False``) when the skill's ground-truth goal holds
    (:func:`succeeded`). While driving the arm is retracted in the background, as the
    operator's was.
    """
    from cst_bayes.domains.red_room.robot import RETRACTED

    mode = "torso" if skill.abstraction.name.startswith("torso") else "hand"
    cols = list(skill.abstraction.columns)
    accepted = 0
    for _ in range(max_steps):
        row = sim.observe()
        if letter == "f" and sim.done:
            return True
        if not learned and succeeded(letter, sim):
            return True
        if learned and stop is not None:
            accepted = accepted + 1 if _hands_over(skill, stop, row, rule) else 0
            if accepted >= 2:
                return True
        action = policy_action(skill, np.array([row[c] for c in cols]))
        sim.step(mode, tuple(float(a) for a in action),
                 arm_goal=RETRACTED if mode == "torso" else None)
    return bool(letter == "f" and sim.done)


def replay_chain(data: list[tuple[Any, pd.DataFrame, dict[str, Any]]], config,
                 trials: int = 10, seed: int = 0,
                 progress: Callable[[str], None] | None = None,
                 fit_options: dict[str, Any] | None = None) -> dict[str, Any]:
    """Replay the whole chain a-f from perturbed starts, each skill handing over to the next.

    The six skills are fitted from all of ``data``; each trial puts the robot down at a
    demonstration's start moved by up to :data:`TORSO_PERTURBATION` (the door shut) and runs
    a, b, ..., f in turn, each until it terminates. Two terminations are measured on separate
    rollouts from the same starts: the *learned* one (the next skill's initiation classifier;
    the panel press for f) and the paper's hand-coded *goal* stop (the skill's ground-truth
    goal). A trial succeeds when the panel registers the press; a skill that does not
    terminate within twice its longest demonstrated duration plus 2 s ends the trial.

    Returns:
        ``{"learned": {"rate", "reached"}, "goal": {...}, "trials"}``: ``reached`` counts, per
        trial, the skills that terminated (6: the panel pressed).
    """
    say = progress or (lambda msg: None)
    library = config.build_library().with_options(order=config.merge_settings.order)
    opts = dict(fit_options or {})
    rule = opts.pop("rule", "relative")
    skills = [fit_skill(k, data, library, seed=seed, **opts) for k in range(len(LETTERS))]
    longest = [max(_segments(r["raw"])[k]["end"] - _segments(r["raw"])[k]["start"]
                   for _, _, r in data) for k in range(len(LETTERS))]
    out: dict[str, Any] = {"trials": trials, "demonstrations": len(data)}
    with Corridor(seed=seed) as sim:
        for kind in ("learned", "goal"):
            rng = np.random.default_rng([seed, 77])
            reached = []
            for _ in range(trials):
                _, frame, row = data[int(rng.integers(len(data)))]
                _start(sim, 0, frame, row, rng)
                done = 0
                for k, letter in enumerate(LETTERS):
                    stop = skills[k + 1] if k + 1 < len(skills) else None
                    if not _execute(sim, skills[k], stop, letter, 2 * longest[k] + 16,
                                    learned=kind == "learned", rule=rule):
                        break
                    done = k + 1
                reached.append(done)
            rate = sum(r == len(LETTERS) for r in reached) / trials
            out[kind] = {"rate": rate, "reached": reached}
            say(f"  whole chain, {kind} stop: {rate:.0%} of {trials} starts press the panel; "
                f"skills completed per start {reached}")
    return out
