"""``cst-bayes red-room``: the Red Room experiment from the command line.

Outside the ``domains.red_room`` package on purpose: registering the subcommand must not import
pybullet (it prints a banner), so the domain is imported only when the subcommand runs.
"""

from __future__ import annotations

import argparse
import sys


def _run(args: argparse.Namespace) -> int:
    from cst_bayes.domains.red_room.experiment import run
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
        print(f"{summary['table2_matches']}/{args.demos} demonstrations match Table 2; "
              f"{summary['skills']} skills in {summary['trees']} tree(s); outputs in {args.out}")
    return 0


def register(subparsers) -> None:
    """Add the ``red-room`` subcommand."""
    p = subparsers.add_parser(
        "red-room", help="learn the Red Room task, record demonstrations, build the skill tree",
        description="Learn the Red Room task (Section 7), record demonstrations of the learned "
                    "controller sequence, segment and merge them with CST, and write "
                    "summary.json, table2.md, the demonstrations and figures into --out. If "
                    "learning does not find the optimal controller sequence, says so in one "
                    "line and exits with status 2 before recording any demonstration.")
    p.add_argument("--demos", type=int, default=5, help="number of demonstrations (default 5)")
    p.add_argument("--seed", type=int, default=0, help="seed of learning and demonstrations")
    p.add_argument("--out", default="out", help="output directory (default out/)")
    p.add_argument("--replay-trials", type=int, default=20,
                   help="replays of each skill and of the whole chain from perturbed starts, "
                        "per policy kind (default 20; 0 skips the replay)")
    p.add_argument("--render", action="store_true", help="also render the room (TinyRenderer)")
    p.add_argument("--quiet", action="store_true", help="no progress on stderr")
    p.set_defaults(func=_run)
