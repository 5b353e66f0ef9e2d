"""``cst-bayes changepoints``: the changepoints of a time-series column, as JSON.

Usage::

    cst-bayes changepoints FILE --column Y [--column Y2 ...] [--index COL]
                           [--method exact|online] [--preset timeseries] [--seed S]
                           [--out OUT.json|-] [--quiet]

FILE is a CSV (comment lines starting with ``#`` allowed) or Parquet file. The result of
:func:`cst_bayes.changepoints` (:meth:`~cst_bayes.ChangepointResult.to_dict`: locations, their
index labels, the segments table, the log MAP value, the posterior probability of a change at
each step with ``--method exact``, and the configuration used) goes to ``--out`` (default:
stdout); a one-line summary goes to stderr.
"""

from __future__ import annotations

import argparse
import sys

from cst_bayes.cli.files import check_out, write_document
from cst_bayes.cli.options import add_command, add_out_file, add_quiet, add_seed

__all__ = ["register"]

EXAMPLES = [
    ("the changepoints of the Nile's flow, labelled by year",
     "cst-bayes changepoints notebooks/data/nile.csv --column flow --index year"),
    ("the online detector, the result in a file",
     "cst-bayes changepoints notebooks/data/nile.csv --column flow --method online "
     "--out nile_changes.json"),
]


def _changepoints(args: argparse.Namespace) -> int:
    from cst_bayes.demonstration import Demonstration
    from cst_bayes.errors import DemonstrationError
    from cst_bayes.timeseries import changepoints

    out = check_out(args.out)
    columns = list(dict.fromkeys(args.column))
    demo = Demonstration.read(args.file, reward=columns[0])
    frame = demo.frame
    missing = [c for c in columns + ([args.index] if args.index else []) if c not in frame]
    if missing:
        raise DemonstrationError(f"{args.file}: column {missing[0]!r} is missing; columns are "
                                 f"{list(frame.columns)}")
    series = frame[columns]
    if args.index:
        series = series.set_index(frame[args.index])
    result = changepoints(series if len(columns) > 1 else series[columns[0]],
                          preset=args.preset, method=args.method, seed=args.seed)
    write_document(out, result.to_json())
    if not args.quiet:
        labels = [result.index[int(x)] for x in result.locations]
        print(f"{args.file}: {len(result.locations)} changes ({args.method}) at "
              f"{[str(v) if not isinstance(v, int | float) else v for v in labels]}",
              file=sys.stderr)
    return 0


def register(subparsers) -> None:
    """Add the ``changepoints`` subcommand (the ``cst_bayes.commands`` entry)."""
    p = add_command(
        subparsers, "changepoints", help="the changepoints of a time series, as JSON",
        description="""Find the changepoints of one column of a CSV or Parquet file (or of
        several columns jointly) with a preset that needs no tuning: the series is standardised
        by a robust noise scale, each segment is a level or a linear trend, and the noise prior
        and the expected segment length are fitted to the series. The result is written as JSON
        to --out (default: stdout). Bad input: status 2, one line on stderr, nothing
        written.""",
        examples=EXAMPLES)
    p.add_argument("file", metavar="FILE", help="a CSV (header row) or Parquet file")
    p.add_argument("--column", action="append", required=True, metavar="Y",
                   help="the column to segment; repeat it to segment several jointly")
    p.add_argument("--index", metavar="COL",
                   help="a column whose values label the steps (years, timestamps)")
    p.add_argument("--method", choices=("exact", "online"), default="exact",
                   help="exact MAP and posterior (the default) or the online particle filter")
    p.add_argument("--preset", default="timeseries",
                   help="the settings (cst_bayes.timeseries.PRESETS; default timeseries)")
    add_seed(p, "seed of the online detector (default 0)")
    add_out_file(p, "OUT.json", "the result as JSON", required=False)
    add_quiet(p)
    p.set_defaults(func=_changepoints)
