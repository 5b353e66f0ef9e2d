"""``./run demo``: the Red Room experiment (default) or the paper's Figure 5, segmented.

``python -m cst_bayes.cli.demo`` runs :func:`cst_bayes.domains.red_room.experiment.run` into
``out/``; ``--example figure5`` runs the small synthetic example of
:mod:`cst_bayes.domains.figure5` instead.

Usage: ``python -m cst_bayes.cli.demo [--example red-room|figure5] [--out DIR] [--seed S]
[--quiet]``.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from pathlib import Path

from cst_bayes.cli.guard import run_guarded
from cst_bayes.cli.options import add_out_dir, add_quiet, add_seed, examples_epilog

__all__ = ["main"]


EXAMPLES = [
    ("the Red Room experiment with rendering, into out/ (what ./run demo does)",
     "python -m cst_bayes.cli.demo"),
    ("the small Figure 5 example: a synthetic demonstration, its config, chain and figure",
     "python -m cst_bayes.cli.demo --example figure5 --out out/figure5"),
]


def main(argv: Sequence[str] | None = None) -> int:
    """Run the demo; returns the exit status."""
    parser = argparse.ArgumentParser(prog="python -m cst_bayes.cli.demo",
                                     description="Run the Red Room experiment (default) or "
                                                 "segment the Figure-5 example.",
                                     epilog=examples_epilog(EXAMPLES),
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--example", choices=("red-room", "figure5"), default="red-room",
                        help="which demo (default red-room)")
    add_out_dir(parser, "what the demo writes", default="out")
    add_seed(parser, "the demonstrations' seed (default 0)", default=0)
    add_quiet(parser, "print nothing on success")
    args = parser.parse_args(argv)
    if args.example == "red-room":
        return run_guarded(lambda a: _red_room(Path(a.out), a.seed, a.quiet), args,
                           prog="cst-bayes demo")
    return run_guarded(lambda a: _figure5(Path(a.out), a.seed, a.quiet), args,
                       prog="cst-bayes demo")


def _figure5(out: Path, seed: int, quiet: bool) -> int:
    from cst_bayes.domains.figure5 import run

    run(out, seed, quiet)
    return 0


def _red_room(out: Path, seed: int, quiet: bool) -> int:
    import time

    from cst_bayes.domains.red_room.experiment import run as run_red_room

    t0 = time.perf_counter()
    say = None if quiet else (lambda msg: print(f"[{time.perf_counter() - t0:6.1f} s] {msg}",
                                                file=sys.stderr, flush=True))
    summary = run_red_room(out, n_demos=5, seed=seed, render=True, progress=say)
    if not quiet:
        print(f"wrote {out}/summary.json, table2.md, tree.json, demo*.csv, config.toml and "
              f"figures ({', '.join(summary['figures'])})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
