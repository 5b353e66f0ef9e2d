"""The ``cst-bayes`` command line: argparse subcommands, one error wrapper, atomic writes.

Usage::

    cst-bayes segment DEMO.csv --config CFG.toml [--method online|exact] [--out OUT.json]
                      [--plot OUT.png] [--seed S] [--quiet]

Every subcommand is a module-level ``register(subparsers)`` function that adds its parser and
sets ``func`` (``handler(args) -> int | None``) as a default. This module registers
``segment`` itself and then every module of :data:`EXTENSIONS` that is importable, so other
subcommands (``tree``, ``red-room``) live in their own modules and reuse :func:`atomic_write`
and :func:`run_guarded` from here.

Bad input (a missing or malformed file, an unknown key, abstraction or basis, a NaN in a used
column) exits with status 2 and one line on stderr naming the problem, never a traceback; a
failed run writes no output file (every output is written to a temporary file in the same
directory and renamed into place, after all of them have been computed).
"""

from __future__ import annotations

import argparse
import contextlib
import importlib
import importlib.util
import io
import os
import sys
import tempfile
from collections.abc import Callable, Sequence
from pathlib import Path

from cst_bayes.errors import ConfigError, CSTError

__all__ = ["EXTENSIONS", "PROG", "atomic_write", "build_parser", "check_output_path", "main",
           "register", "run_guarded"]

PROG = "cst-bayes"
EXTENSIONS = ("cst_bayes.tree_cli", "cst_bayes.red_room_cli")
"""Modules whose ``register(subparsers)`` adds a subcommand, when they are importable."""

EXIT_BAD_INPUT = 2
PROGRESS_MIN_STEPS = 1000
"""Demonstrations shorter than this get no progress bar."""


# -- shared helpers for every subcommand ----------------------------------------------------
class _Parser(argparse.ArgumentParser):
    """An ArgumentParser whose usage errors are one line on stderr, exit status 2."""

    def error(self, message: str):  # noqa: D401 - argparse's signature
        self.exit(EXIT_BAD_INPUT, f"{self.prog}: error: {message} (see --help)\n")


def _one_line(exc: BaseException) -> str:
    if isinstance(exc, OSError) and exc.strerror:
        where = exc.filename if exc.filename is not None else ""
        text = f"{where}: {exc.strerror}" if where else exc.strerror
    else:
        text = str(exc) or type(exc).__name__
    return " ".join(text.split())


def run_guarded(func: Callable[[argparse.Namespace], int | None], args: argparse.Namespace,
                prog: str = PROG) -> int:
    """Run a subcommand handler; bad input becomes one line on stderr and status 2.

    Catches :class:`~cst_bayes.errors.CSTError` (bad config, demonstration, plugin) and
    :class:`OSError` (missing or unwritable file). Anything else is a bug and propagates.
    """
    try:
        code = func(args)
    except BrokenPipeError:  # stdout closed early (``| head``): stop quietly
        with contextlib.suppress(OSError, ValueError):
            os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 141
    except (CSTError, OSError) as exc:
        print(f"{prog}: error: {_one_line(exc)}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        print(f"{prog}: interrupted", file=sys.stderr)
        return 130
    return 0 if code is None else int(code)


def check_output_path(path: str | Path, suffixes: Sequence[str] | None = None) -> Path:
    """Validate an output path before any work: its directory exists and the suffix is known.

    Raises:
        ConfigError: naming the path and the problem.
    """
    path = Path(path)
    parent = path.parent if str(path.parent) else Path(".")
    if not parent.is_dir():
        raise ConfigError(f"output {str(path)!r}: directory {str(parent)!r} does not exist")
    if path.is_dir():
        raise ConfigError(f"output {str(path)!r} is a directory; give a file name")
    if suffixes is not None and path.suffix.lower() not in suffixes:
        raise ConfigError(f"output {str(path)!r}: unsupported extension {path.suffix!r}; "
                          f"use one of {list(suffixes)}")
    return path


def atomic_write(path: str | Path, data: str | bytes) -> Path:
    """Write ``data`` to ``path`` atomically: a temporary file in the same directory, flushed
    to disk, then renamed over ``path`` (``os.replace``). On failure nothing is left behind.

    >>> import tempfile, pathlib
    >>> d = pathlib.Path(tempfile.mkdtemp())
    >>> atomic_write(d / "out.txt", "hello").read_text()
    'hello'
    >>> sorted(p.name for p in d.iterdir())
    ['out.txt']
    """
    path = Path(path)
    payload = data.encode() if isinstance(data, str) else bytes(data)
    fd, tmp = tempfile.mkstemp(dir=path.parent if str(path.parent) else ".",
                               prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(payload)
            fh.flush()
            os.fsync(fh.fileno())
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        raise
    return path


def progress_bar(total: int, desc: str, quiet: bool):
    """A tqdm bar on stderr for long inputs (None when quiet or short)."""
    if quiet or total < PROGRESS_MIN_STEPS:
        return None
    from tqdm import tqdm

    return tqdm(total=total, desc=desc, unit="step", file=sys.stderr, leave=False,
                dynamic_ncols=True)


# -- segment --------------------------------------------------------------------------------
_PLOT_SUFFIXES = (".png", ".pdf", ".svg")


def _segment(args: argparse.Namespace) -> int:
    from cst_bayes.config import CSTConfig
    from cst_bayes.segmentation import segment_demo

    out = check_output_path(args.out, (".json",)) if args.out else None
    plot = check_output_path(args.plot, _PLOT_SUFFIXES) if args.plot else None
    config = CSTConfig.from_toml(args.config)
    if args.seed is not None:
        config = config.replace(seed=args.seed)
    demo = config.load_demonstration(args.demo)
    library = config.build_library()
    library.validate(demo)

    bar = progress_bar(demo.num_steps, f"segment ({args.method})", args.quiet)
    try:
        chain = segment_demo(demo, config, method=args.method,
                             progress=None if bar is None else bar.update)
    finally:
        if bar is not None:
            bar.close()

    outputs: list[tuple[Path, bytes]] = []  # computed first, written last: all or nothing
    text = chain.to_json()
    if out is not None:
        outputs.append((out, text.encode()))
    if plot is not None:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        fig = chain.plot(demo, library)
        buf = io.BytesIO()
        fig.savefig(buf, format=plot.suffix.lstrip(".").lower(), dpi=120)
        plt.close(fig)
        outputs.append((plot, buf.getvalue()))
    for path, payload in outputs:
        atomic_write(path, payload)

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
    """Add the ``segment`` subcommand."""
    p = subparsers.add_parser(
        "segment", help="segment a demonstration into a skill chain",
        description="Segment a demonstration (CSV, one row per step) into a chain of skills "
                    "by MAP changepoint detection over the config's abstractions.")
    p.add_argument("demo", metavar="DEMO.csv", help="the demonstration (header row required)")
    p.add_argument("--config", required=True, metavar="CFG.toml", help="the TOML configuration")
    p.add_argument("--method", choices=("online", "exact"), default="online",
                   help="online particle filter (Figure 4, default) or exact offline Viterbi")
    p.add_argument("--out", metavar="OUT.json",
                   help="write the chain as JSON here (default: print it to stdout)")
    p.add_argument("--plot", metavar="OUT.png", help="write the chain plot (.png, .pdf, .svg)")
    p.add_argument("--seed", type=int, help="seed of the online detector (default: [cst] seed)")
    p.add_argument("--quiet", action="store_true", help="no progress bar and no summary")
    p.set_defaults(func=_segment)


# -- the front end --------------------------------------------------------------------------
def _module_exists(name: str) -> bool:
    """Whether ``name`` can be imported, without importing it (only its grandparents)."""
    parent, _, leaf = name.rpartition(".")
    if not parent:
        return importlib.util.find_spec(name) is not None
    try:
        spec = importlib.util.find_spec(parent)
    except ModuleNotFoundError:
        return False
    if spec is None or not spec.submodule_search_locations:
        return False
    return any((Path(d) / f"{leaf}.py").is_file() or (Path(d) / leaf / "__init__.py").is_file()
               for d in spec.submodule_search_locations)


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


def _extension_registrars() -> list[Callable]:
    out = []
    for name in EXTENSIONS:
        if not _module_exists(name):
            continue  # that subcommand is not installed
        with _silenced_stdout_fd():
            module = importlib.import_module(name)
        out.append(module.register)
    return out


def build_parser() -> argparse.ArgumentParser:
    """The ``cst-bayes`` parser with every available subcommand registered."""
    parser = _Parser(prog=PROG, description="Constructing Skill Trees (Konidaris et al. 2012): "
                                            "segment demonstrations into skill chains and trees.")
    subparsers = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    for reg in (register, *_extension_registrars()):
        reg(subparsers)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``cst-bayes`` console script; returns the exit status."""
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:  # --help, or a usage error already reported on one line
        return exc.code if isinstance(exc.code, int) else EXIT_BAD_INPUT
    if getattr(args, "func", None) is None:
        parser.print_help(sys.stderr)
        return EXIT_BAD_INPUT
    return run_guarded(args.func, args)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
