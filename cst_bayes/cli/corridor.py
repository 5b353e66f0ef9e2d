"""``cst-bayes corridor``: the uBot corridor experiment (Section 6, Table 1) from the command line.

Outside the ``domains.corridor`` package on purpose: registering the subcommand must not import
pybullet (it prints a banner), so the domain is imported only when the subcommand runs.
"""

from __future__ import annotations

import argparse
import sys


def _run(args: argparse.Namespace) -> int:
    from cst_bayes.domains.corridor.experiment import run
    from cst_bayes.errors import ConfigError

    if args.demos < 1:
        raise ConfigError(f"--demos must be >= 1, got {args.demos}")
    if args.seed < 0:
        raise ConfigError(f"--seed must be >= 0, got {args.seed}")
    if args.replay_trials < 0:
        raise ConfigError(f"--replay-trials must be >= 0 (0 skips the replay), "
                          f"got {args.replay_trials}")

    def say(msg: str) -> None:
        print(msg, file=sys.stderr, flush=True)

    summary = run(args.out, n_demos=args.demos, seed=args.seed, render=args.render,
                  progress=None if args.quiet else say, replay_trials=args.replay_trials)
    if not args.quiet:
        print(f"{summary['discarded']} of {args.demos} runs discarded; "
              f"{summary['table1_matches']}/{summary['usable']} usable demonstrations segment "
              f"into a-f; {summary['merged_into_one_chain']} merge into one chain; outputs in "
              f"{args.out}")
    return 0


def register(subparsers) -> None:
    """Add the ``corridor`` subcommand."""
    p = subparsers.add_parser(
        "corridor", help="teleoperate the uBot corridor task, build the skill tree (Table 1)",
        description="Teleoperate the corridor task (Section 6) with a simulated human "
                    "operator, discard runs with perceptual data loss, segment and merge the "
                    "rest with CST, replay the skills, and write summary.json, table1.md, the "
                    "demonstrations (CSV + config.toml) and figures into --out. Exits non-zero "
                    "without writing results when no run is usable.")
    p.add_argument("--demos", type=int, default=12, help="teleoperated runs (default 12)")
    p.add_argument("--seed", type=int, default=0, help="seed of the runs and the detector")
    p.add_argument("--out", default="out", help="output directory (default out/)")
    p.add_argument("--replay-trials", type=int, default=10,
                   help="replays per skill and demonstration count (default 10; 0 skips)")
    p.add_argument("--render", action="store_true", help="also render the world (TinyRenderer)")
    p.add_argument("--quiet", action="store_true", help="no progress on stderr")
    p.set_defaults(func=_run)
