"""Reference pages from the code itself, as sections of MyST Markdown (no Sphinx import here).

Each function turns one source of truth into a list of :class:`Section` (a title, a label,
a Markdown body and subsections), which the directives of :mod:`cst_docs` turn into the page:

* :func:`config_sections`: the configuration schema, ``cst_bayes.config.config_keys()``;
* :func:`cli_sections`: an :class:`argparse.ArgumentParser` and every subparser below it;
* :func:`schema_sections`: a JSON Schema (draft 2020-12) document;
* :func:`api_rst`: autodoc directives (reStructuredText) for the names of ``cst_bayes.__all__``.

Free text from the code (descriptions, help strings) goes through :func:`inline`, which keeps
backtick spans as code and escapes everything else, so no markup-like character in a help
string can change the page or break the build.
"""

from __future__ import annotations

import argparse
import dataclasses
import re
from collections.abc import Mapping, Sequence
from typing import Any

__all__ = ["Section", "inline", "label", "key_label", "config_sections", "cli_sections",
           "schema_sections",
           "api_rst", "TABLE_TITLES"]

TABLE_TITLES = {"cst": "[cst]", "columns": "[columns]", "abstraction": "[[abstraction]]",
                "merge": "[merge]"}
"""How each configuration table is written in TOML (its section title)."""

_CODE = re.compile(r"``(.+?)``|`([^`]+)`")
_PUNCT = re.compile(r"([!-/:-@\[-`{-~])")  # every ASCII punctuation character


@dataclasses.dataclass
class Section:
    """One section of a generated page.

    Attributes:
        title: plain text (no markup).
        label: the cross-reference label (``{ref}`label```), unique in the project.
        body: MyST Markdown shown under the title, before the subsections.
        children: the subsections.
    """

    title: str
    label: str
    body: str = ""
    children: list[Section] = dataclasses.field(default_factory=list)

    def walk(self):
        """This section and every section below it, depth first."""
        yield self
        for child in self.children:
            yield from child.walk()


def code(text: str) -> str:
    """``text`` as one Markdown code span (a longer fence when it holds backticks)."""
    text = str(text)
    fence = "``" if "`" in text else "`"
    pad = " " if text.startswith("`") or text.endswith("`") else ""
    return f"{fence}{pad}{text}{pad}{fence}"


def inline(text: str) -> str:
    """``text`` as Markdown inline text, on one line: backtick spans stay code, every other
    ASCII punctuation character is escaped.

    >>> inline("set `delta` > 0, e.g. *1e-4*")
    'set `delta` \\\\> 0\\\\, e\\\\.g\\\\. \\\\*1e\\\\-4\\\\*'
    """
    text = " ".join(str(text).split())
    out, pos = [], 0
    for m in _CODE.finditer(text):
        out.append(_PUNCT.sub(r"\\\1", text[pos:m.start()]))
        span = (m.group(1) or m.group(2)).strip()
        out.append(code(span) if span else "")
        pos = m.end()
    out.append(_PUNCT.sub(r"\\\1", text[pos:]))
    return "".join(out)


def label(*parts: str) -> str:
    """A cross-reference label from words: ``label("cli", "red-room")`` is ``cli-red-room``."""
    return "-".join(re.sub(r"[^a-z0-9]+", "-", p.lower()).strip("-") for p in parts if p)


def _fenced(text: str, language: str = "text") -> str:
    fence = "````" if "```" in text else "```"
    return f"{fence}{language}\n{text.rstrip()}\n{fence}\n"


# -- configuration ------------------------------------------------------------------------------
def key_label(key: Any) -> str:
    """The label of a configuration key: ``config-cst-seed`` for the engine's,
    ``config-cst-bayes-linear-delta`` for a plugin's (owner ``model bayes_linear``)."""
    owner = "" if key.owner == "engine" else key.owner.partition(" ")[2] or key.owner
    return label("config", key.table, owner, key.name)


def _key_entry(table: str, key: Any) -> str:
    facts = [(name, value) for name, value in
             (("Type", key.type), ("Default", key.default), ("Valid values", key.valid)) if value]
    facts_text = "; ".join(f"*{name}:* {inline(value)}" for name, value in facts)
    description = inline(key.description) or "(no description)"
    return (f"({key_label(key)})=\n{code(key.name)}\n"
            f": {description}\n\n  {facts_text}\n")


def config_sections(keys: Sequence[Any]) -> list[Section]:
    """One section per table (in TOML order), the engine's keys first, then one subsection per
    plugin that owns keys of the table.

    Args:
        keys: ``ConfigKey`` records (attributes ``table``, ``name``, ``type``, ``default``,
            ``description``, ``valid``, ``owner``), in the schema's order.
    """
    tables: dict[str, dict[str, list[Any]]] = {}
    for key in keys:
        tables.setdefault(key.table, {}).setdefault(key.owner, []).append(key)
    known = list(TABLE_TITLES)
    out = []
    for table in sorted(tables, key=lambda t: known.index(t) if t in known else len(known)):
        owners = tables[table]
        section = Section(TABLE_TITLES.get(table, f"[{table}]"), label("config", table))
        engine = owners.get("engine", [])
        section.body = "\n".join(_key_entry(table, k) for k in engine)
        for owner, owned in owners.items():
            if owner == "engine":
                continue
            kind, _, name = owner.partition(" ")
            intro = (f"Read and validated by the {inline(kind)} plugin {code(name or kind)}, "
                     f"not by the engine.\n\n")
            section.children.append(Section(
                f"Keys of the {kind} {name}".strip(), label("config", table, owner),
                intro + "\n".join(_key_entry(table, k) for k in owned)))
        out.append(section)
    return out


# -- command line -------------------------------------------------------------------------------
def _formatter(parser: argparse.ArgumentParser, width: int) -> argparse.HelpFormatter:
    try:
        return parser.formatter_class(prog=parser.prog, width=width)
    except TypeError:  # a formatter class without the width argument
        return parser._get_formatter()


def _usage(parser: argparse.ArgumentParser, width: int) -> str:
    formatter = _formatter(parser, width)
    formatter.add_usage(parser.usage, parser._actions, parser._mutually_exclusive_groups)
    return formatter.format_help().strip()


def _invocation(action: argparse.Action, formatter: argparse.HelpFormatter) -> str:
    if not action.option_strings:
        return formatter._metavar_formatter(action, action.dest)(1)[0]
    if action.nargs == 0:
        return ", ".join(action.option_strings)
    args = formatter._format_args(action, action.dest.upper())
    return ", ".join(f"{opt} {args}" for opt in action.option_strings)


def _subcommands(parser: argparse.ArgumentParser) -> list[tuple[str, str, argparse.ArgumentParser]]:
    """``(name, one-line help, parser)`` of each subcommand, in registration order."""
    out = []
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            helps = {a.dest: a.help or "" for a in action._choices_actions}
            seen: set[int] = set()
            for name, sub in action.choices.items():
                if id(sub) not in seen:
                    seen.add(id(sub))
                    out.append((name, helps.get(name, ""), sub))
    return out


def _options(parser: argparse.ArgumentParser, width: int) -> str:
    formatter = _formatter(parser, width)
    parts: list[str] = []
    for group in parser._action_groups:
        actions = [a for a in group._group_actions if a.help is not argparse.SUPPRESS
                   and not isinstance(a, argparse._SubParsersAction | argparse._HelpAction)]
        if not actions:
            continue
        parts.append(f"**{inline((group.title or 'options').capitalize())}**\n")
        for action in actions:
            text = inline(formatter._expand_help(action)) if action.help else "(no help)"
            if action.required and action.option_strings:
                text += " (required)"
            parts.append(f"{code(_invocation(action, formatter))}\n: {text}\n")
    return "\n".join(parts)


def cli_sections(parser: argparse.ArgumentParser, width: int = 88) -> list[Section]:
    """The parser and every subparser below it (depth first): usage, description, options
    (``--help`` aside), the list of subcommands and the epilog (verbatim, as a code block).

    Args:
        parser: the top-level parser.
        width: the column width usage lines are wrapped to.
    """
    def build(p: argparse.ArgumentParser, summary: str) -> Section:
        words = p.prog.split()[1:]
        body = []
        description = p.description or summary
        if description:
            body.append(inline(description) + "\n")
        body.append(_fenced(_usage(p, width)))
        body.append(_options(p, width))
        subs = _subcommands(p)
        if subs:
            body.append(f"**{'Commands' if not words else 'Subcommands'}**\n")
            for name, help_text, sub in subs:
                target = label("cli", *sub.prog.split()[1:])
                body.append(f"{{ref}}`{p.prog} {name} <{target}>`\n: "
                            f"{inline(help_text) or '(no help)'}\n")
        if p.epilog:
            body.append(_fenced(p.epilog))
        section = Section(p.prog, label("cli", *words) if words else "cli", "\n".join(body))
        section.children = [build(sub, help_text) for _, help_text, sub in subs]
        return section

    return [build(parser, "")]


# -- JSON schemas -------------------------------------------------------------------------------
def _schema_type(node: Mapping[str, Any], prefix: str) -> str:
    """A property's type in words, with links to the ``$defs`` it refers to."""
    if "$ref" in node:
        name = node["$ref"].rsplit("/", 1)[-1]
        return f"{{ref}}`{name} <{label(prefix, name)}>`"
    if "const" in node:
        return code(_json(node["const"]))
    if "enum" in node:
        return "one of " + ", ".join(code(_json(v)) for v in node["enum"])
    for key in ("anyOf", "oneOf"):
        if key in node:
            return " or ".join(_schema_type(n, prefix) for n in node[key])
    kind = node.get("type", "any value")
    if isinstance(kind, list):
        return " or ".join(_schema_type({**node, "type": k}, prefix) for k in kind)
    if kind == "array" and "items" in node:
        return f"array of {_schema_type(node['items'], prefix)}"
    if kind == "object" and isinstance(node.get("additionalProperties"), Mapping) \
            and not node.get("properties"):
        return f"object of {_schema_type(node['additionalProperties'], prefix)}"
    if kind == "object" and "patternProperties" in node and not node.get("properties"):
        (pattern, sub), = node["patternProperties"].items()
        return f"object (keys {code(pattern)}) of {_schema_type(sub, prefix)}"
    bounds = [f"{sym} {node[k]}" for k, sym in (("minimum", "≥"), ("exclusiveMinimum", ">"),
                                                 ("maximum", "≤"), ("minLength", "length ≥"),
                                                 ("minItems", "items ≥"))
              if k in node]
    return kind + (f" ({', '.join(bounds)})" if bounds else "")


def _json(value: Any) -> str:
    import json

    return json.dumps(value)


def _cell(text: str) -> str:
    return text.replace("|", "\\|")


def _properties(node: Mapping[str, Any], prefix: str) -> str:
    props = node.get("properties", {})
    if not props:
        return ""
    required = set(node.get("required", ()))
    rows = ["| Property | Type | Required | Meaning |", "|---|---|---|---|"]
    for name, sub in props.items():
        rows.append("| " + " | ".join(_cell(c) for c in (
            code(name), _schema_type(sub, prefix), "yes" if name in required else "no",
            inline(sub.get("description", "")) or "(no description)")) + " |")
    extra = node.get("additionalProperties", True)
    if extra is False:
        tail = "No other property is allowed."
    elif isinstance(extra, Mapping):
        tail = f"Any other property holds {_schema_type(extra, prefix)}."
    else:
        tail = "Other properties are allowed."
    return "\n".join(rows) + "\n\n" + tail + "\n"


def schema_sections(schema: Mapping[str, Any], prefix: str,
                    source: str | None = None) -> list[Section]:
    """A JSON Schema as a section (the top-level object) with one subsection per ``$defs``
    entry.

    Args:
        schema: the parsed schema document.
        prefix: label prefix, unique per schema in the project (e.g. ``"json-chain"``).
        source: the schema file's path relative to the page, for a download link.
    """
    body = []
    if schema.get("description"):
        body.append(inline(schema["description"]) + "\n")
    if source:
        name = source.rsplit("/", 1)[-1]
        body.append(f"Schema file: {{download}}`{name} <{source}>`, "
                    f"`$id` {code(schema.get('$id', ''))}.\n")
    body.append(_properties(schema, prefix))
    top = Section(schema.get("title", prefix), label(prefix), "\n".join(body))
    for name, sub in schema.get("$defs", {}).items():
        parts = []
        if sub.get("description"):
            parts.append(inline(sub["description"]) + "\n")
        if not sub.get("properties"):
            bare = {k: v for k, v in sub.items() if k != "description"}
            parts.append(f"Type: {_schema_type(bare, prefix)}.\n")
        parts.append(_properties(sub, prefix))
        top.children.append(Section(name, label(prefix, name), "\n".join(parts)))
    return [top]


# -- API ----------------------------------------------------------------------------------------
def api_rst(groups: Sequence[tuple[str, Sequence[tuple[str, str]]]], facade: str = "cst_bayes",
            char: str = "=") -> str:
    """reStructuredText: one section per defining module, an autodoc directive per name.

    Args:
        groups: ``(module, [(kind, name), ...])`` in page order; ``kind`` is an autodoc
            directive suffix (``class``, ``function``, ``exception``, ``data``).
        facade: the package that re-exports the names.
        char: the RST underline of the module sections.
    """
    lines: list[str] = []
    for module, names in groups:
        title = f"``{module}``"
        lines += [title, char * len(title), ""]
        listed = ", ".join(f"``{name}``" for _, name in names)
        lines += [f"Importable from ``{facade}``: {listed}.", ""]
        for kind, name in names:
            lines += [f".. auto{kind}:: {module}.{name}", ""]
    return "\n".join(lines)
