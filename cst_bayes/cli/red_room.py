"""``cst-bayes red-room``: the Red Room experiment (Section 7) from the command line.

Usage::

    cst-bayes red-room [--demos N] [--seed S] [--out DIR] [--replay-trials N] [--jobs 1|2]
                       [--render] [--quiet]

Outside the ``domains.red_room`` package on purpose: registering the subcommand must not import
pybullet (it prints a banner), so the domain is imported only when the subcommand runs; without
pybullet that import is one line naming ``pip install "cst-bayes[sim]"`` and exit status 2.
Progress goes to stderr, the one-line summary to stdout.
"""

from __future__ import annotations

import argparse

from cst_bayes.cli.guard import run_robot_experiment
from cst_bayes.cli.options import add_command, add_jobs, add_robot_experiment_options

EXAMPLES = [
    ("learn the task, record five demonstrations, build the skill tree (a few minutes)",
     "cst-bayes red-room --out out/red-room"),
    ("two demonstrations, no replay, one process",
     "cst-bayes red-room --demos 2 --replay-trials 0 --jobs 1 --out out/red-room-quick"),
]


def _run(args: argparse.Namespace) -> int:
    from cst_bayes.domains.red_room.experiment import run

    summary = run_robot_experiment(run, args,
                                   parallel=None if args.jobs is None else args.jobs == 2)
    if not args.quiet:
        print(f"{summary['table2_matches']}/{args.demos} demonstrations match Table 2; "
              f"{summary['skills']} skills in {summary['trees']} tree(s); outputs in {args.out}")
    return 0


def register(subparsers) -> None:
    """Add the ``red-room`` subcommand."""
    p = add_command(
        subparsers, "red-room",
        help="learn the Red Room task, record demonstrations, build the skill tree",
        description="Learn the Red Room task (Section 7), record demonstrations of the learned "
                    "controller sequence, segment and merge them with CST, and write "
                    "summary.json, table2.md, the demonstrations and figures into --out. If "
                    "learning does not find the optimal controller sequence, says so in one "
                    "line and exits with status 2 without writing any output. Needs pip "
                    "install \"cst-bayes[sim]\" (pybullet).",
        examples=EXAMPLES)
    add_robot_experiment_options(
        p, demos=5, demos_help="number of demonstrations (default 5)",
        seed_help="seed of learning and demonstrations (default 0)", replay_trials=20,
        replay_help="replays of each skill and of the whole chain from perturbed starts, "
        "per policy kind (default 20; 0 skips the replay)",
        render_help="also render the room (TinyRenderer)")
    add_jobs(p, "processes: 1 learns, then demonstrates; 2 learns in a second process while "
                "this one demonstrates the optimal sequence and merges, and keeps the result "
                "only if learning finds that sequence (default: 2 where two cores are "
                "available)", most=2)
    p.set_defaults(func=_run)
