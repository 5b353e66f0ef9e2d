"""``cst-bayes segment``: segment one demonstration into a skill chain.

Usage::

    cst-bayes segment DEMO.csv --config CFG.toml [--method online|exact] [--out OUT.json]
                      [--plot OUT.png] [--seed S] [--quiet]

Without ``--out`` the chain (:meth:`SkillChain.to_json`) is printed on stdout.
"""

from __future__ import annotations

import argparse
import sys

from cst_bayes.cli.guard import add_detector_options

__all__ = ["register", "PROGRESS_MIN_STEPS"]

PROGRESS_MIN_STEPS = 1000
"""Demonstrations shorter than this get no progress bar."""


def progress_bar(total: int, desc: str, quiet: bool):
    """A tqdm bar on stderr for long inputs (None when quiet or short)."""
    if quiet or total < PROGRESS_MIN_STEPS:
        return None
    from tqdm import tqdm

    return tqdm(total=total, desc=desc, unit="step", file=sys.stderr, leave=False,
                dynamic_ncols=True)


def _segment(args: argparse.Namespace) -> int:
    from cst_bayes.config import CSTConfig
    from cst_bayes.output import PLOT_SUFFIXES, check_output_path, figure_bytes, write_all
    from cst_bayes.segmentation.pipeline import segment

    out = check_output_path(args.out, (".json",)) if args.out else None
    plot = check_output_path(args.plot, PLOT_SUFFIXES) if args.plot else None
    config = CSTConfig.from_toml(args.config)
    if args.seed is not None:
        config = config.replace(seed=args.seed)
    demo = config.load_demonstration(args.demo)
    library = config.build_library()
    library.validate(demo)

    bar = progress_bar(demo.num_steps, f"segment ({args.method})", args.quiet)
    try:
        chain = segment(demo, config, method=args.method, library=library,
                        progress=None if bar is None else bar.update)
    finally:
        if bar is not None:
            bar.close()

    text = chain.to_json()
    outputs = [] if out is None else [(out, text)]
    if plot is not None:
        import matplotlib

        from cst_bayes.plotting import plot_chain

        matplotlib.use("Agg")  # a file, never a window
        outputs.append((plot, figure_bytes(plot_chain(chain, demo, library), plot, dpi=120)))
    write_all(outputs)  # computed first, written last: all or nothing

    if out is None:
        print(text)
    elif not args.quiet:
        table = chain.to_dataframe().to_string(index=False, float_format=lambda x: f"{x:.3f}")
        print(f"{demo.name}: {len(chain)} segments ({args.method}), log MAP {chain.log_map:.4f}")
        print(table)
        for path, _ in outputs:
            print(f"wrote {path}")
    return 0


def register(subparsers) -> None:
    """Add the ``segment`` subcommand (the ``cst_bayes.commands`` entry ``segment``)."""
    p = subparsers.add_parser(
        "segment", help="segment a demonstration into a skill chain",
        description="Segment a demonstration (CSV, one row per step) into a chain of skills "
                    "by MAP changepoint detection over the config's abstractions.")
    p.add_argument("demo", metavar="DEMO.csv", help="the demonstration (header row required)")
    p.add_argument("--out", metavar="OUT.json",
                   help="write the chain as JSON here (default: print it to stdout)")
    add_detector_options(p)
    p.set_defaults(func=_segment)
