"""``cst-bayes red-room``: the Red Room experiment from the command line.

Outside the ``domains.red_room`` package on purpose: registering the subcommand must not import
pybullet (it prints a banner), so the domain is imported only when the subcommand runs.
"""

from __future__ import annotations

import argparse

from cst_bayes.cli.guard import add_robot_experiment_options, run_robot_experiment


def _run(args: argparse.Namespace) -> int:
    from cst_bayes.domains.red_room.experiment import run
    from cst_bayes.errors import ConfigError

    if args.jobs is not None and args.jobs not in (1, 2):
        raise ConfigError(f"--jobs must be 1 or 2, got {args.jobs}")
    summary = run_robot_experiment(run, args,
                                   parallel=None if args.jobs is None else args.jobs == 2)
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
                    "line and exits with status 2 without writing any output.")
    add_robot_experiment_options(
        p, demos=5, demos_help="number of demonstrations (default 5)",
        seed_help="seed of learning and demonstrations", replay_trials=20,
        replay_help="replays of each skill and of the whole chain from perturbed starts, "
        "per policy kind (default 20; 0 skips the replay)",
        render_help="also render the room (TinyRenderer)")
    p.add_argument("--jobs", type=int, default=None,
                   help="processes: 1 learns, then demonstrates; 2 learns in a second process "
                        "while this one demonstrates the optimal sequence and merges, and keeps "
                        "the result only if learning finds that sequence (default: 2 where two "
                        "cores are available)")
    p.set_defaults(func=_run)
