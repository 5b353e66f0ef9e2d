"""The ``cst-bayes`` command line: one module per subcommand, found through entry points.

Usage::

    cst-bayes segment DEMO --config CFG.toml [--method online|exact] [--out OUT.json|-] ...
    cst-bayes tree DEMO [DEMO ...] --config CFG.toml --out TREE.json|- ...
    cst-bayes segment-many DEMO... --config CFG.toml --out DIR [--jobs N] ...
    cst-bayes red-room [--seed S] [--demos N] [--out DIR] ...
    cst-bayes [--cache-dir DIR | --no-cache] COMMAND ...
    cst-bayes --version

Every subcommand speaks one vocabulary (:mod:`.options`): ``--out`` is the output (a file for
one-document commands, ``-`` meaning stdout; a directory for the others), ``--jobs N`` the
number of processes, ``--seed`` and ``--quiet`` wherever they apply; progress and notes go to
stderr, the result or the final summary to stdout. Every ``--help`` ends with examples.

Compiled code is kept in JAX's persistent compilation cache
(:mod:`cst_bayes.runtime.compile_cache`):
``--cache-dir`` moves it, ``--no-cache`` turns it off (or ``CST_BAYES_CACHE_DIR=DIR|off``).

Every subcommand is an entry of the ``cst_bayes.commands`` entry-point group: a
``register(subparsers)`` function that adds its parser and sets ``func`` (``handler(args) ->
int | None``) as a default. The built-ins (:mod:`.segment`, :mod:`.tree`, :mod:`.red_room`)
register exactly as a third-party package's command would. Registering must be cheap and quiet:
heavy imports (the simulator, matplotlib) belong inside the handler. A banner a C extension
prints on import is kept off stdout anyway, so JSON written there stays clean.

Bad input exits with status 2 and one line on stderr (:mod:`.guard`), nothing written;
outputs are written atomically (:mod:`cst_bayes.output`). Status 1 means part of the work was
kept: a figure failed after its result was written (:mod:`.files`), some demonstrations of
``segment-many`` failed, a plugin failed a ``check-plugin`` property.
``python -m cst_bayes.cli.demo`` is the ``./run demo`` entry (:mod:`.demo`).
"""

from __future__ import annotations

import contextlib
import importlib
import os
import sys
from collections.abc import Callable, Sequence

from cst_bayes import plugins
from cst_bayes.cli.guard import EXIT_BAD_INPUT, PROG, ArgumentParser, run_guarded
from cst_bayes.errors import PluginError

__all__ = ["PROG", "build_parser", "main"]


@contextlib.contextmanager
def _silenced_stdout_fd():
    """Send file descriptor 1 to /dev/null: C extensions (pybullet) print banners on import,
    which would corrupt JSON written to stdout."""
    try:
        sys.stdout.flush()
        saved, devnull = os.dup(1), os.open(os.devnull, os.O_WRONLY)
    except (OSError, ValueError):
        yield
        return
    os.dup2(devnull, 1)
    try:
        yield
    finally:
        with contextlib.suppress(Exception):
            import ctypes

            ctypes.CDLL(None).fflush(None)  # flush C stdio while it still points at /dev/null
        os.dup2(saved, 1)
        os.close(saved)
        os.close(devnull)


def _registrars() -> list[Callable]:
    """The ``register`` function of every installed command, in name order."""
    out = []
    with _silenced_stdout_fd():
        for name in plugins.names(plugins.COMMANDS):
            out.append(plugins.load(plugins.COMMANDS, name, error=PluginError))
    return out


EXAMPLES = [
    ("segment a demonstration; the chain as JSON on stdout",
     "cst-bayes segment notebooks/data/nile.csv --config notebooks/data/nile.toml"),
    ("merge two demonstrations into skill trees",
     "cst-bayes tree notebooks/data/pinball_demo0.csv notebooks/data/pinball_demo1.csv "
     "--config notebooks/data/pinball.toml --out tree.json"),
    ("a subcommand's options and examples", "cst-bayes tree --help"),
]


def version() -> str:
    """``cst-bayes X.Y.Z``: the installed package's version (``cst_bayes.__version__``)."""
    # looked up by name: the CLI, like every module, never imports the package facade itself
    return f"{PROG} {importlib.import_module('cst_bayes').__version__}"


def build_parser() -> ArgumentParser:
    """The ``cst-bayes`` parser with every installed subcommand registered."""
    import argparse

    from cst_bayes.cli.options import examples_epilog

    parser = ArgumentParser(prog=PROG, description="Constructing Skill Trees (Konidaris et al. "
                                                   "2012): segment demonstrations into skill "
                                                   "chains and trees.",
                            epilog=examples_epilog(EXAMPLES),
                            formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--version", action="version", version=version())
    cache = parser.add_mutually_exclusive_group()
    cache.add_argument("--cache-dir", metavar="DIR",
                       help="JAX's persistent compilation cache (default: $CST_BAYES_CACHE_DIR, "
                            "else the per-user cache directory, e.g. ~/.cache/cst_bayes/jax)")
    cache.add_argument("--no-cache", action="store_true",
                       help="do not read or write the persistent compilation cache")
    subparsers = parser.add_subparsers(dest="command", metavar="COMMAND",
                                       parser_class=ArgumentParser)
    for register in _registrars():
        register(subparsers)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``cst-bayes`` console script; returns the exit status."""
    try:
        parser = build_parser()
    except PluginError as exc:  # a broken third-party command: say which, do not crash
        print(f"{PROG}: error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:  # --help, or a usage error already reported on one line
        return exc.code if isinstance(exc.code, int) else EXIT_BAD_INPUT
    if getattr(args, "func", None) is None:
        parser.print_help(sys.stderr)
        return EXIT_BAD_INPUT
    for note in getattr(args, "deprecated_options", []):
        print(f"{PROG}: note: {note}", file=sys.stderr)
    from cst_bayes.runtime import compile_cache

    compile_cache.configure(False if args.no_cache else args.cache_dir)
    return run_guarded(args.func, args)
