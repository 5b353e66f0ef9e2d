"""``cst-bayes pinball trees|record``: the Pinball experiment (Section 5) and human play.

Registering imports nothing heavy: JAX, matplotlib and the domain load when a subcommand runs.
"""

from __future__ import annotations

import argparse
import sys


def _trees(args: argparse.Namespace) -> int:
    from cst_bayes.domains.pinball.experiment import run
    from cst_bayes.errors import ConfigError

    if args.pairs < 1:
        raise ConfigError(f"--pairs must be >= 1, got {args.pairs}")
    if args.seed < 0:
        raise ConfigError(f"--seed must be >= 0, got {args.seed}")

    def say(msg: str) -> None:
        print(msg, file=sys.stderr, flush=True)

    summary = run(args.out, pairs=args.pairs, seed=args.seed,
                  progress=None if args.quiet else say)
    if not args.quiet:
        print(f"{args.pairs} pair(s): {summary['merged_with_bias']} merged with the alignment "
              f"bias, {summary['merged_without_bias']} without (paper: 5 and 3 of 5); "
              f"outputs in {args.out}")
    return 0


def _record(args: argparse.Namespace) -> int:
    from cst_bayes.domains.pinball.record import record

    if args.rate <= 0:
        from cst_bayes.errors import ConfigError

        raise ConfigError(f"--rate must be > 0 steps per second, got {args.rate}")
    frame = record(args.map, args.out, start=args.start, rate=args.rate)
    print(f"{len(frame)} steps, return {frame['reward'].sum():.0f}; written to {args.out}")
    return 0


def register(subparsers) -> None:
    """Add the ``pinball`` subcommand group (``trees``, ``record``)."""
    p = subparsers.add_parser(
        "pinball", help="the Pinball experiment (Section 5): expert pairs, skill trees",
        description="Pinball (Section 5 of the paper): build skill trees from expert "
                    "demonstration pairs, or record a human demonstration.")
    sub = p.add_subparsers(dest="pinball_command", metavar="SUBCOMMAND", required=True,
                           parser_class=type(p))
    t = sub.add_parser(
        "trees", help="expert pairs -> segmentation -> skill trees, with and without the bias",
        description="Play --pairs pairs of expert demonstrations (one from each start state of "
                    "the paper's instance), segment and merge each pair with CST with and "
                    "without the alignment bias, and write the demonstrations (CSV), "
                    "config.toml, map.toml, summary.json, tree JSON and Figures 8-10 into "
                    "--out. If the expert cannot reach the hole, says so and exits with status "
                    "2, writing nothing.")
    t.add_argument("--pairs", type=int, default=5, help="demonstration pairs (default 5)")
    t.add_argument("--seed", type=int, default=0, help="seed of the expert and the detector")
    t.add_argument("--out", default="out", help="output directory (default out/)")
    t.add_argument("--quiet", action="store_true", help="no progress on stderr")
    t.set_defaults(func=_trees)
    r = sub.add_parser(
        "record", help="play with the arrow keys and record a demonstration as CSV",
        description="Open a window with the map; the arrow keys push the ball (a fixed number "
                    "of steps per second); when it reaches the hole the play is written to "
                    "--out with the expert demonstrations' columns. Giving up (q) writes "
                    "nothing and exits with status 2.")
    r.add_argument("--map", default="hard_two_starts",
                   help="a shipped map name or a pynball-rl TOML map (default hard_two_starts)")
    r.add_argument("--out", required=True, help="the CSV to write")
    r.add_argument("--start", type=int, default=0, help="index of the start state (default 0)")
    r.add_argument("--rate", type=float, default=20.0, help="steps per second (default 20)")
    r.set_defaults(func=_record)
