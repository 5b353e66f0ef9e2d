"""The ``cst-bayes tree`` subcommand: segment demonstrations and merge them into skill trees.

Usage::

    cst-bayes tree DEMO [DEMO ...] --config CFG.toml --out TREE.json|- [--plot FIG.png]
                   [--method online|exact] [--seed S] [--actions vx,vy] [--quiet]

Each DEMO is a CSV or a Parquet file (:meth:`~cst_bayes.Demonstration.read`).
The config's ``[merge]`` table sets the merge basis order and its model (noise prior,
``delta``), ``alignment_variance`` (the alignment bias; unset: off), ``wait_tolerance`` and
``excise_waits`` (footnote 7) and ``overlap`` (the boundary test); without one the
:class:`~cst_bayes.config.MergeConfig` defaults apply. The demonstrations are segmented and
merged in the order given; each is named by its file stem, so the stems must differ.

TREE.json is :meth:`SkillForest.to_json`: ``{"trees": [{"root", "skills": [{"id", "parent",
"children", "abstraction", "n", "log_evidence", "segments": [{"demo", "start", "end"}],
"merge_stats"}]}], "decisions": [...], "excised_waits": [...], "skills": {...}, "config"}``.
Progress (one line per segmented demonstration) goes to stderr; the summary (the skills, the
merge decisions, the excised waits) to stdout after TREE.json is written, or only its first
line, to stderr, when the forest went to stdout (``--out -``). Bad input exits with status 2 and
one line on stderr, before any work where it can be seen then, and writes nothing. TREE.json is
written atomically once the forest is built; ``--plot`` is drawn after it, and if the figure
fails, TREE.json is kept, the failure is one line on stderr and the exit status is 1.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from cst_bayes.cli.files import (
    check_out,
    check_plot,
    demonstration_path,
    draw_figure,
    write_document,
)
from cst_bayes.cli.options import add_command, add_detector_options, add_out_file
from cst_bayes.errors import ConfigError, DemonstrationError

__all__ = ["register"]

EXAMPLES = [
    ("merge the two Pinball demonstrations into skill trees, with the figure",
     "cst-bayes tree notebooks/data/pinball_demo0.csv notebooks/data/pinball_demo1.csv "
     "--config notebooks/data/pinball.toml --out tree.json --plot tree.png"),
    ("one demonstration with one state column: the figure draws it against the step",
     "cst-bayes tree notebooks/data/nile.csv --config notebooks/data/nile.toml --method exact "
     "--out nile-tree.json --plot nile-tree.png"),
    ("the forest as JSON on stdout, nothing else printed",
     "cst-bayes tree notebooks/data/pinball_demo0.csv --config notebooks/data/pinball.toml "
     "--out - --quiet"),
]


def _actions(text: str | None) -> tuple[str, ...] | None:
    if text is None:
        return None
    cols = tuple(c.strip() for c in text.split(",") if c.strip())
    if not cols:
        raise ConfigError(f"--actions must name one or more columns (a,b,...), got {text!r}")
    return cols


def _tree(args: argparse.Namespace) -> int:
    from cst_bayes.config import CSTConfig
    from cst_bayes.trees.build import build_tree
    from cst_bayes.trees.overlap import overlap_test

    paths = [demonstration_path(p, "give the demonstration files (DIR/*.csv)")
             for p in args.demos]
    out, plot = check_out(args.out), check_plot(args.plot)
    actions = _actions(args.actions)
    config = CSTConfig.from_toml(args.config)
    if args.seed is not None:
        config = config.replace(seed=args.seed)
    actions = actions or config.action_columns or None
    library = config.build_library()
    config.build_merge_model()  # a bad [merge] table fails before any segmentation
    overlap_test(config.merge_settings.overlap)
    demos = []
    for path in paths:
        demo = config.load_demonstration(path)
        library.validate(demo)
        if actions:
            missing = [c for c in actions if c not in demo.frame.columns]
            if missing:
                raise DemonstrationError(f"{path}: action column(s) {missing} missing; "
                                         f"columns are {list(demo.frame.columns)}")
        demos.append(demo)
    stems = [Path(p).stem for p in paths]
    dupes = sorted({s for s in stems if stems.count(s) > 1})
    if dupes:
        raise DemonstrationError(f"demonstrations are named by file stem and these repeat: "
                                 f"{dupes}; rename the files")
    if plot is not None:  # the figure's state columns, before any work
        from cst_bayes.plotting.tree import state_columns

        state_columns(demos, library)

    def report(name, chain) -> None:
        if not args.quiet:
            print(f"{name}: {len(chain)} segments ({args.method}): "
                  f"{' '.join(chain.abstractions)}", file=sys.stderr, flush=True)

    forest = build_tree(demos, config, method=args.method, actions=actions, library=library,
                        progress=report)
    kept = write_document(out, forest.to_json())
    code = 0
    if plot is not None:
        from cst_bayes.plotting import plot_forest

        code = draw_figure(plot, lambda: plot_forest(forest), 110, kept)
    if not args.quiet:
        _summary(forest, out, plot if code == 0 else None)
    return code


def _summary(forest, out: Path | None, plot: Path | None) -> None:
    """The skills, merge decisions and excised waits on stdout after TREE.json; only the first
    line, on stderr, when the forest went to stdout."""
    headline = f"{len(forest.roots)} tree(s), {len(forest.nodes)} skills"
    if out is None:
        print(headline + (f"; wrote {plot}" if plot is not None else ""), file=sys.stderr)
        return
    fmt = {"float_format": lambda x: f"{x:.3f}", "index": False}
    print(headline)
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
    for path in (out, plot):
        if path is not None:
            print(f"wrote {path}")


def register(subparsers) -> None:
    """Add the ``tree`` subcommand (the ``cst_bayes.commands`` entry ``tree``)."""
    p = add_command(
        subparsers, "tree", help="segment demonstrations and merge them into skill trees",
        description="""Segment each demonstration (CSV or Parquet) into a skill chain and merge the
        chains into a forest of skill trees (Section 4 of Konidaris et al. 2012), using the
        config's [merge] table. Progress goes to stderr, the summary to stdout. With --plot the
        figure is drawn after TREE.json is written; if drawing fails, TREE.json is kept and the
        exit status is 1. Bad input: status 2, one line on stderr, nothing written.""",
        examples=EXAMPLES)
    p.add_argument("demos", nargs="+", metavar="DEMO",
                   help="the demonstrations (CSV or Parquet files), merged in this order")
    add_out_file(p, "TREE.json", "the forest as JSON", required=True)
    add_detector_options(p)
    p.add_argument("--actions", metavar="COL[,COL...]",
                   help="action columns for the skills' ridge policies (default: the "
                        "config's [columns] actions, else none)")
    p.set_defaults(func=_tree)
