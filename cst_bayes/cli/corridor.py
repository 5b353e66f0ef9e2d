"""``cst-bayes corridor``: the uBot corridor experiment (Section 6, Table 1) from the command line.

Outside the ``domains.corridor`` package on purpose: registering the subcommand must not import
pybullet (it prints a banner), so the domain is imported only when the subcommand runs.
"""

from __future__ import annotations

import argparse

from cst_bayes.cli.guard import add_robot_experiment_options, run_robot_experiment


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
    p = subparsers.add_parser(
        "corridor", help="teleoperate the uBot corridor task, build the skill tree (Table 1)",
        description="Teleoperate the corridor task (Section 6) with a simulated human "
                    "operator, discard runs with perceptual data loss, segment and merge the "
                    "rest with CST, replay the skills, and write summary.json, table1.md, the "
                    "demonstrations (CSV + config.toml) and figures into --out. Exits non-zero "
                    "without writing results when no run is usable.")
    add_robot_experiment_options(
        p, demos=12, demos_help="teleoperated runs (default 12)",
        seed_help="seed of the runs and the detector", replay_trials=10,
        replay_help="replays per skill and demonstration count, and whole-chain replays "
                    "(default 10; 0 skips)",
        render_help="also render the world (TinyRenderer)")
    p.set_defaults(func=_run)
