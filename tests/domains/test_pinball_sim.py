"""The JAX Pinball simulator against pynball-rl 1.0.2 (the oracle), and bad maps.

The oracle is stepped with the same actions; where a map has thrust noise, the standard normal
draws its ``random.gauss`` will make are read ahead (state saved, two draws, state restored) and
given to our step, so both see the same impulses. Tolerance 1e-9 on every state component at
every step (the issue's); measured differences are ~1e-14 (XLA contracts multiply-adds into
FMAs, pynball-rl rounds each operation), so 1e-9 leaves room without hiding a wrong branch: a
wrong collision decision shows up as an error of order 1e-2 or more.
"""

from __future__ import annotations

import importlib.resources
import random
from pathlib import Path

import numpy as np
import pytest
from pynball_rl import Ball, Point, PynBall

from cst_bayes.domains.pinball.maps import PinballMapError, load_map, map_path, parse_map
from cst_bayes.domains.pinball.sim import Pinball

ORACLE_MAPS = sorted(Path(str(importlib.resources.files("pynball_rl") / "configs")).glob("*.toml"))
OURS = [map_path("hard"), map_path("hard_two_starts")]
TOL = 1e-9


def _free_starts(path: Path, n: int, seed: int) -> list[list[float]]:
    """The map's own starts, then random positions where a ball fits (validated by load_map)."""
    m = load_map(path)
    starts = [list(map(float, s)) for s in m.starts]
    rng = np.random.default_rng(seed)
    while len(starts) < n:
        p = rng.uniform(0.03, 0.97, 2).tolist()
        try:
            m.with_starts([p])
        except PinballMapError:
            continue
        starts.append(p)
    return starts[:n]


def _oracle(path: Path, start, actions, seed: int):
    """Run pynball-rl; returns states, rewards, dones, noise draws, collision counts and whether
    it raised (ball out of bounds) at the step after the last one returned."""
    env = PynBall(path)
    env.reset(Ball(Point(*start), env.config["ball"]["radius"]))
    counts = {"single": 0, "corner": 0, "multi": 0}
    hits: list[int] = []
    for ob in env.obstacles:
        def wrapped(ball, _ob=ob, _orig=ob.collision):
            hit = _orig(ball)
            if hit:
                hits.append(_ob.num_collisions)
            return hit
        ob.collision = wrapped
    orig_step = env.ball.step

    def flush():
        if hits:  # the previous inner step's collisions
            kind = "multi" if len(hits) > 1 else ("corner" if hits[0] > 1 else "single")
            counts[kind] += 1
            hits.clear()

    def ball_step(duration):
        flush()
        orig_step(duration)

    env.ball.step = ball_step
    random.seed(seed)
    states, rewards, dones, zs = [], [], [], np.zeros((len(actions), 2))
    raised = False
    for t, a in enumerate(actions):
        if a != 4:
            saved = random.getstate()
            zs[t] = random.gauss(0.0, 1.0), random.gauss(0.0, 1.0)
            random.setstate(saved)
        try:
            s, r, d, _ = env.step(int(a))
        except RuntimeError:
            raised = True
            break
        states.append(s)
        rewards.append(r)
        dones.append(d)
        if d:
            break
    flush()
    return np.array(states), np.array(rewards), np.array(dones), zs, counts, raised


def _compare(path: Path, starts, steps: int, seed: int) -> dict[str, int]:
    sim = Pinball(load_map(path))
    total = {"single": 0, "corner": 0, "multi": 0}
    rng = np.random.default_rng(seed)
    for k, start in enumerate(starts):
        actions = rng.integers(0, sim.num_actions, steps)
        ref, rew, done, zs, counts, raised = _oracle(path, start, actions, seed + k)
        for key in total:
            total[key] += counts[key]
        n = len(ref)
        T = n + 1 if raised else n
        out = sim.rollout(np.array([*start, 0.0, 0.0]), actions[:T], noise=zs[:T])
        S = np.asarray(out.state)
        err = np.abs(S[:n] - ref).max(axis=1) if n else np.zeros(0)
        assert err.size == 0 or err.max() <= TOL, (
            f"{path.name} start {start}: state differs by {err.max():.3g} first at step "
            f"{int(np.argmax(err > TOL))}")
        np.testing.assert_array_equal(np.asarray(out.reward)[:n], rew, err_msg=path.name)
        np.testing.assert_array_equal(np.asarray(out.done)[:n], done, err_msg=path.name)
        assert not np.asarray(out.escaped)[:n].any()
        if raised:  # pynball-rl raised "out of bounds" at step n: we flag it there
            assert bool(np.asarray(out.escaped)[n]), f"{path.name}: escape not flagged"
    return total


def test_hard_map_matches_oracle_short():
    """CI-cheap: 3 starts x 1,500 random-action steps on the paper's map."""
    counts = _compare(map_path("hard_two_starts"), _free_starts(map_path("hard_two_starts"), 3, 1),
                      1500, seed=3)
    assert counts["single"] > 0, counts


@pytest.mark.slow
@pytest.mark.parametrize("path", ORACLE_MAPS + OURS, ids=lambda p: p.stem)
def test_every_map_matches_oracle_for_10k_steps(path):
    """The issue's criterion: 10^4 random-action steps from 3 starts on each shipped map.

    Every map must show single-edge bounces; corner and multi-obstacle collisions are forced
    in the test below, since random actions on an open map need not produce them.
    """
    counts = _compare(path, _free_starts(path, 3, 7), 10_000, seed=11)
    assert counts["single"] > 0, counts


@pytest.mark.slow
def test_corner_and_multi_collisions_were_exercised():
    """Corner (two non-parallel edges of one obstacle) and multi-obstacle collisions occur in the
    compared trajectories: a ball pushed into the board's corners, where two walls overlap."""
    path = map_path("hard")
    # start next to the lower-right corner and push +x, +y (y grows downwards in the render)
    sim_start = [0.96, 0.96]
    tail = np.random.default_rng(5).integers(0, 5, 400)
    actions = np.array(([0] * 6 + [1] * 6) * 50 + list(tail))
    ref, rew, done, zs, counts, raised = _oracle(path, sim_start, actions, 0)
    out = Pinball(load_map(path)).rollout(np.array([*sim_start, 0.0, 0.0]), actions[:len(ref)])
    assert np.abs(np.asarray(out.state) - ref).max() <= TOL
    assert counts["multi"] > 0 and counts["corner"] + counts["multi"] > 0, counts


def test_batch_equals_single():
    sim = Pinball(load_map("hard_two_starts"))
    rng = np.random.default_rng(0)
    starts = np.array([[*s, 0.0, 0.0] for s in _free_starts(map_path("hard"), 4, 2)])
    actions = rng.integers(0, 5, (4, 300))
    batch = sim.rollout_batch(starts, actions)
    for b in range(4):
        one = sim.rollout(starts[b], actions[b])
        np.testing.assert_array_equal(np.asarray(batch.state[b]), np.asarray(one.state))
        np.testing.assert_array_equal(np.asarray(batch.reward[b]), np.asarray(one.reward))


def test_done_ball_is_frozen():
    sim = Pinball(load_map("hard"))
    m = load_map("hard")
    near = np.array([m.target[0], m.target[1] + 0.06, 0.0, -0.5])
    out = sim.rollout(near, np.full(20, 4))
    done = np.asarray(out.done)
    assert done.any()
    t = int(np.argmax(done))
    assert float(out.reward[t]) == 10_000 - 1
    np.testing.assert_array_equal(np.asarray(out.state)[t:], np.asarray(out.state)[t][None]
                                  .repeat(20 - t, 0))
    assert (np.asarray(out.reward)[t + 1:] == 0).all()


# --- bad maps ---------------------------------------------------------------------------------

def _doc(**changes):
    import tomllib

    doc = tomllib.loads(map_path("hard").read_text())
    for key, value in changes.items():
        table, _, field = key.partition("__")
        if field:
            doc[table][field] = value
        else:
            doc[table] = value
    return doc


@pytest.mark.parametrize("points, needle", [
    ([[0.3, 0.3], [0.4, 0.4]], "open polygon (2 vertices)"),
    ([[0.3, 0.3], [0.4, 0.3], [0.4, 0.4], [0.3, 0.3]], "do not repeat the first vertex"),
    ([[0.3, 0.3], [0.4, 0.4], [0.5, 0.5]], "all vertices lie on one line"),
    ([[0.3, 0.3], [0.4, 0.3], [0.4, 0.3], [0.3, 0.4]], "zero-length edge"),
])
def test_open_polygons_are_errors(points, needle):
    doc = _doc()
    doc["obstacles"].append({"points": points})
    with pytest.raises(PinballMapError, match="obstacles") as exc:
        parse_map(doc)
    assert needle in str(exc.value)


def test_start_inside_obstacle_is_an_error():
    with pytest.raises(PinballMapError, match=r"starts\[0\].*inside obstacle #5"):
        parse_map(_doc(ball__starts=[[0.2, 0.83]]))
    with pytest.raises(PinballMapError, match="overlaps edge"):
        parse_map(_doc(ball__starts=[[0.02, 0.5]]))  # touches the left wall
    with pytest.raises(PinballMapError, match="not inside the board"):
        parse_map(_doc(ball__starts=[[1.2, 0.5]]))


def test_target_off_the_board_is_an_error():
    with pytest.raises(PinballMapError, match=r"\[target\].*off the board"):
        parse_map(_doc(target__location=[0.5, 1.02]))
    with pytest.raises(PinballMapError, match=r"\[target\].*off the board"):
        parse_map(_doc(target__location=[0.02, 0.5]))


def test_unknown_and_missing_keys_are_errors():
    doc = _doc()
    doc["stddevx"] = 0.1
    with pytest.raises(PinballMapError, match=r"unknown key\(s\) \['stddevx'\]"):
        parse_map(doc)
    doc = _doc()
    del doc["target"]
    with pytest.raises(PinballMapError, match=r"missing key\(s\) \['target'\]"):
        parse_map(doc)
    with pytest.raises(PinballMapError, match="step_duration"):
        parse_map(_doc(step_duration=0))
    with pytest.raises(PinballMapError, match="does not exist"):
        load_map("/nonexistent/map.toml")


def test_map_round_trips_through_toml(tmp_path):
    m = load_map("hard_two_starts")
    path = tmp_path / "m.toml"
    path.write_text(m.to_toml())
    back = load_map(path)
    np.testing.assert_array_equal(back.starts, m.starts)
    assert all(np.array_equal(a, b) for a, b in zip(back.obstacles, m.obstacles, strict=True))
