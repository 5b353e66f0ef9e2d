"""``cst-bayes segment-many``: segment many demonstrations on Dask distributed.

Usage::

    cst-bayes segment-many DEMO... --config CFG.toml --out DIR [--method online|exact]
                           [--jobs N | --scheduler ADDRESS] [--batch-size B] [--resume]
                           [--seed S] [--quiet]

DEMO is a CSV or Parquet file, a directory or a glob. Without ``--scheduler`` a ``LocalCluster``
of N worker processes (``--jobs``, default: the number of cores) is started on loopback and its
dashboard address printed on stderr; with it, the command connects to that running scheduler
and starts nothing. Needs the ``dask`` extra (``pip install "cst-bayes[dask]"``). The old
spellings ``--out-dir`` and ``--workers`` still work, with a deprecation note on stderr.
Outputs (:mod:`cst_bayes.distributed`): ``DIR/STEM.json`` per demonstration (the schema of
``cst-bayes segment --out``), ``DIR/segments.parquet`` and ``DIR/manifest.json``.

Exit status: 0 when every demonstration was segmented, 1 when some failed (each is listed in
the manifest's ``failed`` with its error and on stderr), 2 on bad input (nothing written).
"""

from __future__ import annotations

import argparse
import contextlib
import sys

from cst_bayes.cli.guard import EXIT_PARTIAL
from cst_bayes.cli.options import (
    add_command,
    add_config,
    add_jobs,
    add_method,
    add_out_dir,
    add_quiet,
    add_renamed,
    add_seed,
    int_in,
)

__all__ = ["EXIT_SOME_FAILED", "register"]

EXIT_SOME_FAILED = EXIT_PARTIAL
"""Some demonstrations failed (each is listed in the manifest); the others were written."""

EXAMPLES = [
    ("segment the shipped demonstrations on a local cluster of two worker processes",
     "cst-bayes segment-many 'notebooks/data/pinball_demo*.csv' --config "
     "notebooks/data/pinball.toml --out out/pinball-chains --jobs 2"),
    ("continue a run that was interrupted: segment only what is missing",
     "cst-bayes segment-many 'notebooks/data/pinball_demo*.csv' --config "
     "notebooks/data/pinball.toml --out out/pinball-chains --resume"),
    ("use a running Dask scheduler instead of a local cluster",
     "cst-bayes segment-many /shared/demos --config cfg.toml --out out/chains "
     "--scheduler tcp://SCHEDULER:8786"),
]


@contextlib.contextmanager
def _client(args: argparse.Namespace):
    """A client of ``--scheduler``, or of a fresh local cluster whose dashboard is printed."""
    from cst_bayes.distributed import local_client

    if args.scheduler is None:
        with local_client(args.jobs) as client:
            if not args.quiet:
                n = len(client.scheduler_info()["workers"])
                print(f"local Dask cluster: {n} worker process(es), dashboard "
                      f"{client.dashboard_link}", file=sys.stderr)
            yield client
        return
    from dask.distributed import Client

    try:
        client = Client(args.scheduler, timeout=args.connect_timeout)
    except OSError as exc:
        raise OSError(f"cannot reach the Dask scheduler at {args.scheduler!r}: "
                      f"{' '.join(str(exc).split())}") from exc
    with client:
        yield client


def _segment_many(args: argparse.Namespace) -> int:
    from cst_bayes.errors import require_extra

    for module in ("dask.distributed", "pyarrow"):
        require_extra(module, "dask", "cst-bayes segment-many")
    from cst_bayes.config import CSTConfig
    from cst_bayes.distributed import MANIFEST, SEGMENTS, expand_inputs, segment_files
    from cst_bayes.distributed.manifest import make_manifest, prepare_out_dir
    from cst_bayes.distributed.seeds import SEED_RULE
    from cst_bayes.segmentation.pipeline import _check_method

    _check_method(args.method)
    config = CSTConfig.from_toml(args.config)
    if args.seed is not None:
        config = config.replace(seed=args.seed)
    files = expand_inputs(args.demo)
    # refuse a bad --out before a cluster is started (segment_files checks it again)
    prepare_out_dir(args.out, make_manifest(config.to_dict(), args.method, config.seed,
                                                SEED_RULE, [], [], False), args.resume)

    with _client(args) as client:
        bar = None
        if not args.quiet:
            from tqdm import tqdm

            bar = tqdm(total=len(files), desc="segment-many", unit="demo", file=sys.stderr,
                       dynamic_ncols=True)
        try:
            frame = segment_files(files, config, client, out_dir=args.out,
                                  method=args.method, batch_size=args.batch_size,
                                  resume=args.resume,
                                  progress=None if bar is None else bar.update)
        finally:
            if bar is not None:
                bar.close()
    done, failed = frame.attrs["done"], frame.attrs["failed"]
    for entry in failed:
        print(f"cst-bayes: failed: {entry['file']}: {entry['error']}", file=sys.stderr)
    if not args.quiet:
        print(f"{len(done)} demonstration(s) segmented, {len(failed)} failed, "
              f"{len(frame)} segments; wrote {args.out}/{SEGMENTS} and "
              f"{args.out}/{MANIFEST}")
    return EXIT_SOME_FAILED if failed else 0


def register(subparsers) -> None:
    """Add the ``segment-many`` subcommand (the ``cst_bayes.commands`` entry)."""
    p = add_command(
        subparsers, "segment-many", help="segment many demonstrations on Dask (local or a "
                                         "cluster)",
        description="""Segment many demonstrations (CSV or Parquet files, directories, globs) on
        Dask distributed: a local cluster of --jobs worker processes, or a running scheduler.
        Writes STEM.json per demonstration (what cst-bayes segment --out writes), segments.parquet
        and manifest.json into --out. Resumable; a bad file fails alone. Exit status: 0 when every
        demonstration was segmented, 1 when some failed (listed on stderr and in the manifest), 2
        on bad input (nothing written). Needs pip install "cst-bayes[dask]".""",
        examples=EXAMPLES)
    p.add_argument("demo", nargs="+", metavar="DEMO",
                   help="a CSV or Parquet file, a directory of them, or a glob")
    add_config(p)
    add_out_dir(p, "where STEM.json, segments.parquet and manifest.json go (absent or empty, "
                   "or this run's with --resume)")
    add_method(p)
    where = p.add_mutually_exclusive_group()
    add_jobs(p, "worker processes of the local cluster (default: the number of cores)",
             target=where)
    where.add_argument("--scheduler", metavar="ADDRESS",
                       help="a running Dask scheduler (tcp://HOST:PORT); no cluster is started")
    p.add_argument("--connect-timeout", default="30s", metavar="T",
                   help="how long to wait for --scheduler (default 30s)")
    p.add_argument("--batch-size", type=int_in(1), default=64, metavar="B",
                   help="demonstrations per task, one vmapped call (default 64)")
    p.add_argument("--resume", action="store_true",
                   help="continue the run in DIR: segment only what is missing")
    add_seed(p, "the run's seed (default: the config's [cst] seed); each demonstration's seed "
                "is derived from it and the demonstration's name")
    add_quiet(p, "no progress bar and no summary")
    add_renamed(p, "--out-dir", "--out")
    add_renamed(p, "--workers", "--jobs")
    p.set_defaults(func=_segment_many)
