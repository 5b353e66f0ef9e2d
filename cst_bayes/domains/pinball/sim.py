"""The Pinball simulator in JAX: pure step functions, vmappable over many balls.

The dynamics are those of pynball-rl 1.0.2 (the oracle; tests/domains/test_pinball_sim.py
compares trajectories), operation for operation in float64:

1. **Action.** Actions ``0..3`` add an impulse ``(+1, 0), (0, +1), (-1, 0), (0, -1)`` (plus
   Gaussian noise ``stddev * z`` when the map has any) divided by 5 to the velocity, which is
   then clipped to ``[-1, 1]`` per component; reward -5. Action 4 (no-op): a zero impulse,
   reward -1; the clip applies to it too (a bounce can leave a speed above 1, and the next
   step clips it whatever the action).
2. **Inner steps.** ``step_duration`` (20) times: move ``x += xdot * radius / step_duration``;
   test every obstacle; if exactly one obstacle collides, the velocity is reflected about the
   unit normal of the first colliding edge (``v - 2 (v . n) n``), or reversed when that obstacle
   reports two or more non-parallel colliding edges (a corner), and on the last inner step the
   ball moves once more (so that it leaves the obstacle); if two or more obstacles collide, the
   velocity is reversed. Then, if the ball touches the target (centre distance < sum of radii),
   the episode ends (+10,000) and the remaining inner steps are skipped.
3. **Drag.** The velocity is multiplied by ``drag`` (0.995), also on the final step.

**Collision of a ball with an edge** (pynball-rl's rule, reproduced with its tolerances): the edge
counts if the ball is *heading towards* the edge's line (the ray along the velocity meets it
ahead, or the ball is at rest; a velocity exactly parallel to the edge does not) and the circle
meets the segment (the quadratic ``|p0 + t d - c|^2 = r^2`` has a root with ``t`` in [0, 1],
where ``|c| <= 1e-12`` counts as touching, a discriminant within 1e-12 of zero as one root, and
roots within ``math.isclose`` of 0 or 1 as the end points). An obstacle is skipped when the ball's
bounding square misses its bounding box. Edges are scanned in order; an edge exactly parallel to
one already counted is not counted again.

**Which edges are tested.** Only the candidates of the grid cell where the ball starts the step
(:func:`~cst_bayes.domains.pinball.maps.candidate_edges`: every edge the ball could reach during
the step, at most 8 of the hard map's 100), in the original (obstacle, edge) order, so every
decision is the one the full scan makes; the full scan cost ~20x more per batched step.

**After the goal** a ball is frozen: further steps return it unchanged with reward 0 and
``done`` still set (pynball-rl instead refuses to step until reset). pynball-rl raises when the
ball leaves the unit square after a step; here the step's ``escaped`` flag is set instead (it
cannot happen with the shipped maps' walls).

Everything is a pure function of ``(MapArrays, state, action, noise)``; :class:`Pinball` jits and
vmaps them for a map. Run under float64 for the oracle's numbers (the wrapper methods are
:func:`~cst_bayes.runtime.precision.float64`).

>>> sim = Pinball.from_name("hard_two_starts")
>>> s = sim.reset(0)
>>> out = sim.step(s, 0)    # push right once: xdot 0.2, 20 moves of 0.2 * 0.015 / 20
>>> [round(float(v), 6) for v in out.state], float(out.reward), bool(out.done)
([0.058, 0.95, 0.199, 0.0], -5.0, False)
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from cst_bayes.domains.pinball.maps import MapArrays, PinballMap, load_map
from cst_bayes.runtime.precision import float64

__all__ = ["StepOut", "ACTIONS", "ACTION_NAMES", "THRUST_REWARD", "NOOP_REWARD", "GOAL_REWARD",
           "step", "rollout", "Pinball"]

ACTIONS = np.array([[1.0, 0.0], [0.0, 1.0], [-1.0, 0.0], [0.0, -1.0], [0.0, 0.0]])
"""Impulse direction of each action (pynball-rl's ACC_X, ACC_Y, DEC_X, DEC_Y, NOOP)."""
ACTION_NAMES = ("+x", "+y", "-x", "-y", "noop")
THRUST_REWARD = -5.0
NOOP_REWARD = -1.0
GOAL_REWARD = 10_000.0


class StepOut(NamedTuple):
    """One step's result.

    Attributes:
        state: ``(4,)`` ``x, y, xdot, ydot`` after the step.
        reward: the step's reward.
        done: the ball reached the target (now or before).
        escaped: the ball is outside the unit square (pynball-rl raises here).
    """

    state: jax.Array
    reward: jax.Array
    done: jax.Array
    escaped: jax.Array


def _isclose(v, target, rel: float = 1e-9, abs_: float = 1e-12):
    """``math.isclose(v, target, rel_tol=rel, abs_tol=abs_)`` elementwise."""
    diff = jnp.abs(target - v)
    return (v == target) | (diff <= jnp.abs(rel * target)) | (diff <= jnp.abs(rel * v)) | (
        diff <= abs_)


def _on_edge(t):
    """pynball-rl's ``0 <= clip_if_close(t) <= 1``."""
    return _isclose(t, 0.0) | _isclose(t, 1.0) | ((t >= 0.0) & (t <= 1.0))


class _Candidates(NamedTuple):
    """The edges of the ball's cell, gathered once per step (``K`` entries)."""

    p0: jax.Array      # (K, 2)
    d: jax.Array       # (K, 2)
    a: jax.Array       # (K,)
    normal: jax.Array  # (K, 2)
    box: jax.Array     # (K, 4) the bounding box of each entry's obstacle
    mask: jax.Array    # (K,)
    same: jax.Array    # (K, K)
    parallel: jax.Array  # (K, K)


def _candidates(m: MapArrays, x, y) -> _Candidates:
    """The candidate edges of the cell holding ``(x, y)`` (:func:`~.maps.candidate_edges`)."""
    G = m.grid
    gx = jnp.clip(jnp.floor(x * G), 0, G - 1).astype(jnp.int32)
    gy = jnp.clip(jnp.floor(y * G), 0, G - 1).astype(jnp.int32)
    g = gy * G + gx
    f = m.cell_edges[g]
    return _Candidates(m.edge_p0[f], m.edge_d[f], m.edge_a[f], m.edge_normal[f],
                       m.bounds[m.edge_obstacle[f]], m.cell_mask[g], m.cell_same[g],
                       m.cell_parallel[g])


def _edge_hits(c: _Candidates, r, x, y, vx, vy):
    """``(K,)`` candidate edges that the ball collides with (heading towards and touching)."""
    p0x, p0y = c.p0[:, 0], c.p0[:, 1]
    dx, dy = c.d[:, 0], c.d[:, 1]
    # heading towards the edge's line
    at_rest = jnp.sqrt(vx * vx + vy * vy) == 0.0
    parallel = vx * dy == vy * dx
    den = vx * dy - dx * vy
    t_ray = ((p0x - x) * dy - dx * (p0y - y)) / jnp.where(parallel, 1.0, den)
    heading = at_rest | (~parallel & (t_ray > 0.0))
    # the circle meets the segment
    qx, qy = p0x - x, p0y - y
    b = 2.0 * dx * qx + 2.0 * dy * qy
    cc = qx * qx + qy * qy - r * r
    disc = b * b - 4.0 * c.a * cc
    touching = _isclose(cc, 0.0)
    tangent = _isclose(disc, 0.0)
    t_tan = (2.0 * cc) / (-b)
    sq = jnp.sqrt(jnp.where(disc > 0.0, disc, 0.0))
    t1 = (2.0 * cc) / (-b + sq)
    t2 = (2.0 * cc) / (-b - sq)
    meets = touching | (tangent & _on_edge(t_tan)) | (
        ~tangent & (disc >= 0.0) & (_on_edge(t1) | _on_edge(t2)))
    box = c.box
    near = ~((x + r < box[:, 0]) | (y + r < box[:, 1]) | (x - r > box[:, 2])
             | (y - r > box[:, 3]))
    return c.mask & heading & meets & near


def _counted(c: _Candidates, hits):
    """``(K,)`` edges counted: in order, skipping one parallel to an earlier counted edge of the
    same obstacle."""
    K = hits.shape[0]
    counted = [hits[0]]
    for k in range(1, K):
        prev = jnp.stack(counted)  # (k,)
        counted.append(hits[k] & ~jnp.any(prev & c.parallel[k, :k]))
    return jnp.stack(counted)


def _inner(m: MapArrays, c: _Candidates, sd: int, i, carry):
    """One inner step (move, collide, maybe goal) of a ball not yet done."""
    x, y, vx, vy, done = carry
    r = m.radius
    nx_ = x + vx * r / sd
    ny_ = y + vy * r / sd
    counted = _counted(c, _edge_hits(c, r, nx_, ny_, vx, vy))
    # per entry: counted edges of its obstacle so far; the obstacle's first counted edge
    earlier = jnp.any(c.same & counted[None, :], axis=1)
    first = counted & ~earlier
    per_obstacle = jnp.sum(c.same & counted[:, None], axis=0) + first  # at first entries
    n_obstacles = jnp.sum(first)
    k = jnp.argmax(first)
    n = c.normal[k]
    dot = vx * n[0] + vy * n[1]
    rx, ry = vx - n[0] * 2.0 * dot, vy - n[1] * 2.0 * dot
    corner = per_obstacle[k] > 1
    single = n_obstacles == 1
    reverse = (n_obstacles > 1) | (single & corner)
    reflect = single & ~corner
    nvx = jnp.where(reverse, -vx, jnp.where(reflect, rx, vx))
    nvy = jnp.where(reverse, -vy, jnp.where(reflect, ry, vy))
    bonus = single & (i == sd - 1)
    nx_ = jnp.where(bonus, nx_ + nvx * r / sd, nx_)
    ny_ = jnp.where(bonus, ny_ + nvy * r / sd, ny_)
    ddx, ddy = nx_ - m.target[0], ny_ - m.target[1]
    goal = jnp.sqrt(ddx * ddx + ddy * ddy) < m.target_radius + r
    keep = done
    return (jnp.where(keep, x, nx_), jnp.where(keep, y, ny_), jnp.where(keep, vx, nvx),
            jnp.where(keep, vy, nvy), done | goal)


def step(m: MapArrays, sd: int, state, done, action, noise=None) -> StepOut:
    """One step of one ball (see the module docstring for the order of operations).

    Args:
        m: the map's arrays (:meth:`PinballMap.arrays`).
        sd: the map's ``step_duration`` (static).
        state: ``(4,)`` ``x, y, xdot, ydot``.
        done: whether the ball already reached the target.
        action: an integer in ``0..4``.
        noise: ``(2,)`` standard normal draws for the thrust noise (``impulse = direction +
            stddev * z``); None for none.

    Returns:
        A :class:`StepOut`.
    """
    x, y, vx, vy = state[0], state[1], state[2], state[3]
    acts = jnp.asarray(ACTIONS, dtype=state.dtype)
    thrust = action != 4
    ix, iy = acts[action, 0], acts[action, 1]
    if noise is not None:
        ix = ix + noise[0] * m.stddev[0]
        iy = iy + noise[1] * m.stddev[1]
    ix = jnp.where(thrust, ix, 0.0)
    iy = jnp.where(thrust, iy, 0.0)
    pvx = jnp.clip(vx + ix / 5.0, -1.0, 1.0)
    pvy = jnp.clip(vy + iy / 5.0, -1.0, 1.0)
    carry = (x, y, pvx, pvy, jnp.asarray(False))
    cands = _candidates(m, x, y)
    x2, y2, vx2, vy2, goal = jax.lax.fori_loop(
        0, sd, lambda i, c: _inner(m, cands, sd, i, c), carry)
    vx2, vy2 = vx2 * m.drag, vy2 * m.drag
    reward = jnp.where(thrust, THRUST_REWARD, NOOP_REWARD) + jnp.where(goal, GOAL_REWARD, 0.0)
    new = jnp.stack([x2, y2, vx2, vy2])
    new = jnp.where(done, state, new)
    reward = jnp.where(done, 0.0, reward)
    escaped = ~((new[0] > 0.0) & (new[0] < 1.0) & (new[1] > 0.0) & (new[1] < 1.0))
    return StepOut(new, reward, done | goal, escaped)


def rollout(m: MapArrays, sd: int, state, done, actions, noise=None):
    """Steps along ``actions`` ``(T,)`` with :func:`jax.lax.scan`.

    Returns:
        ``(StepOut of the last step, StepOut stacked over the T steps)``.
    """
    def body(carry, inp):
        s, d = carry
        a, z = inp
        out = step(m, sd, s, d, a, z)
        return (out.state, out.done), out

    zs = jnp.zeros((actions.shape[0], 2), state.dtype) if noise is None else noise
    (s, d), outs = jax.lax.scan(body, (state, done), (actions, zs))
    return outs


class Pinball:
    """A map's simulator: jitted single-ball and batched (vmapped) steps and rollouts.

    Args:
        pinball_map: a :class:`PinballMap`.

    Every method runs in float64 and returns JAX arrays. Batched methods take ``(B, 4)`` states,
    ``(B,)`` done flags and ``(B,)`` actions (``(B, T)`` for rollouts).
    """

    def __init__(self, pinball_map: PinballMap) -> None:
        self.map = pinball_map
        self.sd = int(pinball_map.step_duration)
        self._arrays = pinball_map.arrays()
        with jax.enable_x64(True):
            self._m = jax.tree.map(jnp.asarray, self._arrays)
        # the map is an argument, not a closed-over constant: XLA would constant-fold its
        # broadcasts against the batch (seconds of compile time per batch size)
        self._step = jax.jit(step, static_argnums=1)
        self._step_batch = jax.jit(jax.vmap(step, in_axes=(None, None, 0, 0, 0, 0)),
                                   static_argnums=1)
        self._rollout = jax.jit(rollout, static_argnums=1)
        self._rollout_batch = jax.jit(jax.vmap(rollout, in_axes=(None, None, 0, 0, 0, 0)),
                                      static_argnums=1)

    @classmethod
    def from_name(cls, name: str) -> Pinball:
        """The simulator of a shipped map or a map file."""
        return cls(load_map(name))

    @property
    def num_actions(self) -> int:
        return self.map.num_actions

    @float64
    def reset(self, start: int = 0):
        """The state at rest at start ``start`` of the map."""
        x, y = self.map.starts[start]
        return jnp.array([x, y, 0.0, 0.0])

    @float64
    def step(self, state, action, done=False, noise=None) -> StepOut:
        """One step of one ball."""
        z = jnp.zeros(2) if noise is None else jnp.asarray(noise, float)
        return self._step(self._m, self.sd, jnp.asarray(state, float), jnp.asarray(done),
                          jnp.asarray(action, jnp.int32), z)

    @float64
    def step_batch(self, states, actions, done=None, noise=None) -> StepOut:
        """One step of ``B`` balls at once."""
        states = jnp.asarray(states, float)
        B = states.shape[0]
        done = jnp.zeros(B, bool) if done is None else jnp.asarray(done)
        z = jnp.zeros((B, 2)) if noise is None else jnp.asarray(noise, float)
        return self._step_batch(self._m, self.sd, states, done, jnp.asarray(actions, jnp.int32), z)

    @float64
    def rollout(self, state, actions, done=False, noise=None) -> StepOut:
        """``T`` steps of one ball along ``actions`` ``(T,)``; outputs stacked over steps."""
        actions = jnp.asarray(actions, jnp.int32)
        z = jnp.zeros((actions.shape[0], 2)) if noise is None else jnp.asarray(noise, float)
        return self._rollout(self._m, self.sd, jnp.asarray(state, float), jnp.asarray(done),
                             actions, z)

    @float64
    def rollout_batch(self, states, actions, done=None, noise=None) -> StepOut:
        """``T`` steps of ``B`` balls, ``actions`` ``(B, T)``; outputs ``(B, T, ...)``."""
        states = jnp.asarray(states, float)
        actions = jnp.asarray(actions, jnp.int32)
        B, T = actions.shape
        done = jnp.zeros(B, bool) if done is None else jnp.asarray(done)
        z = jnp.zeros((B, T, 2)) if noise is None else jnp.asarray(noise, float)
        return self._rollout_batch(self._m, self.sd, states, done, actions, z)
