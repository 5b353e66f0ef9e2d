"""Replaying learned skills in the simulator (Section 7 of the paper: replay of the Red Room
skills from perturbed start states).

Three kinds of skill policy are replayed:

* ``ridge``: the tree's own skills (:class:`~cst_bayes.trees.skill.Skill`): ridge regression from a
  5th-order Fourier basis of the skill's abstraction state to the demonstrated actions
  (Section 6.1); a replay ends when the skill's value function (the least-squares fit of the
  return, i.e. minus the steps to go) says its goal is reached (value >= -1), or when the task
  is done. (The successor's initiation classifier cannot serve as the goal test here: a hand
  skill's successor is a torso skill whose features do not change while the hand moves, so it
  accepts the state from the first step.)
* ``ridge_aug``: the same regressions trained also on the innate controllers executed from
  perturbed starts of every skill (:func:`perturbed_executions`, other seeds than the replay's),
  a data augmentation that the simulator allows; the same basis, cross-validation and stop.
* ``spline``: the paper's alternative for this domain, "closed-loop manipulation policies by
  fitting splines over relative spatial waypoints" from a single demonstration: smoothing
  splines through the skill's abstraction state along one demonstration (the object's distance
  and bearing for a torso skill, the hand-object difference for a hand skill), tracked by a
  feedback controller that inverts the unicycle's polar kinematics (``d' = -v cos a``,
  ``a' = v sin a / d - w``) or moves the hand along the spline, with a proportional pull back
  onto it; a replay ends at the spline's end.

A replay is scored by the ground-truth goal of the Table 2 skill it replays
(:data:`GOALS`): on the object's normal facing it (an align), at arm's reach of it (an
approach), its mechanism actuated (a hand skill). Each skill is replayed from ``n`` perturbed
start states: the simulator is reset with seed ``k`` (a perturbed start pose), the innate
controllers run up to the skill's start (:func:`skill_starts`, the states of
:func:`~cst_bayes.domains.red_room.recorder.run_until_skill` in one pass), and the robot is then
displaced at random as a person placing it would (:data:`PERTURBATION`: up to +-20 cm and
+-0.3 rad for a torso skill, +-5 cm of the hand for a hand skill), redrawn until the start is
physically valid (:func:`place`); the whole chain is replayed from the start pose, displaced as
a torso skill.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Mapping, Sequence
from typing import Any

import numpy as np
from scipy.interpolate import make_smoothing_spline

from cst_bayes.domains.red_room.learning import OPTIMAL_POLICY
from cst_bayes.domains.red_room.recorder import (
    EXPECTED_SKILLS,
    run_policy,
    run_unlogged,
    skill_of,
)
from cst_bayes.domains.red_room.room import OBJECT_SPECS, ROOM_GROUP
from cst_bayes.domains.red_room.sim import (
    ACTION_COLUMNS,
    CONTROL_HZ,
    HAND_MAX,
    V_MAX,
    W_MAX,
    RedRoom,
)

__all__ = ["GOALS", "PERTURBATION", "CLEARANCE", "MAX_DRAWS", "AUGMENT_SEED",
           "TABLE2_ABSTRACTIONS", "SplinePolicy", "ReplayTrial", "ReplayResult",
           "ALIGN_TOLERANCE", "skill_object", "skill_motor", "goal_reached", "skill_starts",
           "place", "evaluate_replay", "true_spans", "skill_nodes", "perturbed_executions",
           "augmented_skill", "replay_inputs", "replay_forest"]

DT = 1.0 / CONTROL_HZ
ALIGN_TOLERANCE = 0.06
"""Distance (m) within which an align skill's replay must end from its goal position."""
TABLE2_ABSTRACTIONS = ("torso-button", "torso-button", "hand-button", "torso-handle",
                       "torso-handle", "hand-handle", "torso-entrance", "torso-entrance",
                       "torso-switch", "hand-switch")
"""The abstraction of each skill of :data:`EXPECTED_SKILLS` (Table 2)."""
PERTURBATION = {"torso": (20.0, 0.3), "hand": (5.0, 5.0), "start": (20.0, 0.3)}
"""Uniform displacement half-widths applied before a replay, as a person placing the robot by
hand would displace it: at a torso skill's start and at the chain's start pose, (cm, rad): the
torso moved by up to 20 cm in x and in y and turned by up to 0.3 rad; at a hand skill's start,
(cm, cm): the hand moved by up to 5 cm in each of x, y (the torso moved with it, heading kept)
and z (the arm's start height). A draw that puts the robot within :data:`CLEARANCE` of a wall
or object, or on the far side of one, is redrawn (:func:`place`)."""
CLEARANCE = 0.02
"""Smallest gap (m) between the displaced robot and the room's walls and objects."""
MAX_DRAWS = 100
"""Draws of a displacement before :func:`place` gives up."""
AUGMENT_SEED = 1000
"""Seeds of the perturbed innate executions that :func:`perturbed_executions` records start
here, far from the replay's seeds (0, 1, ...), so the ridge policies are not trained on the
starts they are scored on."""


def skill_object(skill: str) -> str:
    """The object of a Table 2 skill name: ``"torso_button:align"`` -> ``"button"``."""
    head = skill.split(":")[0]
    return head.split("_", 1)[1]


def skill_motor(skill: str) -> str:
    """The motor mode of a Table 2 skill name."""
    return "torso" if skill.startswith("torso_") else "hand"


def _on_normal(sim: RedRoom, obj: str) -> bool:
    spec = OBJECT_SPECS[obj]
    x, y, _ = sim.robot.pose()
    along, lateral = spec.normal_offsets(np.array([x, y]))
    return lateral < ALIGN_TOLERANCE and abs(along - spec.pre) < ALIGN_TOLERANCE


GOALS: dict[str, Callable[[RedRoom], bool]] = {
    "torso_button:align": lambda sim: _on_normal(sim, "button"),
    "torso_button:approach": lambda sim: sim.location() == "button",
    "hand_button": lambda sim: sim.task_state().button_pressed,
    "torso_handle:align": lambda sim: _on_normal(sim, "handle"),
    "torso_handle:approach": lambda sim: sim.location() == "handle",
    "hand_handle": lambda sim: sim.task_state().door_unlocked,
    "torso_entrance:align": lambda sim: _on_normal(sim, "entrance"),
    "torso_entrance:through": lambda sim: sim.location() == "entrance",
    "torso_switch:approach": lambda sim: sim.location() == "switch",
    "hand_switch": lambda sim: sim.done,
}
"""Ground-truth goal of each Table 2 skill: for an align, standing on the object's normal at its
pre-approach distance (within :data:`ALIGN_TOLERANCE` both ways; the heading is not tested,
since whether the final quick turn to face the object ends the align or starts the approach
is a changepoint one step either way); :meth:`RedRoom.location` for an approach; the mechanism
for a hand skill."""


def goal_reached(sim: RedRoom, skill: str) -> bool:
    """Whether the simulator's state satisfies the ground-truth goal of ``skill``."""
    return bool(GOALS[skill](sim))


# -- spline policies ------------------------------------------------------------------------
@dataclasses.dataclass
class SplinePolicy:
    """A smoothing spline through one demonstration of a skill, tracked in closed loop.

    Attributes:
        columns: the abstraction's state columns.
        motor: "torso" (columns: distance cm, angle rad) or "hand" (columns: dx, dy, dz cm).
        grid: progress values (steps) at which ``table`` holds the spline, every quarter step
            from ``-lead`` to ``steps - 1 + overrun``.
        table: ``(len(grid), d)`` the spline (extrapolated linearly past its ends).
        steps: the demonstration's length in steps.
        gain: proportional pull back onto the spline (1/s).
        overrun: steps the replay may run past the spline's end, extrapolating it (the final
            skill: its demonstration ends the moment the switch gives, so its last logged
            state is just short of pressing it).
        lead: steps the spline is extrapolated before its start, so that a replay starting
            short of the demonstration's first state joins it there.
    """

    columns: tuple[str, ...]
    motor: str
    grid: np.ndarray
    table: np.ndarray
    steps: int
    gain: float = 1.5
    overrun: int = 0
    lead: int = 30

    @classmethod
    def fit(cls, states: np.ndarray, columns: Sequence[str], motor: str,
            lam: float | None = None, overrun: int = 0, lead: int = 30) -> SplinePolicy:
        """Fit smoothing splines (:func:`scipy.interpolate.make_smoothing_spline`, one per
        column, over the step index) to ``(n, d)`` states of one demonstrated segment followed
        by the state it led to (``lam``: the smoothing penalty; None lets generalised
        cross-validation choose it)."""
        states = np.asarray(states, dtype=float)
        n = len(states)
        t = np.arange(n, dtype=float)
        grid = np.arange(-lead, n - 1 + overrun + 0.125, 0.25)
        inside = np.clip(grid, 0.0, n - 1.0)
        cols = []
        for j in range(states.shape[1]):
            spline = make_smoothing_spline(t, states[:, j], lam=lam)
            slope = spline.derivative()
            val = spline(inside)
            edge = np.where(grid < 0, 0.0, np.where(grid > n - 1, n - 1.0, grid))
            cols.append(val + (grid - edge) * slope(edge))
        return cls(tuple(columns), motor, grid, np.stack(cols, axis=1), n,
                   overrun=int(overrun), lead=int(lead))

    def target(self, tau: float) -> np.ndarray:
        """The spline's state at (fractional) step ``tau`` (clipped to the table)."""
        tau = float(np.clip(tau, self.grid[0], self.grid[-1]))
        return np.array([np.interp(tau, self.grid, self.table[:, j])
                         for j in range(self.table.shape[1])])

    def progress_of(self, row: Mapping[str, float], lo: float | None = None,
                    hi: float | None = None) -> float:
        """The spline's step (between ``lo`` and ``hi``; default: all of it, extrapolation
        included) nearest the state of ``row``, distances scaled by 10 cm, angles by 0.1 rad,
        hand differences by 2 cm: where a replay in that state is along the skill."""
        scale = np.array([10.0, 0.1] if self.motor == "torso" else [2.0, 2.0, 2.0])
        now = np.array([float(row[c]) for c in self.columns])
        i0 = 0 if lo is None else int(np.searchsorted(self.grid, lo))
        i1 = len(self.grid) if hi is None else int(np.searchsorted(self.grid, hi, "right"))
        i1 = max(i1, i0 + 1)
        d = np.linalg.norm((self.table[i0:i1] - now) / scale, axis=1)
        return float(self.grid[i0 + int(np.argmin(d))])

    def action(self, row: Mapping[str, float], tau: float) -> tuple[float, ...]:
        """The action at progress ``tau`` from the observation ``row``."""
        now = np.array([float(row[c]) for c in self.columns])
        here, ahead = self.target(tau), self.target(tau + 1.0)
        rate = (ahead - here) / DT + self.gain * (here - now)
        if self.motor == "torso":
            d_rate, a_rate = rate[0], rate[1]
            dist, ang = max(now[0], 1.0), now[1]
            c = np.cos(ang)
            v = -d_rate / c if abs(c) > 0.2 else 0.0
            w = v * np.sin(ang) / dist - a_rate
            return (float(np.clip(v, -V_MAX, V_MAX)), float(np.clip(w, -W_MAX, W_MAX)))
        # the marker is fixed: the difference (marker - hand) moves against the hand
        return tuple(float(x) for x in np.clip(-rate, -HAND_MAX, HAND_MAX))


# -- replays --------------------------------------------------------------------------------
@dataclasses.dataclass(frozen=True)
class ReplayTrial:
    """One replay: the Table 2 skill, the policy kind, the trial index, whether the goal was
    reached, the steps taken."""

    skill: str
    policy: str
    trial: int
    success: bool
    steps: int


@dataclasses.dataclass
class ReplayResult:
    """Success rates of the replays.

    Attributes:
        per_skill: policy kind -> Table 2 skill -> success rate.
        chain: policy kind -> success rate of replaying the whole chain.
        trials: every replay.
    """

    per_skill: dict[str, dict[str, float]]
    chain: dict[str, float]
    trials: list[ReplayTrial]

    def to_dict(self) -> dict[str, Any]:
        return {"per_skill": self.per_skill, "chain": self.chain,
                "trials": [dataclasses.asdict(t) for t in self.trials]}


@dataclasses.dataclass(frozen=True)
class _Runner:
    """How to run one skill's policy: its action function, stop test and step budget."""

    skill: str
    act: Callable[[dict[str, Any], int], tuple[float, ...]]
    stop: Callable[[dict[str, Any], int], bool]
    max_steps: int


class _FourierEval:
    """A Fourier abstraction's features in plain numpy for one state at a time (the replay's
    hot loop, where a JAX call's dispatch costs more than the arithmetic; benchmarks/README.md);
    None from :meth:`of` for any other basis."""

    def __init__(self, abstraction: Any) -> None:
        self.lo = np.array([r[0] for r in abstraction.ranges], dtype=float)
        self.hi = np.array([r[1] for r in abstraction.ranges], dtype=float)
        self.coeffs = np.asarray(abstraction._coeffs, dtype=float)
        self.clip = bool(abstraction.clip)

    @classmethod
    def of(cls, abstraction: Any) -> _FourierEval | None:
        from cst_bayes.abstraction import load_abstraction  # the registry, never the plugin module

        return cls(abstraction) if isinstance(abstraction, load_abstraction("fourier")) else None

    def __call__(self, state: np.ndarray) -> np.ndarray:
        x = (state - self.lo) / (self.hi - self.lo)
        if self.clip:
            x = np.clip(x, 0.0, 1.0)
        return np.cos(np.pi * (self.coeffs @ x))


def _skill_functions(node_skill: Any) -> tuple[Callable[[np.ndarray], np.ndarray],
                                               Callable[[np.ndarray], float]]:
    """``(act, value)`` of a ridge skill at one raw state: numpy evaluations of the same linear
    maps when both bases are Fourier (:class:`_FourierEval`), else the skill's own methods."""
    fp = _FourierEval.of(node_skill.policy_abstraction)
    fv = _FourierEval.of(node_skill.abstraction)
    policy = node_skill.policy
    if fp is None or fv is None or not hasattr(policy, "coef_") or node_skill.weights is None:
        return (lambda s: node_skill.act(s[None, :])[0],
                lambda s: float(node_skill.value(s[None, :])[0]))
    coef = np.atleast_2d(np.asarray(policy.coef_, dtype=float))
    intercept = np.asarray(policy.intercept_, dtype=float)
    weights = np.asarray(node_skill.weights, dtype=float)[: len(fv.coeffs)]
    return (lambda s: coef @ fp(s) + intercept, lambda s: float(fv(s) @ weights))


def _ridge_runner(skill: str, node_skill: Any, steps: int) -> _Runner:
    """Run a tree skill's ridge policy until its value fit says the goal is reached.

    Args:
        skill: the Table 2 skill name.
        node_skill: the tree node's fitted :class:`~cst_bayes.skill.Skill`.
        steps: the demonstrated length of the skill (sets the step budget).

    Returns:
        The skill's :class:`_Runner`.
    """
    motor = skill_motor(skill)
    cols = list(node_skill.abstraction.columns)
    acts = list(node_skill.actions)
    idx = ([acts.index("act_v"), acts.index("act_w")] if motor == "torso" else
           [acts.index(f"act_hand_{a}") for a in ("dx", "dy", "dz")])

    act_of, value_of = _skill_functions(node_skill)

    def act(row: dict[str, Any], k: int) -> tuple[float, ...]:
        a = act_of(np.array([row[c] for c in cols], dtype=float))
        return tuple(float(a[i]) for i in idx)

    def stop(row: dict[str, Any], k: int) -> bool:
        if row["switch_pressed"]:
            return True
        value = value_of(np.array([row[c] for c in cols], dtype=float))
        return value >= -1.0  # the value fit (time to go, Section 3) says the goal is reached

    return _Runner(skill, act, stop, max(2 * steps, steps + 40))


def _spline_runner(skill: str, policy: SplinePolicy) -> _Runner:
    """Follow the spline by progress, not by the clock: each step the state is projected onto
    the spline a little ahead of the last projection, and the target is one step beyond it."""
    at: dict[str, float] = {}

    def tau(row: dict[str, Any], k: int) -> float:
        if k == 0 or "tau" not in at:  # join the spline where the replay starts
            at["tau"] = policy.progress_of(row)
            at["k"] = k
        elif at["k"] != k:
            at["tau"] = policy.progress_of(row, at["tau"] - 1.0, at["tau"] + 4.0)
            at["k"] = k
        return at["tau"]

    def act(row: dict[str, Any], k: int) -> tuple[float, ...]:
        return policy.action(row, tau(row, k))

    def stop(row: dict[str, Any], k: int) -> bool:
        return (tau(row, k) >= policy.steps - 1.5 + policy.overrun
                or bool(row["switch_pressed"]))

    return _Runner(skill, act, stop, 2 * policy.steps + policy.overrun + 40)


def _run(sim: RedRoom, runner: _Runner) -> int:
    """Replay one skill from the current state; returns the steps taken."""
    motor = skill_motor(runner.skill)
    counter = {"k": 0}

    def policy(row: dict[str, Any]) -> tuple[float, ...]:
        a = runner.act(row, counter["k"])
        counter["k"] += 1
        return a

    def stop(row: dict[str, Any]) -> bool:
        return runner.stop(row, counter["k"])

    _, rows = run_policy(sim, motor, policy, stop, max_steps=runner.max_steps,
                         gaze=skill_object(runner.skill), label=f"replay:{runner.skill}")
    return len(rows)


def _draw(rng: np.random.Generator, kind: str) -> tuple[float, float, float, float]:
    """One displacement ``(dx cm, dy cm, dtheta rad, dz cm)`` of :data:`PERTURBATION`'s
    ``kind`` ("torso", "start": dz = 0; "hand": dtheta = 0)."""
    dp, second = PERTURBATION[kind]
    dx, dy = rng.uniform(-dp, dp), rng.uniform(-dp, dp)
    if kind == "hand":
        return (float(dx), float(dy), 0.0, float(rng.uniform(-second, second)))
    return (float(dx), float(dy), float(rng.uniform(-second, second)), 0.0)


def _displace(sim: RedRoom, d: tuple[float, float, float, float]) -> bool:
    """Displace the robot by ``d`` (see :func:`_draw`); returns whether the new start is
    physically valid: the robot is at least :data:`CLEARANCE` from every wall and object, and
    the straight line it was moved along crosses none (it has not been put through a wall)."""
    bc = sim.bc
    x, y, th = sim.pose()
    nx, ny = x + d[0], y + d[1]
    hit = bc.rayTestBatch([[x / 100, y / 100, 0.3]], [[nx / 100, ny / 100, 0.3]],
                          collisionFilterMask=ROOM_GROUP)[0]
    sim.set_pose(nx, ny, th + d[2], retract_arm=False)
    if d[3]:
        sim.robot.reset_arm(sim.robot.hand_target + np.array([0.0, 0.0, d[3] / 100]))
    near = bc.getClosestPoints(sim.robot.body, sim.room, CLEARANCE)
    return hit[0] == -1 and not near


def place(sim: RedRoom, snap: Any, rng: np.random.Generator, kind: str
          ) -> tuple[float, float, float, float]:
    """Draw displacements of ``kind`` until one from ``snap`` is physically valid
    (:func:`_displace`); leaves the simulator there and returns the displacement.

    Raises:
        RuntimeError: no valid displacement in :data:`MAX_DRAWS` draws.
    """
    for _ in range(MAX_DRAWS):
        d = _draw(rng, kind)
        sim.restore(snap)
        if _displace(sim, d):
            return d
    raise RuntimeError(f"no physically valid {kind} displacement in {MAX_DRAWS} draws: "
                       f"{sim.state_dict()}")


def _skill_starts(sim: RedRoom, policy: Sequence[str] = OPTIMAL_POLICY
                 ) -> tuple[dict[str, Any], dict[str, int]]:
    """:func:`skill_starts`, and the index in ``policy`` of the controller that each skill's
    start state is reached in."""
    snaps: dict[str, Any] = {}
    index: dict[str, int] = {}

    def take(skill: str, i: int) -> None:
        snaps[skill] = sim.snapshot()
        index[skill] = i

    for i, name in enumerate(policy):
        if name.startswith("navigate_"):
            obj = name[len("navigate_"):]
            phase = "through" if obj == "entrance" else "approach"
            if f"torso_{obj}:align" not in snaps:
                take(f"torso_{obj}:align", i)
            run_unlogged(sim, name, until_phase="align")
            take(f"torso_{obj}:{phase}", i)
            run_unlogged(sim, name)
        elif name == "hand_extend":
            take(f"hand_{sim.location()}", i)
            run_unlogged(sim, name)
        else:
            run_unlogged(sim, name)
    keep = [k for k in snaps if k in EXPECTED_SKILLS]
    for k in set(snaps) - set(keep):
        _release(sim, [snaps[k]])
    return {k: snaps[k] for k in keep}, {k: index[k] for k in keep}


def skill_starts(sim: RedRoom, policy: Sequence[str] = OPTIMAL_POLICY) -> dict[str, Any]:
    """Run ``policy``'s innate controllers (unlogged) from the current state, taking a
    :meth:`~RedRoom.snapshot` at the start of every Table 2 skill (the states
    :func:`~cst_bayes.domains.red_room.recorder.run_until_skill` reaches, in one pass).

    Raises:
        DemonstrationFailed: a controller failed.
    """
    return _skill_starts(sim, policy)[0]


def _release(sim: RedRoom, snaps) -> None:
    remove = getattr(sim.bc, "removeState", None)
    for snap in snaps:
        if remove is not None:
            remove(snap.bullet)


def evaluate_replay(skills: Mapping[str, Mapping[str, Any]], trials: int = 20, seed: int = 0,
                    kinds: Sequence[str] = ("spline", "ridge"),
                    progress: Callable[[str], None] | None = None) -> ReplayResult:
    """Replay every Table 2 skill and the whole chain ``trials`` times with each policy kind.

    Trial ``k`` resets the simulator with seed ``k`` (a perturbed start pose), runs the innate
    controllers once through the task taking a snapshot at each skill's start
    (:func:`skill_starts`), and replays each skill from its snapshot displaced at random
    (:data:`PERTURBATION`, redrawn until physically valid: :func:`place`; the same
    displacement for every policy kind); the chain is replayed from the start pose displaced
    the same way (the torso's half-widths).

    Args:
        skills: Table 2 skill name -> ``{"spline": SplinePolicy, "steps": demonstrated length,
            <ridge kind>: Skill, ...}``: every kind other than ``"spline"`` names a ridge
            :class:`~cst_bayes.trees.skill.Skill` (``"ridge"``: the tree's own).
        trials: replays per skill and of the chain.
        seed: seed of the displacements.
        kinds: the policy kinds to replay (``"spline"`` or a ridge key of ``skills``).
        progress: called with a message after each trial.
    """
    names = [s for s in EXPECTED_SKILLS if s in skills]
    runners: dict[str, list[_Runner]] = {}
    for kind in kinds:
        if kind == "spline":
            runners[kind] = [_spline_runner(n, skills[n]["spline"]) for n in names]
        elif all(skills[n].get(kind) is not None for n in names):
            runners[kind] = [_ridge_runner(n, skills[n][kind], int(skills[n]["steps"]))
                             for n in names]
        else:
            raise ValueError(f"unknown policy kind {kind!r}: 'spline' or a ridge skill key of "
                             "every skill")
    rng = np.random.default_rng(seed)
    out: list[ReplayTrial] = []
    with RedRoom(seed=0) as sim:
        for k in range(trials):
            sim.reset(seed=k)
            start = sim.snapshot()
            snaps = skill_starts(sim)
            for i, name in enumerate(names):
                offset = place(sim, snaps[name], rng, skill_motor(name))
                for kind in kinds:
                    sim.restore(snaps[name])
                    _displace(sim, offset)
                    steps = _run(sim, runners[kind][i])
                    out.append(ReplayTrial(name, kind, k, goal_reached(sim, name), steps))
            offset = place(sim, start, rng, "start")
            for kind in kinds:
                sim.restore(start)
                _displace(sim, offset)
                steps = 0
                for runner in runners[kind]:
                    steps += _run(sim, runner)
                    if sim.done:
                        break
                out.append(ReplayTrial("chain", kind, k, bool(sim.done), steps))
            _release(sim, [start, *snaps.values()])
            if progress is not None:
                progress(f"replay trial {k + 1}/{trials}")
    per_skill = {kind: {n: float(np.mean([t.success for t in out
                                          if t.policy == kind and t.skill == n]))
                        for n in names} for kind in kinds}
    chain = {kind: float(np.mean([t.success for t in out
                                  if t.policy == kind and t.skill == "chain"]))
             for kind in kinds}
    return ReplayResult(per_skill, chain, out)


# -- from a skill tree ----------------------------------------------------------------------
def true_spans(frame) -> list[tuple[int, int, str]]:
    """The ground-truth skills of a demonstration: ``(start, end, skill)`` runs of
    :func:`~cst_bayes.domains.red_room.recorder.skill_of` over its ``controller`` column."""
    out: list[list[Any]] = []
    for t, label in enumerate(frame["controller"]):
        name = skill_of(str(label))
        if out and out[-1][2] == name:
            out[-1][1] = t + 1
        else:
            out.append([t, t + 1, name])
    return [(int(s), int(e), str(n)) for s, e, n in out]


def skill_nodes(forest, frames: Mapping[str, Any]) -> dict[str, int]:
    """Table 2 skill -> the tree node that holds it: the node whose segments overlap that
    skill's ground-truth span (over all demonstrations in ``frames``, by name) the most, among
    nodes of the skill's abstraction."""
    spans = {name: true_spans(frame) for name, frame in frames.items()}
    out: dict[str, int] = {}
    for skill, abstraction in zip(EXPECTED_SKILLS, TABLE2_ABSTRACTIONS, strict=True):
        best, best_overlap = None, 0
        for node in forest.nodes.values():
            if node.abstraction != abstraction:
                continue
            overlap = 0
            for ref in node.segments:
                for s, e, name in spans.get(ref.demo, ()):
                    if name == skill:
                        overlap += max(0, min(e, ref.end) - max(s, ref.start))
            if overlap > best_overlap:
                best, best_overlap = node.id, overlap
        if best is not None:
            out[skill] = best
    return out


def perturbed_executions(runs: int = 5, seed: int = AUGMENT_SEED,
                         policy: Sequence[str] = OPTIMAL_POLICY,
                         progress: Callable[[str], None] | None = None) -> dict[str, list[Any]]:
    """Data augmentation for the ridge policies: the innate controllers executed from
    perturbed skill starts, logged.

    Run ``k`` resets the simulator with seed ``seed + k``, takes the skill starts
    (:func:`skill_starts`), and from each Table 2 skill's start displaced as for a replay
    (:func:`place`, its own generator seeded ``seed + k``) runs the controllers that the skill
    is made of, logging. Every logged row goes to the skill its controller phase belongs to
    (:func:`~cst_bayes.domains.red_room.recorder.skill_of`): from an off-normal approach start
    the navigation controller first re-aligns, and those rows are align data. Executions whose
    controller fails are dropped.

    Args:
        runs: start poses (each gives one execution from every skill's start).
        seed: seed of the first start pose and of its displacements.
        policy: the controller sequence.
        progress: called with a message after each run.

    Returns:
        Table 2 skill -> the logged frames (rows of that skill only).
    """
    from cst_bayes.domains.red_room.controllers import run_controller

    out: dict[str, list[Any]] = {s: [] for s in EXPECTED_SKILLS}
    with RedRoom(seed=seed) as sim:
        for k in range(runs):
            sim.reset(seed=seed + k)
            rng = np.random.default_rng(seed + k)
            snaps, index = _skill_starts(sim, policy)
            names = [s for s in EXPECTED_SKILLS if s in snaps]
            for j, name in enumerate(names):
                place(sim, snaps[name], rng, skill_motor(name))
                stop = index[names[j + 1]] if j + 1 < len(names) else len(policy)
                sim.recording, sim.log = True, []
                ok = True
                try:
                    for i in range(index[name], max(stop, index[name] + 1)):
                        if not run_controller(sim, policy[i]).success:
                            ok = False
                            break
                        if sim.done:
                            break
                finally:
                    sim.recording = False
                frame = sim.frame()
                if not ok or frame.empty:
                    continue
                skill = frame["controller"].map(lambda c: skill_of(str(c)))
                for other in out:
                    rows = frame[(skill == other).to_numpy()]
                    if len(rows):
                        out[other].append(rows.reset_index(drop=True))
            _release(sim, snaps.values())
            if progress is not None:
                progress(f"perturbed innate executions {k + 1}/{runs}")
    return out


def augmented_skill(forest, node_id: int, extra: Sequence[Any], folds: int = 10,
                    seed: int = 0):
    """The node's ridge skill with its policy refitted on its demonstrated states and actions
    plus the rows of ``extra`` frames (:func:`perturbed_executions`): the same 5th-order
    Fourier basis, the ridge penalty again by ``folds``-fold cross-validation
    (:func:`~cst_bayes.trees.skill.fit_policy`); initiation set and
    value function are the tree's."""
    from cst_bayes.trees.skill import fit_policy, skill_features

    node = forest.nodes[node_id]
    base = forest.skills[node_id]
    columns = list(forest.library[node.abstraction].columns)
    data = forest.skill_data(node_id, list(base.actions))
    extra = [f for f in extra if len(f)]
    inside = np.concatenate([data["inside"], *[f[columns].to_numpy(float) for f in extra]])
    acts = np.concatenate([data["actions"],
                           *[f[list(base.actions)].to_numpy(float) for f in extra]])
    policy = fit_policy(skill_features(base.policy_abstraction, inside), acts, folds=folds,
                        seed=seed)
    return dataclasses.replace(base, policy=policy)


def replay_inputs(forest, frames: Mapping[str, Any],
                  executions: Mapping[str, Sequence[Any]] | None = None
                  ) -> dict[str, dict[str, Any]]:
    """What :func:`evaluate_replay` needs for each Table 2 skill found in ``forest`` (whose
    skills must have been fitted with the action columns): the node's ridge skill, its
    successor's (the parent's; None for a root), a spline policy through the node's first
    segment (plus the state it led to), and, given ``executions``
    (:func:`perturbed_executions`), ``"ridge_aug"``: the ridge skill refitted on them too
    (:func:`augmented_skill`)."""
    out: dict[str, dict[str, Any]] = {}
    for skill, node_id in skill_nodes(forest, frames).items():
        node = forest.nodes[node_id]
        ref = node.segments[0]
        frame = frames[ref.demo]
        columns = forest.library[node.abstraction].columns
        states = frame[list(columns)].to_numpy()[ref.start:min(ref.end + 1, len(frame))]
        out[skill] = {
            "node": node_id,
            "ridge": forest.skills.get(node_id),
            "successor": None if node.parent is None else forest.skills.get(node.parent),
            "spline": SplinePolicy.fit(states, columns, skill_motor(skill),
                                       overrun=8 if skill == EXPECTED_SKILLS[-1] else 0),
            "steps": ref.end - ref.start,
        }
        if executions is not None:
            out[skill]["ridge_aug"] = augmented_skill(forest, node_id,
                                                      executions.get(skill, ()))
    return out


def replay_forest(forest, frames: Mapping[str, Any], trials: int = 20, seed: int = 0,
                  kinds: Sequence[str] = ("spline", "ridge", "ridge_aug"),
                  augment_runs: int = 5,
                  progress: Callable[[str], None] | None = None) -> ReplayResult:
    """Fit the forest's skills with the action columns (if not fitted yet) and replay every
    Table 2 skill found in it (:func:`replay_inputs`, :func:`evaluate_replay`).

    Args:
        forest: the merged skill forest, its demonstrations attached.
        frames: the demonstrations' full logs (ground truth included), by name.
        trials: replays per skill and of the chain.
        seed: seed of the displacements.
        kinds: the policy kinds: ``"spline"``, ``"ridge"`` (the tree's skills, trained on the
            demonstrations) and ``"ridge_aug"`` (also trained on ``augment_runs`` perturbed
            innate executions of every skill, :func:`perturbed_executions`).
        augment_runs: start poses of the perturbed innate executions.
        progress: called with a message after each trial.
    """
    import warnings

    ridge = [k for k in kinds if k != "spline"]
    if ridge and not all(s.policy is not None for s in forest.skills.values()):
        from cst_bayes.config import CSTConfig

        model = CSTConfig.from_dict(forest.config).build_merge_model()
        with warnings.catch_warnings():  # ill-conditioned folds of the 216-feature hand bases
            warnings.simplefilter("ignore")
            forest = forest.fit_skills(actions=ACTION_COLUMNS, model=model)
    executions = None
    if "ridge_aug" in kinds:
        executions = perturbed_executions(augment_runs, progress=progress)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        inputs = replay_inputs(forest, frames, executions)
        return evaluate_replay(inputs, trials=trials, seed=seed, kinds=kinds,
                               progress=progress)
