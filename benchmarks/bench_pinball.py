"""Pinball steps per second: our JAX simulator (1 ball, 1,024 balls) against pynball-rl 1.0.2.

All three are measured in one run on the same machine, on the paper's instance
(``hard_two_starts``), with random actions (seeded) from the map's start states:

* **pynball-rl**: ``PynBall.step`` in a Python loop (reset at the hole);
* **ours, 1 ball**: ``Pinball.rollout`` (a ``lax.scan`` over ``--steps`` actions, one call),
  and ``Pinball.step`` called from Python once per step (dispatch included);
* **ours, 1,024 balls**: ``Pinball.rollout_batch`` (vmap of the scan), ball-steps per second.

Compilation is excluded (one warm-up call of the same shapes). The printed ratios are the
numbers to quote: timings from a loaded shared machine are only comparable within one run.

Usage::

    python benchmarks/bench_pinball.py [--steps 2000] [--balls 1024] [--oracle-steps 3000]
"""

from __future__ import annotations

import argparse
import time

import jax
import numpy as np

from cst_bayes.domains.pinball.maps import load_map, map_path
from cst_bayes.domains.pinball.sim import Pinball


def _pynball(steps: int, seed: int) -> float:
    from pynball_rl import PynBall

    env = PynBall(map_path("hard_two_starts"))
    env.reset()
    actions = np.random.default_rng(seed).integers(0, 5, steps)
    t = time.perf_counter()
    for a in actions:
        _, _, done, _ = env.step(int(a))
        if done:
            env.reset()
    return steps / (time.perf_counter() - t)


def _ours_scan(sim: Pinball, steps: int, balls: int, seed: int) -> float:
    rng = np.random.default_rng(seed)
    starts = np.array([[*sim.map.starts[k % len(sim.map.starts)], 0.0, 0.0]
                       for k in range(balls)])
    actions = rng.integers(0, 5, (balls, steps))
    if balls == 1:
        run = lambda: sim.rollout(starts[0], actions[0]).state  # noqa: E731
    else:
        run = lambda: sim.rollout_batch(starts, actions).state  # noqa: E731
    jax.block_until_ready(run())  # compile
    t = time.perf_counter()
    jax.block_until_ready(run())
    return balls * steps / (time.perf_counter() - t)


def _ours_python_loop(sim: Pinball, steps: int, seed: int) -> float:
    actions = np.random.default_rng(seed).integers(0, 5, steps)
    s = sim.reset(0)
    sim.step(s, 0)  # compile
    done = False
    t = time.perf_counter()
    for a in actions:
        out = sim.step(s, int(a), done)
        s, done = out.state, out.done
    jax.block_until_ready(s)
    return steps / (time.perf_counter() - t)


def main() -> None:
    from _machine import cpu_model, load_average

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=2000, help="steps per ball (ours)")
    ap.add_argument("--balls", type=int, default=1024, help="balls of the batched run")
    ap.add_argument("--oracle-steps", type=int, default=3000, help="pynball-rl steps")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    sim = Pinball(load_map("hard_two_starts"))
    print(f"machine: {cpu_model()}, JAX {jax.__version__} on {jax.devices()[0].platform}, "
          f"load average {load_average()}")
    ref1 = _pynball(args.oracle_steps, args.seed)
    one = _ours_scan(sim, args.steps, 1, args.seed)
    loop = _ours_python_loop(sim, min(args.steps, 500), args.seed)
    many = _ours_scan(sim, max(args.steps // 10, 50), args.balls, args.seed)
    ref2 = _pynball(args.oracle_steps, args.seed + 1)  # again, after: the load drifts
    ref = (ref1 + ref2) / 2
    print(f"{'simulator':<38}{'steps/s':>14}{'vs pynball-rl':>16}")
    for name, v in [("pynball-rl 1.0.2 (Python loop)", ref),
                    ("ours, 1 ball, Python loop of step()", loop),
                    ("ours, 1 ball, lax.scan rollout", one),
                    (f"ours, {args.balls} balls, vmapped rollout", many)]:
        print(f"{name:<38}{v:>14,.0f}{v / ref:>15.1f}x")
    print(f"(pynball-rl measured before and after ours: {min(ref1, ref2):,.0f} and "
          f"{max(ref1, ref2):,.0f} steps/s; ours in float64)")


if __name__ == "__main__":
    main()
