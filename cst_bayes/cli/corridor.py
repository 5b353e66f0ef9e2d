"""``cst-bayes corridor``: the uBot corridor experiment (Section 6, Table 1) from the command line.

Usage::

    cst-bayes corridor [--demos N] [--seed S] [--out DIR] [--replay-trials N] [--render]
                       [--quiet]

Needs pybullet, the ``sim`` extra; the corridor world is imported only once the command runs
(so listing the commands prints no pybullet banner), and a missing pybullet is reported as
``cst-bayes: error: ... pip install "cst-bayes[sim]"`` with exit status 2. Each run reports on
stderr as it goes; stdout gets one line: the discarded runs, the demonstrations that segment
into Table 1's skills a-f, and how many merge into one chain.
"""

from __future__ import annotations

import argparse

from cst_bayes.cli.guard import run_robot_experiment
from cst_bayes.cli.options import add_robot_experiment

DESCRIPTION = """Teleoperate the corridor task (Section 6) with a simulated human operator,
discard runs with perceptual data loss, segment and merge the rest with CST, replay the skills,
and write summary.json, table1.md, the demonstrations (CSV + config.toml) and figures into
--out. Exits non-zero without writing results when no run is usable. Needs pip install
"cst-bayes[sim]" (pybullet)."""

EXAMPLES = [
    ("teleoperate twelve runs, build the skill tree, replay the skills",
     "cst-bayes corridor --out out/corridor"),
    ("four runs, no replay", "cst-bayes corridor --demos 4 --replay-trials 0 --out "
                             "out/corridor-quick"),
]


def _run(args: argparse.Namespace) -> int:
    from cst_bayes.domains.corridor.experiment import run

    summary = run_robot_experiment(run, args)
    if not args.quiet:
        print(f"{summary['discarded']} of {args.demos} runs discarded; "
              f"{summary['table1_matches']}/{summary['usable']} usable demonstrations segment "
              f"into a-f; {summary['merged_into_one_chain']} merge into one chain; outputs in "
              f"{args.out}")
    return 0


def register(subparsers) -> None:
    """Add the ``corridor`` subcommand."""
    add_robot_experiment(
        subparsers, "corridor",
        help="teleoperate the uBot corridor task, build the skill tree (Table 1)",
        description=DESCRIPTION, examples=EXAMPLES, demos=(12, "teleoperated runs"),
        replay=(10, "replays per skill and demonstration count, and whole-chain replays"),
        seeds="the runs and the detector", world="world").set_defaults(func=_run)
