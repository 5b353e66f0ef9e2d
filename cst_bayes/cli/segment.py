"""``cst-bayes segment``: segment one demonstration into a skill chain.

Usage::

    cst-bayes segment DEMO --config CFG.toml [--out OUT.json|-] [--plot FIG.png]
                      [--method online|exact] [--seed S] [--quiet]

DEMO is a CSV or a Parquet file (:meth:`~cst_bayes.Demonstration.read`); a directory or several
files are for ``cst-bayes segment-many``. The chain (:meth:`SkillChain.to_json`) goes to
``--out`` or, by default (``--out -``), to stdout; the summary goes to stdout after a file is
written, to stderr when the chain went to stdout. ``--plot`` draws the figure after the chain
is written: if it fails, the chain is kept and the exit status is 1.
"""

from __future__ import annotations

import argparse
import sys

from cst_bayes.cli.files import (
    check_out,
    check_plot,
    demonstration_path,
    draw_figure,
    write_document,
)
from cst_bayes.cli.options import add_command, add_detector_options, add_out_file

__all__ = ["register", "PROGRESS_MIN_STEPS"]

PROGRESS_MIN_STEPS = 1000
"""Demonstrations shorter than this get no progress bar."""

MANY = "use cst-bayes segment-many"
"""What to run instead of ``segment`` on many demonstrations."""

EXAMPLES = [
    ("segment the Nile series exactly, the chain as JSON on stdout",
     "cst-bayes segment notebooks/data/nile.csv --config notebooks/data/nile.toml "
     "--method exact"),
    ("segment a Pinball demonstration into a file, with its figure",
     "cst-bayes segment notebooks/data/pinball_demo0.csv --config notebooks/data/pinball.toml "
     "--out chain.json --plot chain.png"),
]


def progress_bar(total: int, desc: str, quiet: bool):
    """A tqdm bar on stderr for long inputs (None when quiet or short)."""
    if quiet or total < PROGRESS_MIN_STEPS:
        return None
    from tqdm import tqdm

    return tqdm(total=total, desc=desc, unit="step", file=sys.stderr, leave=False,
                dynamic_ncols=True)


def _segment(args: argparse.Namespace) -> int:
    from cst_bayes.config import CSTConfig
    from cst_bayes.errors import ConfigError
    from cst_bayes.segmentation.pipeline import segment

    if args.more:
        raise ConfigError(f"segment reads one demonstration, got {1 + len(args.more)} "
                          f"files: {MANY} (or cst-bayes tree to merge them)")
    path = demonstration_path(args.demo, MANY)
    out, plot = check_out(args.out), check_plot(args.plot)
    config = CSTConfig.from_toml(args.config)
    if args.seed is not None:
        config = config.replace(seed=args.seed)
    demo = config.load_demonstration(path)
    library = config.build_library()
    library.validate(demo)

    bar = progress_bar(demo.num_steps, f"segment ({args.method})", args.quiet)
    try:
        chain = segment(demo, config, method=args.method, library=library,
                        progress=None if bar is None else bar.update)
    finally:
        if bar is not None:
            bar.close()

    kept = write_document(out, chain.to_json())
    code = 0
    if plot is not None:
        from cst_bayes.plotting import plot_chain

        code = draw_figure(plot, lambda: plot_chain(chain, demo, library), 120, kept)
    if not args.quiet:  # after a file, on stdout; after the chain on stdout, on stderr
        stream = sys.stderr if out is None else sys.stdout
        print(f"{demo.name}: {len(chain)} segments ({args.method}), "
              f"log MAP {chain.log_map:.4f}", file=stream)
        if out is not None:
            table = chain.to_dataframe().to_string(index=False, float_format=lambda x: f"{x:.3f}")
            print(f"{table}\nwrote {out}")
        if plot is not None and code == 0:
            print(f"wrote {plot}", file=stream)
    return code


def register(subparsers) -> None:
    """Add the ``segment`` subcommand (the ``cst_bayes.commands`` entry ``segment``)."""
    p = add_command(
        subparsers, "segment", help="segment a demonstration into a skill chain",
        description="""Segment a demonstration (CSV or Parquet, one row per step) into a chain of
        skills by MAP changepoint detection over the config's abstractions. The chain is written as
        JSON to --out (default: stdout). With --plot the figure is drawn after the chain is
        written; if drawing fails, the chain is kept and the exit status is 1. Bad input: status 2,
        one line on stderr, nothing written.""",
        examples=EXAMPLES)
    p.add_argument("demo", metavar="DEMO",
                   help="the demonstration: a CSV file (comma-separated, header row) or a "
                        "Parquet file (.parquet)")
    p.add_argument("more", nargs="*", help=argparse.SUPPRESS)
    add_out_file(p, "OUT.json", "the chain as JSON", required=False)
    add_detector_options(p)
    p.set_defaults(func=_segment)
