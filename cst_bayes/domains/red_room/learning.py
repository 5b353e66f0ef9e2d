"""Learning to sequence the innate controllers (Section 7; Konidaris et al., 2011a).

The robot does not know the solution. It sees the task through an abstract state::

    (location, arm extended, button pressed, door unlocked, switch pressed)

where ``location`` is the object it stands at, "start" while it has not moved from the
episode's start pose, and "none" anywhere else (e.g. where a failed controller left it, in
front of the shut door). In each abstract state the applicable controllers are: navigating to
every object in line of sight (other than the one it is at), and, at the button, handle or
switch, ``hand_extend`` (arm not extended) or a directional hand controller (arm extended).
Every choice is executed for real in the simulator.

The robot keeps a transition model (counts of which controller from which abstract state led
where, and the mean simulated time it took) and plans on it by value iteration with a reward
of -1 per second of controller execution, optimistic about untried (state, controller)
pairs (an untried pair is valued as if it reached the goal at no cost: R-max style
exploration). Episodes (start pose to switch pressed) repeat until one runs entirely on
tried pairs, reaches the goal, and follows the greedy plan of the final model: the greedy
policy is then stable, and optimal for the model.

Two things keep that model honest (without them the learner got stuck on some seeds):

* The start is its own abstract state. Were it "none", like every pose a failed controller
  leaves the robot in, the outcomes of controllers run from such poses (a navigation that
  times out from beside the shut door) would be charged to the start, and the optimal first
  controller, judged by one unlucky execution elsewhere, would never be tried from the start.
* A controller that leaves the abstract state unchanged (it failed, or "succeeded" without
  arriving) is recorded as a transition to the same state with its real duration, so value
  iteration sees what it cost, and it is not run again until the abstract state changes:
  the controllers are deterministic, and repeating one from where it just failed is a loop
  that the model, which cannot tell the poses within one abstract state apart, would not see
  (it would only learn that a cheap controller "sometimes" works, and repeat it up to the
  per-episode cap). When every applicable controller has failed so, the robot is stuck and
  the episode ends.
"""

from __future__ import annotations

import time
from collections import defaultdict
from dataclasses import dataclass, field

import numpy as np

from cst_bayes.domains.red_room.controllers import HAND_PRIMITIVES, run_controller
from cst_bayes.domains.red_room.room import TOUCHABLE
from cst_bayes.domains.red_room.sensing import wrap
from cst_bayes.domains.red_room.sim import RedRoom
from cst_bayes.errors import CSTError

__all__ = [
    "AbstractState", "TransitionModel", "LearningResult", "abstract_state", "applicable",
    "learn_task", "OPTIMAL_POLICY", "START_TOLERANCE", "LearningError",
]

OPTIMAL_POLICY: tuple[str, ...] = (
    "navigate_button", "hand_extend", "hand_forward",
    "navigate_handle", "hand_extend", "hand_down",
    "navigate_entrance", "navigate_switch", "hand_extend", "hand_forward",
)
"""The optimal controller sequence (what :func:`learn_task` should find)."""


class LearningError(CSTError):
    """The task learner did not find the optimal controller sequence
    (:meth:`LearningResult.require_optimal`): demonstrations of its policy would not show the
    task's skills."""


@dataclass(frozen=True, order=True)
class AbstractState:
    """The abstract state that the learner plans over.

    Attributes:
        location: the object the robot is at, "start" (it has not moved from the episode's
            start pose), or "none".
        arm_extended: the hand is at the extended pose.
        button_pressed: the button has been pressed (room latch).
        door_unlocked: the door has been opened (room latch).
        switch_pressed: the switch has been pressed (the goal).
    """

    location: str
    arm_extended: bool
    button_pressed: bool
    door_unlocked: bool
    switch_pressed: bool

    def __str__(self) -> str:
        flags = "".join(c if v else "-" for c, v in zip(
            "ABDS", (self.arm_extended, self.button_pressed, self.door_unlocked,
                     self.switch_pressed), strict=True))
        return f"{self.location}/{flags}"


START_TOLERANCE: tuple[float, float] = (0.02, 0.05)
"""How far (m, rad) the robot may be from the episode's start pose and still be at "start"."""


def abstract_state(sim: RedRoom, start_pose: tuple[float, float, float] | None = None
                   ) -> AbstractState:
    """The abstract state of the simulator's current physical state.

    Args:
        sim: the simulator.
        start_pose: the episode's start pose (x m, y m, heading rad): where the robot is at no
            object and within :data:`START_TOLERANCE` of it, its location is "start". None:
            the current pose is the start pose (call it right after ``reset``).
    """
    ts = sim.task_state()
    loc = sim.location()
    if loc == "none":
        x, y, th = sim.robot.pose()
        x0, y0, th0 = (x, y, th) if start_pose is None else start_pose
        if (np.hypot(x - x0, y - y0) <= START_TOLERANCE[0]
                and abs(float(wrap(th - th0))) <= START_TOLERANCE[1]):
            loc = "start"
    return AbstractState(loc, sim.arm_extended(), ts.button_pressed, ts.door_unlocked,
                         ts.switch_pressed)


def applicable(sim: RedRoom) -> list[str]:
    """The controllers applicable in the current state (see the module docstring)."""
    loc = sim.location()
    acts = [f"navigate_{o}" for o in sim.visible_objects() if o != loc]
    if loc in TOUCHABLE:
        if sim.arm_extended():
            acts += [f"hand_{d}" for d in HAND_PRIMITIVES]
        else:
            acts.append("hand_extend")
    return acts


def _counter() -> defaultdict:
    """A fresh ``defaultdict(int)`` (a named function, so that a model can be pickled)."""
    return defaultdict(int)


@dataclass
class TransitionModel:
    """Counts-based model of the controllers' effects on the abstract state.

    Attributes:
        actions: the controllers found applicable in each visited state (union over visits;
            which objects are in line of sight can depend on the exact position).
        counts: executions of each (state, controller).
        outcomes: for each (state, controller), how often each next state followed.
        seconds: total simulated seconds of each (state, controller).
    """

    actions: dict[AbstractState, list[str]] = field(default_factory=dict)
    counts: dict[tuple[AbstractState, str], int] = field(
        default_factory=lambda: defaultdict(int))
    outcomes: dict[tuple[AbstractState, str], dict[AbstractState, int]] = field(
        default_factory=lambda: defaultdict(_counter))
    seconds: dict[tuple[AbstractState, str], float] = field(
        default_factory=lambda: defaultdict(float))
    _values: dict[AbstractState, float] = field(default_factory=dict, repr=False)

    def visit(self, s: AbstractState, acts: list[str]) -> None:
        """Record controllers found applicable in ``s`` (the union over visits)."""
        known = self.actions.setdefault(s, [])
        known.extend(a for a in acts if a not in known)

    def update(self, s: AbstractState, a: str, s2: AbstractState, seconds: float) -> None:
        """Record one execution of ``a`` from ``s`` that led to ``s2`` in ``seconds``."""
        self.counts[(s, a)] += 1
        self.outcomes[(s, a)][s2] += 1
        self.seconds[(s, a)] += seconds

    def tried(self, s: AbstractState, a: str) -> bool:
        """Whether ``a`` has been executed from ``s``."""
        return self.counts.get((s, a), 0) > 0

    def live_states(self) -> set[AbstractState]:
        """The states from which the model offers a way to the goal: goal states, states with
        an untried controller (optimistically, the goal), and, recursively, states with a
        tried controller that led at least once to a live state or to one never visited
        (valued optimistically, like an untried controller)."""
        live = {s for s, acts in self.actions.items()
                if s.switch_pressed or any(not self.tried(s, a) for a in acts)}
        grew = True
        while grew:
            grew = False
            for s, acts in self.actions.items():
                if s not in live and any(s2 in live or s2 not in self.actions for a in acts
                                         for s2 in self.outcomes.get((s, a), ())):
                    live.add(s)
                    grew = True
        return live

    def solve(self, tol: float = 1e-6, max_iter: int = 5000, floor: float = -1e6
              ) -> tuple[dict[AbstractState, float], dict[tuple[AbstractState, str], float]]:
        """Value iteration (reward -1 per second, undiscounted, optimistic untried pairs).

        A state from which the model knows no way to the goal (every controller tried, and
        each led only back to such states: :meth:`live_states`) is a dead end: its value is
        ``floor`` at once, instead of falling by the controllers' cost every sweep (which would
        take ``max_iter`` sweeps and never converge).

        Returns:
            (V, Q): state values and (state, controller) values; goal states have V = 0.
        """
        states = list(self.actions)
        live = self.live_states()
        # warm start from the last solution (new data changes it little)
        value = {s: self._values.get(s, 0.0) if s in live else floor for s in states}
        q: dict[tuple[AbstractState, str], float] = {
            (s, a): floor for s in states if s not in live for a in self.actions[s]}
        states = [s for s in states if s in live and not s.switch_pressed]
        for _ in range(max_iter):
            delta = 0.0
            for s in states:
                best = floor
                for a in self.actions[s]:
                    n = self.counts.get((s, a), 0)
                    if n == 0:
                        qa = 0.0
                    else:
                        qa = -self.seconds[(s, a)] / n + sum(
                            c / n * value.get(s2, 0.0)
                            for s2, c in self.outcomes[(s, a)].items())
                    q[(s, a)] = max(qa, floor)
                    best = max(best, q[(s, a)])
                delta = max(delta, abs(best - value[s]))
                value[s] = best
            if delta < tol:
                break
        self._values = dict(value)
        return value, q

    def greedy_plan(self, start: AbstractState, max_len: int = 50) -> list[str]:
        """The greedy controller sequence from ``start``, following each controller's most
        frequent outcome, until the goal, an unknown outcome, or a repeated state."""
        _, q = self.solve()
        plan, s, seen = [], start, set()
        while not s.switch_pressed and s in self.actions and s not in seen and len(plan) < max_len:
            seen.add(s)
            acts = self.actions[s]
            if not acts:
                break
            a = max(acts, key=lambda c: (q.get((s, c), 0.0), -acts.index(c)))
            plan.append(a)
            outs = self.outcomes.get((s, a))
            if not outs:
                break
            s = max(outs, key=lambda s2: (outs[s2], str(s2)))
        return plan


@dataclass
class LearningResult:
    """Outcome of :func:`learn_task`.

    Attributes:
        episodes: number of episodes run (the last one executes the learned policy).
        episode_seconds: wall-clock seconds of each episode.
        episode_sim_seconds: simulated (robot) seconds of each episode.
        episode_controllers: the controllers executed in each episode.
        episode_explored: how many untried (state, controller) pairs each episode tried.
        policy: the learned controller sequence (greedy plan from the start state).
        optimal: whether ``policy`` equals :data:`OPTIMAL_POLICY`.
        model: the final transition model.
    """

    episodes: int
    episode_seconds: list[float]
    episode_sim_seconds: list[float]
    episode_controllers: list[list[str]]
    episode_explored: list[int]
    policy: list[str]
    optimal: bool
    model: TransitionModel

    @property
    def total_seconds(self) -> float:
        """Wall-clock seconds of all episodes."""
        return float(sum(self.episode_seconds))

    @property
    def total_sim_seconds(self) -> float:
        """Simulated seconds of all episodes (the robot's interaction time)."""
        return float(sum(self.episode_sim_seconds))

    def require_optimal(self, seed: int) -> None:
        """Raise :class:`LearningError` unless the learned policy is :data:`OPTIMAL_POLICY`.

        Args:
            seed: the seed :func:`learn_task` ran with (named in the message).

        Raises:
            LearningError: one line naming the seed, the episodes and the policy found.
        """
        if not self.optimal:
            found = ", ".join(self.policy) or "no controller"
            raise LearningError(
                f"learning did not find the optimal controller sequence for seed {seed} after "
                f"{self.episodes} episodes (found: {found})")

    def summary(self) -> str:
        """A short human-readable report."""
        lines = [f"learned in {self.episodes} episodes: {self.total_sim_seconds / 60:.1f} min of "
                 f"robot time, {self.total_seconds:.1f} s wall time"]
        for i, (w, t, c, e) in enumerate(zip(self.episode_seconds, self.episode_sim_seconds,
                                             self.episode_controllers, self.episode_explored,
                                             strict=True)):
            lines.append(f"  episode {i + 1}: {len(c)} controllers ({e} untried), "
                         f"{t / 60:.1f} min robot time, {w:.1f} s wall")
        lines.append("  policy: " + ", ".join(self.policy))
        return "\n".join(lines)


def learn_task(seed: int = 0, max_episodes: int = 30, max_controllers: int = 400,
               start_pose_noise: tuple[float, float] | None = (5.0, 0.1),
               verbose: bool = False) -> LearningResult:
    """Learn the Red Room task by optimistic exploration and value iteration.

    In each abstract state the robot runs the controller of highest value (ties broken at
    random), skipping those that already left the abstract state unchanged since it last
    changed (see the module docstring); an episode ends when the switch is pressed, when every
    applicable controller has so failed (the robot is stuck), or after ``max_controllers``.

    Args:
        seed: seed of the start poses and of tie-breaking among untried controllers.
        max_episodes: give up after this many episodes.
        max_controllers: cap on controller executions per episode.
        start_pose_noise: per-episode start-pose perturbation half-widths (cm, rad).
        verbose: print one line per controller execution.

    Returns:
        The :class:`LearningResult`; its ``optimal`` says whether the learned policy is
        :data:`OPTIMAL_POLICY`.
    """
    rng = np.random.default_rng(seed)
    model = TransitionModel()
    walls, sims, execs, explored_counts = [], [], [], []
    start_state = None
    with RedRoom(seed=seed, noise=False, start_pose_noise=start_pose_noise) as sim:
        sim.sensing = False
        for ep in range(max_episodes):
            t0 = time.perf_counter()
            sim.reset(seed=seed * 1000 + ep, start_pose_noise=start_pose_noise)
            sim.sensing = False
            start_pose = sim.robot.pose()
            executed: list[str] = []
            explored = 0
            s = abstract_state(sim, start_pose)
            start_state = s
            failed: set[str] = set()  # controllers that left s unchanged since we reached s
            while not s.switch_pressed and len(executed) < max_controllers:
                acts = applicable(sim)
                model.visit(s, acts)
                candidates = [a for a in acts if a not in failed]
                if not candidates:  # every applicable controller fails here: stuck
                    if verbose:
                        print(f"ep {ep + 1} {s!s:>18} stuck: every controller failed")
                    break
                _, q = model.solve()
                order = rng.permutation(len(candidates))
                a = max((candidates[i] for i in order), key=lambda c: q.get((s, c), 0.0))
                if not model.tried(s, a):
                    explored += 1
                res = run_controller(sim, a, record=False)
                s2 = abstract_state(sim, start_pose)
                model.visit(s2, [] if s2.switch_pressed else applicable(sim))
                model.update(s, a, s2, max(res.sim_seconds, 1.0))
                if verbose:
                    print(f"ep {ep + 1} {s!s:>18} {a:18} -> {s2!s:18} {res.reason:9} "
                          f"{res.sim_seconds:6.1f}s")
                executed.append(a)
                if s2 == s:
                    failed.add(a)
                else:
                    failed.clear()
                s = s2
            walls.append(time.perf_counter() - t0)
            sims.append(sim.t)
            execs.append(executed)
            explored_counts.append(explored)
            plan = model.greedy_plan(start_state)
            if explored == 0 and s.switch_pressed and plan == executed:
                break
    policy = model.greedy_plan(start_state) if start_state is not None else []
    return LearningResult(len(walls), walls, sims, execs, explored_counts, policy,
                          tuple(policy) == OPTIMAL_POLICY, model)
