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

__all__ = ["EXIT_BAD_INPUT", "EXIT_PARTIAL", "PROG", "ArgumentParser", "one_line",
           "run_guarded", "run_robot_experiment", "stderr_say"]

PROG = "cst-bayes"
EXIT_BAD_INPUT = 2
"""Bad input: one line on stderr, nothing written."""
EXIT_PARTIAL = 1
"""Part of the work failed and the rest was kept: a figure after its result was written, some
demonstrations of ``segment-many``, a plugin property that ``check-plugin`` found broken."""


class ArgumentParser(argparse.ArgumentParser):
    """An ArgumentParser whose usage errors are one line on stderr, exit status 2, and which
    accepts renamed options under their old names.

    ``renamed`` maps an old option (``--out-dir``) to its new name (``--out``); the old name is
    rewritten before parsing, so it is hidden from ``--help`` and honours ``required``, and a
    deprecation note for each use is collected in the namespace's ``deprecated_options`` (the
    command prints them on stderr). Keeping the old names for a while lets scripts written
    against them run on, and tells their authors what to change.
    """

    def __init__(self, *args, **kwargs) -> None:
        super().__init__(*args, **kwargs)
        self.renamed: dict[str, str] = {}

    def error(self, message: str):  # noqa: D401 - argparse's signature
        self.exit(EXIT_BAD_INPUT, f"{self.prog}: error: {message} (see --help)\n")

    def parse_known_args(self, args=None, namespace=None):
        args = list(sys.argv[1:] if args is None else args)
        notes = []
        for i, arg in enumerate(args):
            if arg == "--":
                break
            old, eq, value = arg.partition("=")
            if old in self.renamed:
                new = self.renamed[old]
                args[i] = new + eq + value
                notes.append(f"{old} is deprecated and will be removed: use {new}")
        namespace, extra = super().parse_known_args(args, namespace)
        namespace.deprecated_options = getattr(namespace, "deprecated_options", []) + notes
        return namespace, extra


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


def stderr_say(quiet: bool) -> Callable[[str], None] | None:
    """A progress callback printing each message as a line on stderr; None when ``quiet``."""
    if quiet:
        return None

    def say(msg: str) -> None:
        print(msg, file=sys.stderr, flush=True)

    return say


def run_robot_experiment(run: Callable[..., dict], args: argparse.Namespace, **extra) -> dict:
    """Call the domain's ``run`` with the options of
    :func:`~cst_bayes.cli.options.add_robot_experiment` (``extra``: the command's own
    keyword arguments, passed through); progress goes to stderr unless ``--quiet``."""
    return run(args.out, n_demos=args.demos, seed=args.seed, render=args.render,
               progress=stderr_say(args.quiet), replay_trials=args.replay_trials, **extra)
