"""``cst-bayes pinball trees|record|learn|combine``: the Pinball experiment (Section 5), human
play.

Usage::

    cst-bayes pinball trees [--pairs P] [--seed S] [--out DIR] [--quiet]
    cst-bayes pinball record --out PLAY.csv [--map MAP] [--start I] [--rate R] [--quiet]
    cst-bayes pinball learn [--runs R] [--episodes E] [--agents A,B] [--jobs 1|2] [--paper]
                            [--only-runs A-B] [--trees DIR] [--seed S] [--out DIR] [--quiet] ...
    cst-bayes pinball combine PART... --out DIR [--partial] [--quiet]

Progress goes to stderr, the final summary to stdout. Registering imports nothing heavy: JAX,
matplotlib and the domain load when a subcommand runs.
"""

from __future__ import annotations

import argparse
import sys

from cst_bayes.cli.guard import stderr_say
from cst_bayes.cli.options import (
    add_command,
    add_jobs,
    add_out_dir,
    add_quiet,
    add_seed,
    int_in,
)

TREES_EXAMPLES = [
    ("the paper's five expert pairs, their skill trees and Figures 8-10",
     "cst-bayes pinball trees --out out/pinball"),
    ("one pair only, quickly", "cst-bayes pinball trees --pairs 1 --out out/pinball-1"),
]
RECORD_EXAMPLES = [
    ("play the paper's map from its first start state and save the play",
     "cst-bayes pinball record --out play.csv"),
    ("from the second start state, slower",
     "cst-bayes pinball record --start 1 --rate 10 --out play1.csv"),
]
LEARN_EXAMPLES = [
    ("the small setting (10 runs x 60 episodes), on the trees of `pinball trees`",
     "cst-bayes pinball learn --trees out/pinball --out out/pinball-learn"),
    ("the paper's experiment in two parts, joined by `pinball combine`",
     "cst-bayes pinball learn --paper --trees out/pinball --only-runs 0-49 --out out/part0"),
    ("", "cst-bayes pinball learn --paper --trees out/pinball --only-runs 50-99 --out out/part1"),
]
COMBINE_EXAMPLES = [
    ("join the two parts of `pinball learn --only-runs` into one experiment",
     "cst-bayes pinball combine out/part0 out/part1 --out out/pinball-paper"),
]


def _trees(args: argparse.Namespace) -> int:
    from cst_bayes.domains.pinball.experiment import run

    summary = run(args.out, pairs=args.pairs, seed=args.seed, progress=stderr_say(args.quiet))
    if not args.quiet:
        print(f"{args.pairs} pair(s): {summary['merged_with_bias']} merged with the alignment "
              f"bias, {summary['merged_without_bias']} without (paper: 5 and 3 of 5); "
              f"outputs in {args.out}")
    return 0


def _record(args: argparse.Namespace) -> int:
    from cst_bayes.errors import ConfigError
    from cst_bayes.output import check_output_path

    if args.rate <= 0:
        raise ConfigError(f"--rate must be > 0 steps per second, got {args.rate}")
    out = check_output_path(args.out, (".csv",))  # before the play, not after it
    from cst_bayes.domains.pinball.record import record

    frame = record(args.map, out, start=args.start, rate=args.rate)
    if not args.quiet:
        print(f"{len(frame)} steps, return {frame['reward'].sum():.0f}; written to {out}")
    return 0


def _run_range(text: str | None) -> tuple[int, int] | None:
    """``"A-B"`` -> ``(A, B)``; None stays None."""
    if text is None:
        return None
    from cst_bayes.errors import ConfigError

    a, sep, b = text.partition("-")
    if not sep or not a.strip().isdigit() or not b.strip().isdigit():
        raise ConfigError(f"--only-runs must be A-B (two run numbers, e.g. 20-39), got {text!r}")
    return int(a), int(b)


def _learn(args: argparse.Namespace) -> int:
    from cst_bayes.domains.pinball.figure11 import run

    agents = [a.strip() for a in args.agents.split(",") if a.strip()]
    if args.paper:
        # Section 5.3: 100 runs (20 per each of the 5 trees), 150 episodes, skills of 250
        # skill-chaining episodes for the pre-learned agents
        args.runs, args.episodes, args.pretrain = 100, 150, 250
        if args.max_steps is None:
            from cst_bayes.domains.pinball.learning import PAPER_MAX_STEPS

            args.max_steps = PAPER_MAX_STEPS
        if args.trees is None:
            args.pairs = 5
    bars: dict[str, object] = {}

    def progress(agent: str, e: int, n: int) -> None:
        if args.quiet:
            return
        from tqdm import tqdm

        bar = bars.get(agent)
        if bar is None:
            bar = bars[agent] = tqdm(total=n, desc=agent, unit="episode", file=sys.stderr)
        bar.update(1)  # type: ignore[attr-defined]
        if e == n:
            bar.close()  # type: ignore[attr-defined]

    summary = run(args.out, runs=args.runs, episodes=args.episodes, agents=agents,
                  seed=args.seed, trees=args.trees, pairs=args.pairs, max_steps=args.max_steps,
                  pretrain=args.pretrain, progress=progress, say=stderr_say(args.quiet) or _mute,
                  jobs=args.jobs,
                  precision=args.precision, only_runs=_run_range(args.only_runs))
    if not args.quiet:
        for a in agents:
            vals = ", ".join(f"ep {e}: {v:.0f}" for e, v in summary["at"][a].items())
            print(f"{a}: {vals}")
        print(f"outputs in {args.out} ({summary['seconds']['total']:.0f} s)")
        if summary["runs"] != summary["of_runs"]:
            print(f"a part: runs {summary['run_ids']} of {summary['of_runs']}; join the parts "
                  f"with `cst-bayes pinball combine PART... --out DIR`")
    return 0


def _mute(msg: str) -> None:
    """A progress callback that prints nothing (``--quiet``)."""


def _combine(args: argparse.Namespace) -> int:
    from cst_bayes.domains.pinball.combine import combine

    summary = combine(args.parts, args.out, partial=args.partial)
    if not summary["same_code"]:
        print("note: the parts come from different commits or JAX versions (summary.json "
              "'parts' -> 'code'); they are one experiment only if no change between them "
              "altered a run's arithmetic", file=sys.stderr)
    if not args.quiet:
        for a in summary["agents"]:
            vals = ", ".join(f"ep {e}: {v:.0f}" for e, v in summary["at"][a].items())
            print(f"{a}: {vals}")
        of = summary["of_runs"]
        held = "all" if summary["complete"] else f"runs {summary['run_ids']} of"
        print(f"{held} {of if of is not None else '?'} runs from {len(args.parts)} part(s), "
              f"{summary['seconds']['total']:.0f} s in all; outputs in {args.out}")
    return 0


def register(subparsers) -> None:
    """Add the ``pinball`` subcommand group (``trees``, ``record``, ``learn``, ``combine``)."""
    p = add_command(
        subparsers, "pinball", help="the Pinball experiment (Section 5): expert pairs, skill trees",
        description="""Pinball (Section 5 of the paper): build skill trees from expert
        demonstration pairs, record a human demonstration, learn with the skills as options (Figure
        11) and join the parts of that experiment.""",
        examples=[(what, cmd) for what, cmd in (TREES_EXAMPLES[:1] + RECORD_EXAMPLES[:1]
                                                + LEARN_EXAMPLES[:1] + COMBINE_EXAMPLES)])
    sub = p.add_subparsers(dest="pinball_command", metavar="SUBCOMMAND", required=True,
                           parser_class=type(p))
    _register_trees(sub)
    _register_record(sub)
    _register_learn(sub)
    _register_combine(sub)


def _register_trees(sub) -> None:
    t = add_command(
        sub, "trees", help="expert pairs -> segmentation -> skill trees, with and without the "
                           "bias",
        description="""Play --pairs pairs of expert demonstrations (one from each start state of
        the paper's instance), segment and merge each pair with CST with and without the alignment
        bias, and write the demonstrations (CSV), config.toml, map.toml, summary.json, tree JSON
        and Figures 8-10 into --out. If the expert cannot reach the hole, says so and exits with
        status 2, writing nothing.""",
        examples=TREES_EXAMPLES)
    t.add_argument("--pairs", type=int_in(1), default=5, metavar="P",
                   help="demonstration pairs (default 5)")
    add_seed(t, "seed of the expert and the detector (default 0)", default=0)
    add_out_dir(t, "the demonstrations, config.toml, trees, summary.json and figures",
                default="out")
    add_quiet(t, "no progress on stderr and no summary")
    t.set_defaults(func=_trees)


def _register_record(sub) -> None:
    r = add_command(
        sub, "record", help="play with the arrow keys and record a demonstration as CSV",
        description="""Open a window with the map; the arrow keys push the ball (a fixed number of
        steps per second); when it reaches the hole the play is written to --out with the expert
        demonstrations' columns. Giving up (q) writes nothing and exits with status 2. Needs a
        display.""",
        examples=RECORD_EXAMPLES)
    r.add_argument("--map", default="hard_two_starts",
                   help="a shipped map name or a pynball-rl TOML map (default hard_two_starts)")
    r.add_argument("--out", required=True, metavar="PLAY.csv",
                   help="the CSV file to write (its directory must exist)")
    r.add_argument("--start", type=int_in(0), default=0, metavar="I",
                   help="index of the start state (default 0)")
    r.add_argument("--rate", type=float, default=20.0, help="steps per second (default 20)")
    add_quiet(r, "print nothing once the play is written")
    r.set_defaults(func=_record)


def _register_learn(sub) -> None:
    ln = add_command(
        sub, "learn", help="learning curves of agents given skill-tree options (cf. Figure 11)",
        description="""Turn each pair's skill tree into options (initiation sets from the
        demonstrations, policies initialised by 10 episodes of experience replay) and learn the
        task with them (SMDP Q(lambda) over options and primitive actions), against skill chaining
        from scratch and agents given the skills skill chaining learned in --pretrain episodes;
        write summary.json, curves.csv and figure11.png into --out. The trees come from --trees (a
        `cst-bayes pinball trees` folder) or are built first (--pairs pairs, into OUT/trees). The
        defaults are the small CI setting; --paper is Section 5.3's 100 runs x 150 episodes, 5
        trees, 250 pre-training episodes.""",
        examples=LEARN_EXAMPLES)
    ln.add_argument("--runs", type=int_in(1), default=10, metavar="R",
                    help="runs per agent (default 10)")
    ln.add_argument("--episodes", type=int_in(1), default=60, metavar="E",
                    help="episodes per run (default 60)")
    ln.add_argument("--agents", default="cst,skill_chaining,pre_learned",
                    help="comma-separated agents from cst, skill_chaining, pre_learned, flat, "
                         "replay_chaining (default cst,skill_chaining,pre_learned)")
    ln.add_argument("--pretrain", type=int_in(1), default=None, metavar="E",
                    help="skill-chaining episodes whose skills the pre_learned agents get "
                         "(default --episodes; the paper: 250)")
    add_jobs(ln, "1 or 2 processes: with 2, each agent's first half of the runs learns in "
                 "this one and the second half in a second, one core each (the same outputs; "
                 "default 2 where two cores are available)", most=2)
    ln.add_argument("--precision", choices=("float32", "float64"), default="float32",
                    help="the learners' floating-point precision (the simulator is always "
                         "float64; float32, the default, is about 2x faster)")
    ln.add_argument("--paper", action="store_true",
                    help="the paper's setting: 100 runs x 150 episodes, --pretrain 250, "
                         "5 pairs' trees, --max-steps 20000 unless given (overrides --runs, "
                         "--episodes, --pretrain)")
    ln.add_argument("--only-runs", default=None, metavar="A-B",
                    help="learn only runs A to B (inclusive, numbered from 0) of the --runs: "
                         "a part of the experiment, the same runs as in a whole one; join the "
                         "parts with `cst-bayes pinball combine` (give every part the same "
                         "--trees)")
    add_seed(ln, "seed of the runs (and of built trees; default 0)", default=0)
    ln.add_argument("--trees", default=None, metavar="DIR",
                    help="a `cst-bayes pinball trees` output folder")
    ln.add_argument("--pairs", type=int_in(1), default=1, metavar="P",
                    help="pairs to build when --trees is not given (default 1)")
    ln.add_argument("--max-steps", type=int_in(1), default=None, metavar="N",
                    help="episode step cap (default 2000; 20000 with --paper)")
    add_out_dir(ln, "summary.json, curves.csv and figure11.png", default="out")
    add_quiet(ln, "no progress on stderr and no summary")
    ln.set_defaults(func=_learn)


def _register_combine(sub) -> None:
    c = add_command(
        sub, "combine", help="join the parts of one learning experiment (learn --only-runs)",
        description="""Join `cst-bayes pinball learn --only-runs A-B` output folders of one
        experiment (the same episodes, agents, settings and --trees; no run in two parts) into one:
        summary.json, curves.csv and figure11.png in --out, as a single learn over those runs
        writes them; the seconds are the parts' added up. Missing runs are an error (exit status 2,
        nothing written) unless --partial.""",
        examples=COMBINE_EXAMPLES)
    c.add_argument("parts", nargs="+", metavar="PART", help="learn output folders")
    add_out_dir(c, "the joined summary.json, curves.csv and figure11.png (not a part)")
    c.add_argument("--partial", action="store_true",
                   help="join parts that do not hold all the experiment's runs")
    add_quiet(c, "no summary (notes still go to stderr)")
    c.set_defaults(func=_combine)
