"""``cst-bayes red-room``: the Red Room experiment (Section 7) from the command line.

Usage::

    cst-bayes red-room [--demos N] [--seed S] [--out DIR] [--replay-trials N] [--jobs 1|2]
                       [--render] [--quiet]

The room is simulated with pybullet (``pip install "cst-bayes[sim]"``), which the domain imports
when the command runs, never at registration (pybullet prints a banner on import); without it
the command exits with status 2 and that one line. Learning and the demonstrations report
progress on stderr; the summary (how many demonstrations match Table 2, the skills and trees)
is one line on stdout.
"""

from __future__ import annotations

import argparse

from cst_bayes.cli.guard import run_robot_experiment
from cst_bayes.cli.options import add_jobs, add_robot_experiment

DESCRIPTION = """Learn the Red Room task (Section 7), record demonstrations of the learned
controller sequence, segment and merge them with CST, and write summary.json, table2.md, the
demonstrations and figures into --out. If learning does not find the optimal controller
sequence, says so in one line and exits with status 2 without writing any output. Needs pip
install "cst-bayes[sim]" (pybullet)."""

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
    p = add_robot_experiment(
        subparsers, "red-room",
        help="learn the Red Room task, record demonstrations, build the skill tree",
        description=DESCRIPTION, examples=EXAMPLES, demos=(5, "number of demonstrations"),
        replay=(20, "replays of each skill and of the whole chain from perturbed starts, per "
                    "policy kind"), seeds="learning and demonstrations", world="room")
    add_jobs(p, "processes: 1 learns, then demonstrates; 2 learns in a second process while "
                "this one demonstrates the optimal sequence and merges, and keeps the result "
                "only if learning finds that sequence (default: 2 where two cores are "
                "available)", most=2)
    p.set_defaults(func=_run)
