"""``cst-bayes segment-many``: segment many demonstrations on Dask distributed.

Usage::

    cst-bayes segment-many DEMO... --config CFG.toml --out-dir DIR [--method online|exact]
                           [--workers N | --scheduler ADDRESS] [--batch-size B] [--resume]
                           [--seed S] [--quiet]

DEMO is a CSV or Parquet file, a directory or a glob. Without ``--scheduler`` a ``LocalCluster``
of N worker processes (default: the number of cores) is started on loopback and its dashboard
address printed; with it, the command connects to that running scheduler and starts nothing.
Outputs (:mod:`cst_bayes.distributed`): ``DIR/STEM.json`` per demonstration (the schema of
``cst-bayes segment --out``), ``DIR/segments.parquet`` and ``DIR/manifest.json``.

Exit status: 0 when every demonstration was segmented, 1 when some failed (each is listed in
the manifest's ``failed`` with its error and on stderr), 2 on bad input (nothing written).
"""

from __future__ import annotations

import argparse
import contextlib
import sys

__all__ = ["EXIT_SOME_FAILED", "register"]

EXIT_SOME_FAILED = 1


def _positive(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a positive integer, got {text!r}") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"expected a positive integer, got {value}")
    return value


@contextlib.contextmanager
def _client(args: argparse.Namespace):
    """A client of ``--scheduler``, or of a fresh local cluster whose dashboard is printed."""
    from cst_bayes.distributed import local_client

    if args.scheduler is None:
        with local_client(args.workers) as client:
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
    # refuse a bad --out-dir before a cluster is started (segment_files checks it again)
    prepare_out_dir(args.out_dir, make_manifest(config.to_dict(), args.method, config.seed,
                                                SEED_RULE, [], [], False), args.resume)

    with _client(args) as client:
        bar = None
        if not args.quiet:
            from tqdm import tqdm

            bar = tqdm(total=len(files), desc="segment-many", unit="demo", file=sys.stderr,
                       dynamic_ncols=True)
        try:
            frame = segment_files(files, config, client, out_dir=args.out_dir,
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
              f"{len(frame)} segments; wrote {args.out_dir}/{SEGMENTS} and "
              f"{args.out_dir}/{MANIFEST}")
    return EXIT_SOME_FAILED if failed else 0


def register(subparsers) -> None:
    """Add the ``segment-many`` subcommand (the ``cst_bayes.commands`` entry)."""
    p = subparsers.add_parser(
        "segment-many", help="segment many demonstrations on Dask (local or a cluster)",
        description="Segment many demonstrations (CSV or Parquet files, directories, globs) on "
                    "Dask distributed: a local cluster of worker processes, or a running "
                    "scheduler. Resumable; a bad file fails alone.")
    p.add_argument("demo", nargs="+", metavar="DEMO",
                   help="a CSV or Parquet file, a directory of them, or a glob")
    p.add_argument("--config", required=True, metavar="CFG.toml", help="the TOML configuration")
    p.add_argument("--out-dir", required=True, metavar="DIR",
                   help="where STEM.json, segments.parquet and manifest.json go")
    p.add_argument("--method", choices=("online", "exact"), default="online",
                   help="online particle filter (Figure 4, default) or exact offline Viterbi")
    where = p.add_mutually_exclusive_group()
    where.add_argument("--workers", type=_positive, metavar="N",
                       help="worker processes of the local cluster (default: the cores)")
    where.add_argument("--scheduler", metavar="ADDRESS",
                       help="a running Dask scheduler (tcp://HOST:PORT); no cluster is started")
    p.add_argument("--connect-timeout", default="30s", metavar="T",
                   help="how long to wait for --scheduler (default 30s)")
    p.add_argument("--batch-size", type=_positive, default=64, metavar="B",
                   help="demonstrations per task, one vmapped call (default 64)")
    p.add_argument("--resume", action="store_true",
                   help="continue the run in DIR: segment only what is missing")
    p.add_argument("--seed", type=int,
                   help="the run's seed (default: [cst] seed); each demonstration's seed is "
                        "derived from it and the demonstration's name")
    p.add_argument("--quiet", action="store_true", help="no progress bar and no summary")
    p.set_defaults(func=_segment_many)
