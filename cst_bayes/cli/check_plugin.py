"""``cst-bayes check-plugin NAME``: run the conformance kit on an installed plugin.

The plugin is found by name in the ``cst_bayes.models`` or ``cst_bayes.abstractions``
entry-point group (``--kind`` picks one when both have the name) and built with
``from_config`` from its class's ``example_config`` (an abstraction's whole table, ``name`` and
``columns`` included), with each ``--option KEY=VALUE`` (a TOML value) replacing one key.
One line per property is printed (``PASS``/``FAIL``/``SKIP``, the numbers compared), then the
counts; with ``--quiet`` only the ``FAIL`` lines. The exit status is 1 if any property failed, 2
on bad input (an unknown plugin, a bad option).

Usage::

    cst-bayes check-plugin NAME [--kind model|abstraction] [--option KEY=VALUE ...] [--seed S]
                           [--quiet]
"""

from __future__ import annotations

import argparse
import tomllib

from cst_bayes import plugins
from cst_bayes.cli.guard import EXIT_PARTIAL
from cst_bayes.cli.options import add_command, add_quiet, add_seed
from cst_bayes.errors import ConfigError, PluginError

__all__ = ["register"]

EXAMPLES = [
    ("check a built-in abstraction plugin", "cst-bayes check-plugin fourier"),
    ("a model, with one option of its example config replaced, printing only failures",
     "cst-bayes check-plugin bayes_linear --kind model --option delta=0.01 --quiet"),
]

KINDS = {"model": plugins.MODELS, "abstraction": plugins.ABSTRACTIONS}


def _option(text: str) -> tuple[str, object]:
    key, sep, value = text.partition("=")
    if not sep or not key.strip():
        raise ConfigError(f"--option must be KEY=VALUE (a TOML value), got {text!r}")
    try:
        parsed = tomllib.loads(f"v = {value}")["v"]
    except tomllib.TOMLDecodeError:
        parsed = value  # a bare word is a string, as on most command lines
    return key.strip(), parsed


def _resolve(name: str, kind: str | None) -> str:
    if kind is not None:
        return kind
    found = [k for k, group in KINDS.items() if name in plugins.names(group)]
    if len(found) > 1:
        raise PluginError(f"{name!r} is both a model and an abstraction plugin; pass --kind")
    if not found:
        listed = {k: plugins.names(g) for k, g in KINDS.items()}
        raise PluginError(f"no model or abstraction plugin named {name!r}; installed: {listed}")
    return found[0]


def _build(name: str, kind: str, options: list[str]):
    from cst_bayes.abstraction import load_abstraction
    from cst_bayes.segment_model import load_model

    cls = load_model(name) if kind == "model" else load_abstraction(name)
    table = dict(getattr(cls, "example_config", {}) or {})
    table.update(_option(o) for o in options)
    if kind == "abstraction" and not {"name", "columns"} <= set(table):
        raise ConfigError(f"abstraction plugin {name!r} declares no example_config with 'name' "
                          "and 'columns'; give them: --option name=kit --option "
                          "'columns=[\"a\"]' (and its own options)")
    return cls.from_config(table)


def _check_plugin(args: argparse.Namespace) -> int:
    from cst_bayes.testing import run_checks

    kind = _resolve(args.name, args.kind)
    plugin = _build(args.name, kind, args.option or [])
    results = run_checks(plugin, rng=args.seed)
    failed = [r.name for r in results if r.status == "fail"]
    if args.quiet:
        for r in results:
            if r.status == "fail":
                print(r.line())
        return EXIT_PARTIAL if failed else 0
    print(f"{kind} plugin {args.name!r}: {plugin!r}")
    for r in results:
        print(r.line())
    counts = {s: sum(r.status == s for r in results) for s in ("pass", "fail", "skip")}
    print(f"{counts['pass']} passed, {counts['fail']} failed, {counts['skip']} skipped"
          + (f": {failed}" if failed else ""))
    return EXIT_PARTIAL if failed else 0


def register(subparsers) -> None:
    """Add the ``check-plugin`` subcommand (the ``cst_bayes.commands`` entry)."""
    p = add_command(
        subparsers, "check-plugin", help="run the conformance kit (cst_bayes.testing) on a plugin",
        description="""Check that an installed segment-model or abstraction plugin honours the
        contract the engine relies on: one line per property, exit status 1 if any fails, 2 on bad
        input.""",
        examples=EXAMPLES)
    p.add_argument("name", help="the plugin's entry-point name (e.g. bayes_linear, fourier)")
    p.add_argument("--kind", choices=sorted(KINDS), help="model or abstraction (default: "
                   "whichever group has the name)")
    p.add_argument("--option", action="append", metavar="KEY=VALUE",
                   help="replace one key of the plugin's example_config (a TOML value); "
                        "repeatable")
    add_seed(p, "seed of the kit's random data (default 0)", default=0)
    add_quiet(p, "print only the failed properties")
    p.set_defaults(func=_check_plugin)
