"""An expert Pinball player: beam search over held actions, guided by the distance to the hole.

The paper's demonstrations came from a human expert. Here a planner over the simulator plays
the way a good player does: it pushes the ball along the shortest way round the obstacles and
uses the bounces it meets on the way.

**Search.** A node is a ball state. Each of the 5 actions is *held* for ``hold`` steps (a
player's key press lasts several steps); all children of a level are simulated at once with the
batched simulator (:meth:`~.sim.Pinball.rollout_batch`). Children are de-duplicated on a grid
over the state (cells of ``cell`` in position and ``vcell`` in velocity, offset at random per
seed) against every cell seen so far, so the search never revisits a region of state space and
cannot circle. The ``width`` children with the smallest *cost-to-go* survive: the geodesic
distance from the ball to the hole round the obstacles (:func:`distance_field`, computed once
per map on a grid of the ball's free positions), plus a seeded jitter of ``jitter`` board
units that varies the tie-breaking from seed to seed. The search stops at the first child that
reaches the hole; its actions are replayed from the start with the single-ball simulator, so
the demonstration is an exact simulator trajectory.

**Variation.** Each seed draws the grid offset and the jitter, and the hold length from
``holds``: the 5 demonstrations from one start are different plays of the same route family,
as 5 human plays would be.
"""

from __future__ import annotations

import dataclasses
import heapq

import jax
import numpy as np
import pandas as pd

from cst_bayes.domains.pinball.maps import PinballMap
from cst_bayes.domains.pinball.sim import Pinball
from cst_bayes.errors import CSTError

__all__ = ["PlanningError", "Demonstration", "distance_field", "plan", "demonstrate",
           "COLUMNS"]

COLUMNS = ("t", "x", "y", "xdot", "ydot", "action", "reward")
"""The CSV columns of a demonstration: the state *before* the step's action, the action and the
reward it earned (the last row's reward includes the +10,000 of the hole)."""


class PlanningError(CSTError):
    """The expert found no way to the hole within its level budget."""


@dataclasses.dataclass(frozen=True)
class Demonstration:
    """One expert play.

    Attributes:
        frame: the CSV table (:data:`COLUMNS`), one row per step.
        start: index of the map's start state.
        seed: the planner's seed.
        hold: steps each action was held.
        expanded: nodes expanded by the search.
    """

    frame: pd.DataFrame
    start: int
    seed: int
    hold: int
    expanded: int

    @property
    def steps(self) -> int:
        return len(self.frame)

    @property
    def total_return(self) -> float:
        return float(self.frame["reward"].sum())


def distance_field(m: PinballMap, resolution: int = 100) -> np.ndarray:
    """Geodesic distance (board units) from each grid position to the hole, round obstacles.

    A cell (centre ``((i + 1/2) / n, (j + 1/2) / n)``, array index ``[j, i]``) is free when a
    ball centred there overlaps no obstacle (distance to every edge above the radius, outside
    every polygon). Distances are shortest 8-connected paths through free cells from the cells
    whose centre lies in the hole; ``inf`` where the hole cannot be reached.
    """
    n = resolution
    c = (np.arange(n) + 0.5) / n
    X, Y = np.meshgrid(c, c)
    P = np.stack([X.ravel(), Y.ravel()], axis=1)
    free = np.ones(len(P), bool)
    for pts in m.obstacles:
        a, b = pts, np.roll(pts, 1, axis=0)
        ab = b - a
        ap = P[:, None, :] - a[None]
        t = np.clip((ap * ab).sum(-1) / (ab * ab).sum(-1), 0.0, 1.0)
        dist = np.linalg.norm(ap - t[..., None] * ab, axis=-1).min(axis=1)
        y1, y2 = a[:, 1][None], b[:, 1][None]
        cross = (y1 > P[:, 1:2]) != (y2 > P[:, 1:2])
        with np.errstate(divide="ignore", invalid="ignore"):
            xs = (b[:, 0] - a[:, 0])[None] * (P[:, 1:2] - y1) / (y2 - y1) + a[:, 0][None]
        inside = (np.sum(cross & (P[:, 0:1] < xs), axis=1) % 2) == 1
        free &= (dist > m.radius) & ~inside
    free = free.reshape(n, n)
    dist = np.full((n, n), np.inf)
    goal = np.hypot(X - m.target[0], Y - m.target[1]) < m.target_radius
    # Dijkstra on the 8-connected grid (steps of 1/n and sqrt(2)/n)
    heap = [(0.0, j, i) for j, i in zip(*np.nonzero(goal & free), strict=True)]
    for _, j, i in heap:
        dist[j, i] = 0.0
    heapq.heapify(heap)
    steps = [(dj, di, np.hypot(dj, di) / n) for dj in (-1, 0, 1) for di in (-1, 0, 1)
             if dj or di]
    while heap:
        d, j, i = heapq.heappop(heap)
        if d > dist[j, i]:
            continue
        for dj, di, w in steps:
            jj, ii = j + dj, i + di
            if 0 <= jj < n and 0 <= ii < n and free[jj, ii] and d + w < dist[jj, ii]:
                dist[jj, ii] = d + w
                heapq.heappush(heap, (d + w, jj, ii))
    return dist


def _lookup(field: np.ndarray, xy: np.ndarray) -> np.ndarray:
    n = field.shape[0]
    i = np.clip((xy[:, 0] * n).astype(int), 0, n - 1)
    j = np.clip((xy[:, 1] * n).astype(int), 0, n - 1)
    return field[j, i]


def plan(sim: Pinball, start: int = 0, seed: int = 0, width: int = 256,
         holds: tuple[int, ...] = (3, 4, 5), cell: float = 0.02, vcell: float = 0.2,
         jitter: float = 0.01, max_levels: int = 400,
         field: np.ndarray | None = None) -> tuple[np.ndarray, int, int]:
    """Search for an action sequence that takes the ball from start ``start`` into the hole.

    Returns:
        ``(actions, hold, expanded)``: the per-step actions (the last macro cut at the step
        that reached the hole), the hold length used and the number of nodes expanded.

    Raises:
        PlanningError: no child reached the hole within ``max_levels`` levels, or the search
            ran out of unvisited states.
    """
    rng = np.random.default_rng(seed)
    hold = int(rng.choice(holds))
    offset = rng.uniform(0.0, 1.0, 4)
    field = distance_field(sim.map) if field is None else field
    A = sim.num_actions
    frontier = np.asarray(sim.reset(start))[None]
    seen: set = set()
    levels: list[tuple[np.ndarray, np.ndarray]] = []  # (parent index, action) per level
    expanded = 0
    scale = np.array([cell, cell, vcell, vcell])
    for _ in range(max_levels):
        N = len(frontier)
        # one batch shape for every level (padded with copies of the first node), so the
        # batched rollout compiles once
        padded = np.concatenate([frontier, np.repeat(frontier[:1], width - N, axis=0)])
        states = np.repeat(padded, A, axis=0)
        acts = np.tile(np.arange(A), width)
        out = sim.rollout_batch(states, np.repeat(acts[:, None], hold, axis=1))
        out = jax.tree.map(lambda v, n=N * A: np.asarray(v)[:n], out)
        acts = acts[:N * A]
        expanded += N
        done = np.asarray(out.done)  # (N*A, hold)
        if done.any():
            k = int(np.argmax(done.any(axis=1)))
            t = int(np.argmax(done[k]))
            seq = [np.full(t + 1, acts[k])]
            idx = k // A
            for parents, actions in reversed(levels):
                seq.append(np.full(hold, actions[idx]))
                idx = parents[idx]
            return np.concatenate(seq[::-1]).astype(np.int32), hold, expanded
        final = np.asarray(out.state[:, -1])
        ok = ~np.asarray(out.escaped).any(axis=1)
        keys = np.floor(final / scale + offset).astype(np.int64)
        cost = _lookup(field, final[:, :2]) + rng.uniform(0.0, jitter, len(final))
        cost[~ok] = np.inf
        order = np.argsort(cost, kind="stable")
        keep = []
        for i in order:
            if not np.isfinite(cost[i]):
                break
            key = tuple(keys[i])
            if key in seen:
                continue
            seen.add(key)
            keep.append(i)
            if len(keep) == width:
                break
        if not keep:
            raise PlanningError(f"start {start}, seed {seed}: the search ran out of unvisited "
                                f"states after {len(levels)} levels")
        keep = np.array(keep)
        levels.append(((keep // A), acts[keep]))
        frontier = final[keep]
    raise PlanningError(f"start {start}, seed {seed}: no way to the hole within {max_levels} "
                        f"levels of {hold} steps (width {width}); raise max_levels or width")


def demonstrate(sim: Pinball, start: int = 0, seed: int = 0, **options) -> Demonstration:
    """Plan from start ``start`` and replay the plan: an exact simulator trajectory.

    Raises:
        PlanningError: the planner failed, or the replay did not end in the hole.
    """
    actions, hold, expanded = plan(sim, start, seed, **options)
    s0 = np.asarray(sim.reset(start))
    out = sim.rollout(s0, actions)
    states = np.asarray(out.state)
    before = np.vstack([s0[None], states[:-1]])
    done = np.asarray(out.done)
    if not done[-1] or done[:-1].any():
        raise PlanningError(f"start {start}, seed {seed}: the replayed plan does not end in the "
                            "hole at its last step")
    frame = pd.DataFrame({"t": np.arange(len(actions)), "x": before[:, 0], "y": before[:, 1],
                          "xdot": before[:, 2], "ydot": before[:, 3],
                          "action": actions.astype(int), "reward": np.asarray(out.reward)})
    return Demonstration(frame, start, seed, hold, expanded)
