"""Running a subcommand: bad input becomes one line on stderr and exit status 2.

Bad input (a missing or malformed file, an unknown key, abstraction or basis, a NaN in a used
column) is a :class:`~cst_bayes.errors.CSTError` or an :class:`OSError`; :func:`run_guarded`
turns it into ``cst-bayes: error: <one line>`` and status 2, never a traceback. Anything else is
a bug and propagates.
"""

from __future__ import annotations

import argparse
import contextlib
import os
import sys
from collections.abc import Callable

from cst_bayes.errors import CSTError, one_line

__all__ = ["EXIT_BAD_INPUT", "PROG", "ArgumentParser", "add_detector_options", "one_line",
           "run_guarded"]

PROG = "cst-bayes"
EXIT_BAD_INPUT = 2


class ArgumentParser(argparse.ArgumentParser):
    """An ArgumentParser whose usage errors are one line on stderr, exit status 2."""

    def error(self, message: str):  # noqa: D401 - argparse's signature
        self.exit(EXIT_BAD_INPUT, f"{self.prog}: error: {message} (see --help)\n")


def add_detector_options(parser: argparse.ArgumentParser) -> None:
    """The options every segmenting subcommand shares: ``--config``, ``--method``, ``--seed``,
    ``--plot`` and ``--quiet``."""
    parser.add_argument("--config", required=True, metavar="CFG.toml",
                        help="the TOML configuration")
    parser.add_argument("--method", choices=("online", "exact"), default="online",
                        help="online particle filter (Figure 4, default) or exact offline "
                             "Viterbi")
    parser.add_argument("--seed", type=int,
                        help="seed of the online detector (default: [cst] seed)")
    parser.add_argument("--plot", metavar="OUT.png",
                        help="also write the figure (.png, .pdf, .svg)")
    parser.add_argument("--quiet", action="store_true",
                        help="no progress bar and no summary on success")


def run_guarded(func: Callable[[argparse.Namespace], int | None], args: argparse.Namespace,
                prog: str = PROG) -> int:
    """Run a subcommand handler; bad input becomes one line on stderr and status 2.

    Catches :class:`~cst_bayes.errors.CSTError` (bad config, demonstration, plugin) and
    :class:`OSError` (missing or unwritable file). Anything else is a bug and propagates.
    First sets XLA's CPU scheduler for tiny ops (:func:`cst_bayes.runtime.xla_cpu.ensure`) and one
    BLAS thread (:func:`cst_bayes.runtime.blas_threads.limit`; a bad ``CST_BAYES_BLAS_THREADS`` is
    reported like bad input).
    """
    from cst_bayes.runtime import blas_threads, xla_cpu

    xla_cpu.ensure()
    try:
        blas_threads.limit()
    except ValueError as exc:
        print(f"{prog}: error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    try:
        code = func(args)
    except BrokenPipeError:  # stdout closed early (``| head``): stop quietly
        with contextlib.suppress(OSError, ValueError):
            os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 141
    except (CSTError, OSError) as exc:
        print(f"{prog}: error: {one_line(exc)}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        print(f"{prog}: interrupted", file=sys.stderr)
        return 130
    return 0 if code is None else int(code)


def add_robot_experiment_options(parser: argparse.ArgumentParser, *, demos: int, demos_help: str,
                                 seed_help: str, replay_trials: int, replay_help: str,
                                 render_help: str) -> None:
    """The options every simulated-robot experiment command shares (``red-room``, ``corridor``).

    ``--demos``, ``--seed``, ``--out``, ``--replay-trials``, ``--render`` and ``--quiet``; the
    defaults and help texts are the command's own.
    """
    parser.add_argument("--demos", type=int, default=demos, help=demos_help)
    parser.add_argument("--seed", type=int, default=0, help=seed_help)
    parser.add_argument("--out", default="out", help="output directory (default out/)")
    parser.add_argument("--replay-trials", type=int, default=replay_trials, help=replay_help)
    parser.add_argument("--render", action="store_true", help=render_help)
    parser.add_argument("--quiet", action="store_true", help="no progress on stderr")


def run_robot_experiment(run: Callable[..., dict], args: argparse.Namespace, **extra) -> dict:
    """Check the options of :func:`add_robot_experiment_options` and call the domain's ``run``
    (``extra``: the command's own keyword arguments, passed through).

    Raises:
        ConfigError: ``--demos < 1``, ``--seed < 0`` or ``--replay-trials < 0``, naming the
            option.
    """
    from cst_bayes.errors import ConfigError

    if args.demos < 1:
        raise ConfigError(f"--demos must be >= 1, got {args.demos}")
    if args.seed < 0:
        raise ConfigError(f"--seed must be >= 0, got {args.seed}")
    if args.replay_trials < 0:
        raise ConfigError(f"--replay-trials must be >= 0 (0 skips the replay), "
                          f"got {args.replay_trials}")

    def say(msg: str) -> None:
        print(msg, file=sys.stderr, flush=True)

    return run(args.out, n_demos=args.demos, seed=args.seed, render=args.render,
               progress=None if args.quiet else say, replay_trials=args.replay_trials, **extra)
