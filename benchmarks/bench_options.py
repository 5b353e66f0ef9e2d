"""The CST agents' learning step on Pinball: this checkout against a git revision, side by side.

Each episode step of a CST agent (9 options on the fixture tree ``tests/fixtures/pinball_trees``)
runs the simulator (float64), evaluates every option's policy features (the order-3 Fourier
basis over the state rescaled to the option's box, :func:`cst_bayes.options.fourier.full_basis`)
and the top level's, and updates the values and eligibility traces of the options and the top
level. This script times capped episodes (top-level epsilon = 1, so no run ends early: every
run takes ``--max-steps`` steps) of ``--runs`` runs, float32 learners, compilation excluded:

* ``--baseline``'s code (checked out with ``git worktree`` into a temporary folder), all runs
  vmapped in one batch, as that code's ``learn`` ran them;
* this checkout, the runs in groups of :data:`cst_bayes.domains.pinball.learning.GROUP`, as
  ``learn`` runs them now.

Each is measured in one process (one core) and in two processes at once, each with half of the
runs (both cores, as ``cst-bayes pinball learn --jobs 2`` runs them; the two processes start
timing together), and the script prints the wall time per agent-step and the ratios.

Then it times learning itself, ``learning.learn`` for CST agents (``--learn-runs`` runs x
``--learn-episodes`` episodes, the default cap of 2,000 steps, one process), where episodes end
at different steps: the baseline waits in every episode for the batch's slowest run, this
checkout runs each run's episodes back to back. It prints the agent-steps taken per second of
wall time (compilation excluded: the same call is made twice and the second is timed).

Usage::

    python benchmarks/bench_options.py [--baseline REV] [--max-steps 1000] [--runs 100]
                                       [--learn-runs 20] [--learn-episodes 10]
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

CHILD = r"""
import json, os, sys, time
from pathlib import Path
import jax, numpy as np
from cst_bayes.domains.pinball import learning as L
from cst_bayes.domains.pinball.figure11 import load_trees
from cst_bayes.domains.pinball.maps import load_map
from cst_bayes.domains.pinball.sim import Pinball
from cst_bayes.options import episode, make_agent
from cst_bayes.options.fourier import rate_scale
max_steps, runs, trees, group = int(sys.argv[1]), int(sys.argv[2]), sys.argv[3], int(sys.argv[4])
barrier, n_procs = Path(sys.argv[5]), int(sys.argv[6])
with jax.enable_x64(True):
    m = load_map("hard_two_starts")
    task, C = L.pinball_task(m, precision="float32")
    opts = L._cast(L.cst_options(load_trees(trees, Pinball(m))[0], C, task.num_actions),
                   L._dtype("float32"))
    cfg = L.AGENT._replace(epsilon=1.0, max_steps=max_steps)
    run = jax.jit(jax.vmap(lambda a, k: episode(task, cfg, a, k)))
    size = min(group, runs)
    ag = jax.vmap(lambda o: make_agent(o, task.num_actions, rate_scale(C)))(
        L._stack([opts] * size))
    keys = jax.random.split(jax.random.PRNGKey(0), runs)
    n_groups = -(-runs // size)
    run(ag, keys[:size]).ret.block_until_ready()
    barrier.mkdir(exist_ok=True)
    (barrier / str(os.getpid())).touch()
    while len(list(barrier.iterdir())) < n_procs:
        time.sleep(0.01)
    t = time.perf_counter()
    steps = 0
    for g in range(n_groups):
        res = run(ag, keys[g * size:(g + 1) * size])
        res.ret.block_until_ready()
        steps += int(np.sum(res.steps))
    print(json.dumps({"seconds": time.perf_counter() - t, "agent_steps": steps}))
"""


LEARN = r"""
import json, sys, time
import numpy as np
from cst_bayes.domains.pinball.figure11 import load_trees
from cst_bayes.domains.pinball.learning import learn
from cst_bayes.domains.pinball.maps import load_map
from cst_bayes.domains.pinball.sim import Pinball
runs, episodes, trees = int(sys.argv[1]), int(sys.argv[2]), sys.argv[3]
m = load_map("hard_two_starts")
tr = load_trees(trees, Pinball(m))
learn(("cst",), runs, 1, tr, m, seed=0)
t = time.perf_counter()
res = learn(("cst",), runs, episodes, tr, m, seed=0)
print(json.dumps({"seconds": time.perf_counter() - t,
                  "agent_steps": int(np.sum(res["steps"]["cst"]))}))
"""


def _learn_rate(root: Path, args) -> tuple[float, int]:
    """Agent-steps per second of ``learn`` for CST agents, and the agent-steps taken."""
    env = dict(os.environ, PYTHONPATH=str(root))
    trees = str(Path(__file__).resolve().parents[1] / "tests" / "fixtures" / "pinball_trees")
    out = subprocess.run([sys.executable, "-c", LEARN, str(args.learn_runs),
                          str(args.learn_episodes), trees], cwd=root, env=env, check=True,
                         capture_output=True, text=True).stdout
    o = json.loads(out.strip().splitlines()[-1])
    return o["agent_steps"] / o["seconds"], o["agent_steps"]


def _measure(root: Path, args, group: int, procs: int) -> float:
    """Wall seconds per agent-step of ``args.runs`` runs split over ``procs`` processes."""
    env = dict(os.environ, PYTHONPATH=str(root))
    trees = str(Path(__file__).resolve().parents[1] / "tests" / "fixtures" / "pinball_trees")
    with tempfile.TemporaryDirectory() as tmp:
        barrier = Path(tmp) / "barrier"
        per = -(-args.runs // procs)
        children = [subprocess.Popen(
            [sys.executable, "-c", CHILD, str(args.max_steps), str(per), trees, str(group),
             str(barrier), str(procs)], cwd=root, env=env, stdout=subprocess.PIPE, text=True)
            for _ in range(procs)]
        outs = [json.loads(c.communicate()[0].strip().splitlines()[-1]) for c in children]
        if any(c.returncode for c in children):
            raise SystemExit("a benchmark process failed")
    return max(o["seconds"] for o in outs) / sum(o["agent_steps"] for o in outs)


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--baseline", default="6c8d194")
    ap.add_argument("--max-steps", type=int, default=1000)
    ap.add_argument("--runs", type=int, default=100)
    ap.add_argument("--learn-runs", type=int, default=20)
    ap.add_argument("--learn-episodes", type=int, default=10)
    args = ap.parse_args(argv)
    here = Path(__file__).resolve().parents[1]
    sys.path.insert(0, str(here))
    from cst_bayes.domains.pinball.learning import GROUP

    with tempfile.TemporaryDirectory() as tmp:
        base = Path(tmp) / "baseline"
        subprocess.run(["git", "worktree", "add", "--detach", str(base), args.baseline],
                       cwd=here, check=True, capture_output=True)
        try:
            rows = []
            for procs in (1, 2):
                old = _measure(base, args, args.runs, procs)
                new = _measure(here, args, GROUP, procs)
                rows.append((procs, old, new))
            learn_old = _learn_rate(base, args)
            learn_new = _learn_rate(here, args)
        finally:
            subprocess.run(["git", "worktree", "remove", "--force", str(base)], cwd=here,
                           check=False, capture_output=True)
    for procs, old, new in rows:
        cores = "1 core" if procs == 1 else "2 cores (2 processes)"
        print(f"CST learning step, {args.runs} runs, {cores}: {args.baseline} "
              f"{old * 1e6:.1f} us/agent-step; this checkout (groups of {GROUP}) "
              f"{new * 1e6:.1f} ({old / new:.2f}x)")
    (r_old, n_old), (r_new, n_new) = learn_old, learn_new
    print(f"CST learning, {args.learn_runs} runs x {args.learn_episodes} episodes, 1 core: "
          f"{args.baseline} {r_old:,.0f} agent-steps/s ({n_old:,} steps); this checkout "
          f"{r_new:,.0f} ({n_new:,} steps; {r_new / r_old:.2f}x)")


if __name__ == "__main__":
    main()
