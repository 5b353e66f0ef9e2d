"""The ``cst-bayes tree`` subcommand: segment demonstrations and merge them into skill trees.

Usage::

    cst-bayes tree DEMO.csv [DEMO.csv ...] --config CFG.toml --out TREE.json
                   [--plot TREE.png] [--method online|exact] [--seed S] [--actions vx,vy]
                   [--quiet]

The config's ``[merge]`` table sets the merge basis order and its model (noise prior,
``delta``), ``alignment_variance`` (the alignment bias; unset: off), ``wait_tolerance`` and
``excise_waits`` (footnote 7) and ``overlap`` (the boundary test); without one the
:class:`~cst_bayes.config.MergeConfig` defaults apply. The demonstrations are segmented and
merged in the order given; each is named by its file stem, so the stems must differ.

TREE.json is :meth:`SkillForest.to_json`: ``{"trees": [{"root", "skills": [{"id", "parent",
"children", "abstraction", "n", "log_evidence", "segments": [{"demo", "start", "end"}],
"merge_stats"}]}], "decisions": [...], "excised_waits": [...], "skills": {...}, "config"}``.
Bad input exits with status 2 and one line on stderr; outputs are written atomically, only
after everything has been computed.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from cst_bayes.cli.guard import add_detector_options
from cst_bayes.errors import ConfigError, DemonstrationError

__all__ = ["register"]


def _actions(text: str | None) -> tuple[str, ...] | None:
    if text is None:
        return None
    cols = tuple(c.strip() for c in text.split(",") if c.strip())
    if not cols:
        raise ConfigError(f"--actions must name one or more columns (a,b,...), got {text!r}")
    return cols


def _tree(args: argparse.Namespace) -> int:
    from cst_bayes.config import CSTConfig
    from cst_bayes.output import PLOT_SUFFIXES, check_output_path, figure_bytes, write_all
    from cst_bayes.trees.build import build_tree
    from cst_bayes.trees.overlap import overlap_test

    out = check_output_path(args.out, (".json",))
    plot = check_output_path(args.plot, PLOT_SUFFIXES) if args.plot else None
    actions = _actions(args.actions)
    config = CSTConfig.from_toml(args.config)
    if args.seed is not None:
        config = config.replace(seed=args.seed)
    actions = actions or config.action_columns or None
    library = config.build_library()
    config.build_merge_model()  # a bad [merge] table fails before any segmentation
    overlap_test(config.merge_settings.overlap)
    demos = []
    for path in args.demos:
        demo = config.load_demonstration(path)
        library.validate(demo)
        if actions:
            missing = [c for c in actions if c not in demo.frame.columns]
            if missing:
                raise DemonstrationError(f"{path}: action column(s) {missing} missing; "
                                         f"columns are {list(demo.frame.columns)}")
        demos.append(demo)
    stems = [Path(p).stem for p in args.demos]
    dupes = sorted({s for s in stems if stems.count(s) > 1})
    if dupes:
        raise DemonstrationError(f"demonstrations are named by file stem and these repeat: "
                                 f"{dupes}; rename the files")

    def report(name, chain) -> None:
        if not args.quiet:
            print(f"{name}: {len(chain)} segments ({args.method}): "
                  f"{' '.join(chain.abstractions)}")

    forest = build_tree(demos, config, method=args.method, actions=actions, library=library,
                        progress=report)

    outputs: list[tuple[Path, str | bytes]] = [(out, forest.to_json())]
    if plot is not None:
        import matplotlib

        from cst_bayes.plotting import plot_forest

        matplotlib.use("Agg")  # a file, never a window
        outputs.append((plot, figure_bytes(plot_forest(forest), plot, dpi=110)))
    write_all(outputs)  # computed first, written last: all or nothing

    if not args.quiet:
        fmt = {"float_format": lambda x: f"{x:.3f}", "index": False}
        print(f"{len(forest.roots)} tree(s), {len(forest.nodes)} skills")
        cols = ["id", "tree", "parent", "abstraction", "num_segments", "n", "log_evidence"]
        print(forest.to_dataframe()[cols].to_string(**fmt))
        table = forest.decisions_dataframe()
        if len(table):
            print("merge decisions (log-probability of each case over the same data):")
            cols = ["demo", "start", "end", "abstraction", "candidate", "case", "log_prob",
                    "chosen"]
            print(table[cols].to_string(**fmt))
        for w in forest.excised:
            print(f"excised wait skill: {w.demo}[{w.start}:{w.end}] ({w.abstraction}, moved "
                  f"{w.movement:.3g} <= {w.tolerance:g})")
        for path, _ in outputs:
            print(f"wrote {path}")
    return 0


def register(subparsers) -> None:
    """Add the ``tree`` subcommand (the ``cst_bayes.commands`` entry ``tree``)."""
    p = subparsers.add_parser(
        "tree", help="segment demonstrations and merge them into skill trees",
        description="Segment each demonstration into a skill chain and merge the chains into "
                    "a forest of skill trees (Section 4 of Konidaris et al. 2012), using the "
                    "config's [merge] table.")
    p.add_argument("demos", nargs="+", metavar="DEMO.csv",
                   help="the demonstrations, merged in this order")
    p.add_argument("--out", required=True, metavar="TREE.json", help="write the forest here")
    add_detector_options(p)
    p.add_argument("--actions", metavar="COL[,COL...]",
                   help="action columns for the skills' ridge policies (default: none)")
    p.set_defaults(func=_tree)
