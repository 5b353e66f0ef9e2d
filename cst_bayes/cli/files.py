"""Inputs and outputs of the one-document commands (``segment``, ``tree``).

* :func:`demonstration_path` refuses a directory or a glob pattern, pointing at the command
  that reads many demonstrations, before any work.
* :func:`check_out` and :func:`check_plot` validate ``--out`` and ``--plot`` before any work.
* :func:`write_document` writes the result (atomically, or on stdout for ``--out -``);
  :func:`draw_figure` then draws the figure. A figure that fails never costs the result: it is
  reported as ``cst-bayes: error: plot: ...; OUT.json was written`` and the command exits
  with status 1 (:data:`~cst_bayes.cli.guard.EXIT_PARTIAL`).
"""

from __future__ import annotations

import glob
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

from cst_bayes.cli.guard import EXIT_PARTIAL, PROG
from cst_bayes.cli.options import STDOUT
from cst_bayes.errors import ConfigError, CSTError, one_line

__all__ = ["check_out", "check_plot", "demonstration_path", "draw_figure", "write_document"]


def demonstration_path(text: str, hint: str) -> str:
    """``text`` when it may name one demonstration file; a directory or an unmatched glob
    pattern is refused with ``hint`` (what to run instead).

    Raises:
        ConfigError: ``'DIR' is a directory: HINT`` (or ``is a glob pattern``).
    """
    path = Path(text)
    if path.is_dir():
        raise ConfigError(f"{text!r} is a directory: {hint}")
    if not path.exists() and glob.has_magic(text):
        raise ConfigError(f"{text!r} is a glob pattern: {hint}")
    return text


def check_out(text: str) -> Path | None:
    """The ``--out`` file of a JSON document, validated before any work; None for ``-``."""
    from cst_bayes.output import check_output_path

    return None if text == STDOUT else check_output_path(text, (".json",))


def check_plot(text: str | None) -> Path | None:
    """The ``--plot`` file, validated before any work (its directory, its suffix)."""
    from cst_bayes.output import PLOT_SUFFIXES, check_output_path

    return None if text is None else check_output_path(text, PLOT_SUFFIXES)


def write_document(out: Path | None, text: str) -> str:
    """Write the result: atomically to ``out``, or on stdout when ``out`` is None.

    Returns:
        What was done, for a later message: ``OUT.json was written`` or ``the result was
        printed on stdout``.
    """
    from cst_bayes.output import atomic_write

    if out is None:
        print(text, flush=True)
        return "the result was printed on stdout"
    atomic_write(out, text)
    return f"{out} was written"


def draw_figure(plot: Path, draw: Callable[[], Any], dpi: int, kept: str) -> int:
    """Draw the figure with ``draw()`` and write it to ``plot``; a failure is one line on
    stderr ending with what was kept (``kept``, from :func:`write_document`).

    Returns:
        0, or :data:`~cst_bayes.cli.guard.EXIT_PARTIAL` when the figure failed.
    """
    from cst_bayes.output import atomic_write, figure_bytes

    try:
        import matplotlib

        matplotlib.use("Agg")  # a file, never a window
        atomic_write(plot, figure_bytes(draw(), plot, dpi=dpi))
    except Exception as exc:  # noqa: BLE001 - whatever fails, the result is already kept
        why = one_line(exc).removeprefix("plot: ")
        if not isinstance(exc, CSTError | OSError):
            why = f"{type(exc).__name__}: {why}"
        print(f"{PROG}: error: plot: {why}; {kept}", file=sys.stderr)
        return EXIT_PARTIAL
    return 0
