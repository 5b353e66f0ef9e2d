"""``cst-bayes corridor``: the uBot corridor experiment (Section 6, Table 1) from the command line.

Usage::

    cst-bayes corridor [--demos N] [--seed S] [--out DIR] [--replay-trials N] [--render]
                       [--quiet]

Outside the ``domains.corridor`` package on purpose: registering the subcommand must not import
pybullet (it prints a banner), so the domain is imported only when the subcommand runs; without
pybullet that import is one line naming ``pip install "cst-bayes[sim]"`` and exit status 2.
Progress goes to stderr, the one-line summary to stdout.
"""

from __future__ import annotations

import argparse

from cst_bayes.cli.guard import run_robot_experiment
from cst_bayes.cli.options import add_command, add_robot_experiment_options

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
    p = add_command(
        subparsers, "corridor",
        help="teleoperate the uBot corridor task, build the skill tree (Table 1)",
        description="Teleoperate the corridor task (Section 6) with a simulated human "
                    "operator, discard runs with perceptual data loss, segment and merge the "
                    "rest with CST, replay the skills, and write summary.json, table1.md, the "
                    "demonstrations (CSV + config.toml) and figures into --out. Exits non-zero "
                    "without writing results when no run is usable. Needs pip install "
                    "\"cst-bayes[sim]\" (pybullet).",
        examples=EXAMPLES)
    add_robot_experiment_options(
        p, demos=12, demos_help="teleoperated runs (default 12)",
        seed_help="seed of the runs and the detector (default 0)", replay_trials=10,
        replay_help="replays per skill and demonstration count, and whole-chain replays "
                    "(default 10; 0 skips)",
        render_help="also render the world (TinyRenderer)")
    p.set_defaults(func=_run)
