"""The CST agents' learning step on Pinball: this checkout against a git revision, one run.

Each episode step of a CST agent (9 options on the fixture tree ``tests/fixtures/pinball_trees``)
evaluates every option's policy features (the order-3 Fourier basis over the state rescaled to
the option's box, :func:`cst_bayes.options.fourier.full_basis`) and the top level's, and
updates the eligibility traces of every option. This script times one capped episode
(top-level epsilon = 1, so no run ends early: every run takes ``--max-steps`` steps) for 10 and
100 vmapped runs, with ``--baseline``'s code (checked out with ``git worktree`` into a
temporary folder) and with this checkout's in float64 and in float32
(:data:`cst_bayes.domains.pinball.learning.PRECISION`; the simulator stays in float64), one
after the other in subprocesses on the same CPUs, and prints microseconds per agent-step and
the ratios. Compilation is excluded.

Usage::

    python benchmarks/bench_options.py [--baseline REV] [--max-steps 2000] [--runs 10 100]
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
import json, sys, time
import jax, numpy as np
from cst_bayes.domains.pinball import learning as L
from cst_bayes.domains.pinball.figure11 import load_trees
from cst_bayes.domains.pinball.maps import load_map
from cst_bayes.domains.pinball.sim import Pinball
from cst_bayes.options import episode, make_agent
from cst_bayes.options.fourier import rate_scale
max_steps, runs_list, trees = int(sys.argv[1]), json.loads(sys.argv[2]), sys.argv[3]
precision = sys.argv[4]
out = {}
with jax.enable_x64(True):
    m = load_map("hard_two_starts")
    if precision == "default":   # a revision from before the precision setting: float64
        task, C = L.pinball_task(m)
    else:
        task, C = L.pinball_task(m, precision=precision)
    opts = L.cst_options(load_trees(trees, Pinball(m))[0], C, task.num_actions)
    if precision != "default":
        opts = L._cast(opts, L._dtype(precision))
    cfg = L.AGENT._replace(epsilon=1.0, max_steps=max_steps)
    run = jax.jit(jax.vmap(lambda a, k: episode(task, cfg, a, k)))
    for runs in runs_list:
        ag = jax.vmap(lambda o: make_agent(o, task.num_actions, rate_scale(C)))(
            L._stack([opts] * runs))
        keys = jax.random.split(jax.random.PRNGKey(0), runs)
        run(ag, keys).ret.block_until_ready()
        t = time.perf_counter()
        res = run(ag, keys)
        res.ret.block_until_ready()
        out[runs] = (time.perf_counter() - t) / (int(np.max(res.steps)) * runs)
print(json.dumps(out))
"""


def _measure(root: Path, args, precision: str = "default") -> dict[str, float]:
    env = dict(os.environ, PYTHONPATH=str(root))
    trees = str(Path(__file__).resolve().parents[1] / "tests" / "fixtures" / "pinball_trees")
    out = subprocess.run([sys.executable, "-c", CHILD, str(args.max_steps),
                          json.dumps(args.runs), trees, precision], cwd=root, env=env, check=True,
                         capture_output=True, text=True).stdout
    return json.loads(out.strip().splitlines()[-1])


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--baseline", default="c58a805")
    ap.add_argument("--max-steps", type=int, default=2000)
    ap.add_argument("--runs", type=int, nargs="+", default=[10, 100])
    args = ap.parse_args(argv)
    here = Path(__file__).resolve().parents[1]
    with tempfile.TemporaryDirectory() as tmp:
        base = Path(tmp) / "baseline"
        subprocess.run(["git", "worktree", "add", "--detach", str(base), args.baseline],
                       cwd=here, check=True, capture_output=True)
        try:
            old = _measure(base, args)
            new64 = _measure(here, args, "float64")
            new = _measure(here, args, "float32")
        finally:
            subprocess.run(["git", "worktree", "remove", "--force", str(base)], cwd=here,
                           check=False, capture_output=True)
    for runs in args.runs:
        o, n64, n = old[str(runs)], new64[str(runs)], new[str(runs)]
        print(f"CST episode step, {runs} runs: {args.baseline} {o * 1e6:.0f} us/agent-step; "
              f"this checkout, float64 {n64 * 1e6:.0f} ({o / n64:.2f}x), float32 (the "
              f"default) {n * 1e6:.0f} ({o / n:.2f}x)")


if __name__ == "__main__":
    main()
