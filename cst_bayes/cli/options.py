"""The options the ``cst-bayes`` subcommands share, declared once, each with its help text.

One vocabulary across every subcommand:

* ``--out PATH`` is where the command's output goes: a file for the commands that write one
  document (``segment``, ``tree``; ``-`` is stdout), a directory for those that write several
  (``segment-many``, ``red-room``, ``corridor``, ``pinball trees|learn|combine``).
* ``--jobs N`` is how many processes work at once.
* ``--seed S`` seeds whatever is random in the command; ``--quiet`` prints nothing on success
  (errors still print, one line on stderr).
* Progress and notes go to stderr; stdout holds the result document (``--out -``) or the final
  summary.

:func:`add_command` adds a subcommand with an ``Examples:`` epilog; the ``add_*`` functions add
one option (or one shared group of options) each. Renamed options (``segment-many --out-dir``
and ``--workers``) still parse under their old names (:func:`add_renamed`), with a one-line
deprecation note on stderr.
"""

from __future__ import annotations

import argparse
import textwrap
from collections.abc import Callable, Sequence

__all__ = ["STDOUT", "add_command", "add_config", "add_detector_options", "add_jobs",
           "add_method", "add_out_dir", "add_out_file", "add_plot", "add_quiet", "add_renamed",
           "add_robot_experiment", "add_seed", "examples_epilog", "int_in"]

STDOUT = "-"
"""``--out -``: the document goes to stdout."""

DESCRIPTION_WIDTH = 92
"""The column a ``--help`` description and its examples are wrapped at."""

CONTINUED = " \\\n      "
"""How a long example command continues on the next line (as a shell reads it)."""


def int_in(low: int, high: int | None = None, hint: str = "") -> Callable[[str], int]:
    """An argparse ``type`` for whole numbers from ``low`` to ``high`` (no upper bound when
    None); a bad value is a one-line usage error naming the option, e.g. ``argument --seed:
    must be >= 0, got -1``.

    Args:
        low: the smallest value accepted.
        high: the largest, or None.
        hint: words added to the message (``"0 skips the replay"``).

    >>> int_in(1, 2)("2")
    2
    >>> int_in(0, hint="0 skips")("-1")
    Traceback (most recent call last):
    ...
    argparse.ArgumentTypeError: must be >= 0 (0 skips), got -1
    """
    bound = f">= {low}" if high is None else f"{low} to {high}"
    extra = f" ({hint})" if hint else ""

    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(
                f"must be a whole number {bound}{extra}, got {text!r}") from None
        if value < low or (high is not None and value > high):
            raise argparse.ArgumentTypeError(f"must be {bound}{extra}, got {value}")
        return value

    parse.__name__ = f"whole number {bound}"  # argparse names the type in some messages
    return parse


def examples_epilog(examples: Sequence[tuple[str, str]]) -> str:
    """The ``Examples:`` block of a ``--help``: each ``(what it does, command line)`` pair as a
    comment line over the command (none for an empty description), indented; a long command
    is continued on the next lines with ``\\``, as a shell reads it.

    >>> print(examples_epilog([("print the version", "cst-bayes --version")]))
    Examples:
      # print the version
      cst-bayes --version
    """
    lines = ["Examples:"]
    for what, command in examples:
        wrapped = textwrap.wrap(command, DESCRIPTION_WIDTH - 4, break_long_words=False,
                                break_on_hyphens=False)
        lines += ([f"  # {what}"] if what else []) + ["  " + CONTINUED.join(wrapped)]
    return "\n".join(lines)


def wrap(text: str) -> str:
    """``text`` wrapped paragraph by paragraph (blank lines separate them)."""
    return "\n\n".join(textwrap.fill(" ".join(p.split()), DESCRIPTION_WIDTH)
                       for p in text.split("\n\n"))


def add_command(subparsers, name: str, *, help: str, description: str,
                examples: Sequence[tuple[str, str]]) -> argparse.ArgumentParser:
    """Add the subcommand ``name`` with its ``Examples:`` epilog.

    Args:
        subparsers: what ``add_subparsers`` returned.
        name: the subcommand (``segment``).
        help: its line in the parent's command list.
        description: the text under the usage line (wrapped; blank lines separate
            paragraphs).
        examples: ``(what it does, command line)`` pairs, commands that run as written.

    Returns:
        The new parser.
    """
    return subparsers.add_parser(name, help=help, description=wrap(description),
                                 epilog=examples_epilog(examples),
                                 formatter_class=argparse.RawDescriptionHelpFormatter)


def add_config(parser: argparse.ArgumentParser) -> None:
    """``--config CFG.toml``, required."""
    parser.add_argument("--config", required=True, metavar="CFG.toml",
                        help="the TOML configuration")


def add_method(parser: argparse.ArgumentParser) -> None:
    """``--method online|exact``."""
    parser.add_argument("--method", choices=("online", "exact"), default="online",
                        help="online particle filter (Figure 4, the default) or exact offline "
                             "Viterbi")


def add_seed(parser: argparse.ArgumentParser, help: str, default: int | None = None) -> None:
    """``--seed S``, a whole number >= 0; ``help`` says what it seeds and its default."""
    parser.add_argument("--seed", type=int_in(0), default=default, metavar="S", help=help)


def add_quiet(parser: argparse.ArgumentParser,
              help: str = "print nothing on success (errors still print)") -> None:
    """``--quiet``."""
    parser.add_argument("--quiet", action="store_true", help=help)


def add_jobs(parser: argparse.ArgumentParser, help: str, most: int | None = None,
             target: argparse._ActionsContainer | None = None) -> None:
    """``--jobs N``: how many processes, a whole number from 1 (to ``most``); default None,
    the command's choice from the cores, which ``help`` states.

    Args:
        parser: the subcommand's parser.
        help: the help text.
        most: the largest value accepted, or None.
        target: a group of ``parser`` to add the option to (a mutually exclusive one), or
            None for the parser itself.
    """
    (target or parser).add_argument("--jobs", type=int_in(1, most), default=None, metavar="N",
                                    help=help)


def add_out_file(parser: argparse.ArgumentParser, metavar: str, what: str, *,
                 required: bool) -> None:
    """``--out FILE`` of a one-document command; ``-`` prints the document on stdout.

    Args:
        parser: the subcommand's parser.
        metavar: how the file is named in the help (``OUT.json``).
        what: what is written (``the chain as JSON``).
        required: whether it must be given; if not, the default is ``-``.
    """
    tail = "" if required else " (the default)"
    parser.add_argument("--out", required=required, default=None if required else STDOUT,
                        metavar=metavar,
                        help=f"write {what} to this file; '-' prints it on stdout{tail}")


def add_out_dir(parser: argparse.ArgumentParser, what: str, default: str | None = None) -> None:
    """``--out DIR`` of a command that writes several files; required without a ``default``.

    Args:
        parser: the subcommand's parser.
        what: what goes there.
        default: the directory when none is given, or None to require one.
    """
    where = f" (default {default}/)" if default is not None else ""
    parser.add_argument("--out", required=default is None, default=default, metavar="DIR",
                        help=f"the output directory: {what}{where}")


def add_plot(parser: argparse.ArgumentParser) -> None:
    """``--plot FIG``: a figure besides the result document, drawn after it is written."""
    parser.add_argument("--plot", metavar="FIG.png",
                        help="also draw the figure (.png, .pdf or .svg) once the result is "
                             "written; if drawing fails the result is kept and the exit "
                             "status is 1")


def add_detector_options(parser: argparse.ArgumentParser) -> None:
    """What every segmenting one-document command shares: ``--config``, ``--method``,
    ``--seed``, ``--plot`` and ``--quiet``."""
    add_config(parser)
    add_method(parser)
    add_seed(parser, "seed of the online detector (default: the config's [cst] seed)")
    add_plot(parser)
    add_quiet(parser, "no progress bar and no summary on success")


def add_robot_experiment(subparsers, name: str, *, help: str, description: str,
                         examples: Sequence[tuple[str, str]], demos: tuple[int, str],
                         replay: tuple[int, str], seeds: str,
                         world: str) -> argparse.ArgumentParser:
    """Add a simulated-robot experiment (``red-room``, ``corridor``) with the options they
    share: ``--demos``, ``--seed``, ``--out``, ``--replay-trials``, ``--render``, ``--quiet``.

    Args:
        subparsers: what ``add_subparsers`` returned.
        name: the subcommand.
        help: its line in the command list.
        description: its ``--help`` text.
        examples: as for :func:`add_command`.
        demos: the default number of demonstrations and what one is (``"teleoperated runs"``).
        replay: the default number of replays and what is replayed.
        seeds: what ``--seed`` seeds.
        world: what ``--render`` draws (``"room"``).

    Returns:
        The new parser.
    """
    p = add_command(subparsers, name, help=help, description=description, examples=examples)
    p.add_argument("--demos", type=int_in(1), default=demos[0], metavar="N",
                   help=f"{demos[1]} (default {demos[0]})")
    add_seed(p, f"seed of {seeds} (default 0)", default=0)
    add_out_dir(p, "summary.json, the tables, demonstrations and figures", default="out")
    p.add_argument("--replay-trials", type=int_in(0, hint="0 skips the replay"),
                   default=replay[0], metavar="N",
                   help=f"{replay[1]} (default {replay[0]}; 0 skips the replay)")
    p.add_argument("--render", action="store_true", help=f"also render the {world} "
                                                         "(TinyRenderer)")
    add_quiet(p, "no progress on stderr and no summary")
    return p


def add_renamed(parser: argparse.ArgumentParser, old: str, new: str) -> None:
    """Accept ``old`` as a deprecated spelling of ``new``, hidden from ``--help``; each use
    prints ``cst-bayes: note: OLD is deprecated and will be removed: use NEW`` on stderr.
    ``parser`` is a :class:`~cst_bayes.cli.guard.ArgumentParser`."""
    parser.renamed[old] = new
