"""``cst-bayes pinball trees|record|learn|combine``: the Pinball experiment (Section 5), human
play.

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

    def say(msg: str) -> None:
        if not args.quiet:
            print(msg, file=sys.stderr, flush=True)

    summary = run(args.out, runs=args.runs, episodes=args.episodes, agents=agents,
                  seed=args.seed, trees=args.trees, pairs=args.pairs, max_steps=args.max_steps,
                  pretrain=args.pretrain, progress=progress, say=say, jobs=args.jobs,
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
    ln = sub.add_parser(
        "learn", help="learning curves of agents given skill-tree options (cf. Figure 11)",
        description="Turn each pair's skill tree into options (initiation sets from the "
                    "demonstrations, policies initialised by 10 episodes of experience "
                    "replay) and learn the task with them (SMDP Q(lambda) over options and "
                    "primitive actions), against skill chaining from scratch and agents given "
                    "the skills skill chaining learned in --pretrain episodes; write "
                    "summary.json, curves.csv and figure11.png into --out. The trees come "
                    "from --trees (a `cst-bayes pinball trees` folder) or are built first "
                    "(--pairs pairs, into OUT/trees). The defaults are the small CI setting; "
                    "--paper is Section 5.3's 100 runs x 150 episodes, 5 trees, 250 "
                    "pre-training episodes.")
    ln.add_argument("--runs", type=int, default=10, help="runs per agent (default 10)")
    ln.add_argument("--episodes", type=int, default=60, help="episodes per run (default 60)")
    ln.add_argument("--agents", default="cst,skill_chaining,pre_learned",
                    help="comma-separated agents from cst, skill_chaining, pre_learned, flat, "
                         "replay_chaining (default cst,skill_chaining,pre_learned)")
    ln.add_argument("--pretrain", type=int, default=None,
                    help="skill-chaining episodes whose skills the pre_learned agents get "
                         "(default --episodes; the paper: 250)")
    ln.add_argument("--jobs", type=int, default=None,
                    help="1 or 2 processes: with 2, each agent's first half of the runs "
                         "learns in this one and the second half in a second, one core each "
                         "(the same outputs; default 2 where two cores are available)")
    ln.add_argument("--precision", choices=("float32", "float64"), default="float32",
                    help="the learners' floating-point precision (the simulator is always "
                         "float64; float32, the default, is about 2x faster)")
    ln.add_argument("--paper", action="store_true",
                    help="the paper's setting: 100 runs x 150 episodes, --pretrain 250, "
                         "5 pairs' trees (overrides --runs, --episodes, --pretrain)")
    ln.add_argument("--only-runs", default=None, metavar="A-B",
                    help="learn only runs A to B (inclusive, numbered from 0) of the --runs: "
                         "a part of the experiment, the same runs as in a whole one; join the "
                         "parts with `cst-bayes pinball combine` (give every part the same "
                         "--trees)")
    ln.add_argument("--seed", type=int, default=0, help="seed of the runs (and of built trees)")
    ln.add_argument("--trees", default=None, help="a `cst-bayes pinball trees` output folder")
    ln.add_argument("--pairs", type=int, default=1,
                    help="pairs to build when --trees is not given (default 1)")
    ln.add_argument("--max-steps", type=int, default=None,
                    help="episode step cap (default 2000)")
    ln.add_argument("--out", default="out", help="output directory (default out/)")
    ln.add_argument("--quiet", action="store_true", help="no progress on stderr")
    ln.set_defaults(func=_learn)
    c = sub.add_parser(
        "combine", help="join the parts of one learning experiment (learn --only-runs)",
        description="Join `cst-bayes pinball learn --only-runs A-B` output folders of one "
                    "experiment (the same episodes, agents, settings and --trees; no run in "
                    "two parts) into one: summary.json, curves.csv and figure11.png in --out, "
                    "as a single learn over those runs writes them; the seconds are the "
                    "parts' added up. Missing runs are an error (exit status 2, nothing "
                    "written) unless --partial.")
    c.add_argument("parts", nargs="+", metavar="PART", help="learn output folders")
    c.add_argument("--out", required=True, help="the joined output folder (not a part)")
    c.add_argument("--partial", action="store_true",
                   help="join parts that do not hold all the experiment's runs")
    c.add_argument("--quiet", action="store_true", help="print nothing")
    c.set_defaults(func=_combine)
