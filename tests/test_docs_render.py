"""The generators of the reference pages (``docs/_ext/cst_docs/render.py``), without Sphinx.

The renderers are pure functions from the code's own sources of truth (configuration keys,
argparse parsers, JSON schemas) to Markdown sections; ``./run docs`` turns those into pages.
Here they run on small stand-ins with every case the real sources have, and on the real
sources, so that a change to a parser or a schema that the pages cannot show fails here, in
the test suite, and not only in the documentation build.
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import sys
from importlib.resources import files
from pathlib import Path

import pytest

from cst_bayes.schema import ConfigKey

RENDER = Path(__file__).resolve().parents[1] / "docs" / "_ext" / "cst_docs" / "render.py"


@pytest.fixture(scope="module")
def render():
    spec = importlib.util.spec_from_file_location("cst_docs_render", RENDER)
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module  # dataclasses resolve annotations through sys.modules
    try:
        spec.loader.exec_module(module)
        yield module
    finally:
        del sys.modules[spec.name]


FakeKey = ConfigKey  # the real record type, filled with fake keys


FAKE_KEYS = [
    FakeKey("merge", "order", "integer", "5", "basis order of the merge statistics", ">= 0",
            "engine"),
    FakeKey("cst", "expected_length", "float", "150", "k, the expected segment length",
            ">= 1", "engine"),
    FakeKey("cst", "delta", "float", "1e-4", "precision of `w | sigma^2 ~ N(0, I)` *weak*",
            "> 0", "model bayes_linear"),
    FakeKey("cst", "delta", "float", "1e-4", "the same key of another model", "",
            "model mniw"),
    FakeKey("columns", "reward", "string", "reward", "the reward column", "", "engine"),
]


def test_inline_escapes_markup_and_keeps_code(render):
    text = render.inline("a *b* [c](d) `x_y` | $z$ <t> {ref}`e`\n  more")
    assert "`x_y`" in text and "\n" not in text
    for raw in ("*b*", "[c](d)", "$z$", "<t>", "{ref}"):
        assert raw not in text
    assert render.inline("``a`b``") == "``a`b``"


def test_config_sections_group_tables_and_owners(render):
    sections = render.config_sections(FAKE_KEYS)
    assert [s.title for s in sections] == ["[cst]", "[columns]", "[merge]"]
    cst = sections[0]
    assert "`expected_length`" in cst.body and "*Default:* 150" in cst.body
    assert [c.title for c in cst.children] == ["Keys of the model bayes_linear",
                                               "Keys of the model mniw"]
    labels = [s.label for s in cst.walk()]
    assert labels == ["config-cst", "config-cst-model-bayes-linear", "config-cst-model-mniw"]
    # a key of two owners gets two labels; the description's markup is escaped
    body = cst.children[0].body
    assert "(config-cst-bayes-linear-delta)=" in body and "\\*weak\\*" in body
    assert "(config-cst-mniw-delta)=" in cst.children[1].body
    assert "Valid values" not in cst.children[1].body  # no valid values given: none shown


def test_config_sections_of_the_real_schema(render):
    from cst_bayes.config import config_keys

    keys = config_keys()
    sections = render.config_sections(keys)
    assert [s.title for s in sections] == ["[cst]", "[columns]", "[[abstraction]]", "[merge]"]
    text = "\n".join(s.body for top in sections for s in top.walk())
    labels = [render.key_label(k) for k in keys]
    assert len(set(labels)) == len(labels)  # one target per key
    assert all(f"({lab})=" in text for lab in labels)


def _toy_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="tool", description="A tool.")
    parser.add_argument("--cache-dir", metavar="DIR", help="where the cache goes")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    run = sub.add_parser("run", help="run it", description="Run the *thing*.",
                         epilog="Examples:\n  tool run a.csv --out b.json\n",
                         formatter_class=argparse.RawDescriptionHelpFormatter)
    run.add_argument("demo", metavar="DEMO.csv", help="the input")
    run.add_argument("--out", required=True, metavar="OUT.json", help="the output")
    run.add_argument("--method", choices=("online", "exact"), default="online",
                     help="the detector (default %(default)s)")
    run.add_argument("--secret", help=argparse.SUPPRESS)
    group = sub.add_parser("group", help="nested commands")
    inner = group.add_subparsers(dest="inner", metavar="SUBCOMMAND")
    inner.add_parser("leaf", help="the leaf").add_argument("--quiet", action="store_true",
                                                           help="print nothing")
    return parser


def test_cli_sections_walk_every_subparser(render):
    (top,) = render.cli_sections(_toy_parser())
    assert [s.label for s in top.walk()] == ["cli", "cli-run", "cli-group", "cli-group-leaf"]
    assert [s.title for s in top.walk()] == ["tool", "tool run", "tool group", "tool group leaf"]
    assert "{ref}`tool run <cli-run>`" in top.body
    run = top.children[0]
    assert "usage: tool run" in run.body and "Run the \\*thing\\*\\." in run.body
    assert "`--out OUT.json`\n: the output (required)" in run.body
    assert "default online" in run.body  # %(default)s expanded
    assert "--secret" not in run.body and "--help" not in run.body
    # the epilog verbatim, in a code block
    assert "```text\nExamples:\n  tool run a.csv --out b.json\n```" in run.body
    assert "{ref}`tool group leaf <cli-group-leaf>`" in top.children[1].body


def test_cli_sections_of_the_real_parser(render):
    from cst_bayes.cli import build_parser

    (top,) = render.cli_sections(build_parser())
    titles = {s.title for s in top.walk()}
    assert {"cst-bayes segment", "cst-bayes tree", "cst-bayes pinball learn"} <= titles
    segment = next(s for s in top.walk() if s.title == "cst-bayes segment")
    assert "`--config CFG.toml`" in segment.body and "usage: cst-bayes segment" in segment.body


@pytest.mark.parametrize("name", ["chain", "forest"])
def test_schema_sections_cover_every_definition(render, name):
    schema = json.loads(files("cst_bayes").joinpath(f"schemas/{name}.schema.json").read_text())
    (top,) = render.schema_sections(schema, f"json-{name}", source=f"{name}.schema.json")
    assert [c.title for c in top.children] == list(schema["$defs"])
    text = "\n".join(s.body for s in top.walk())
    for node in [schema, *schema["$defs"].values()]:
        for prop in node.get("properties", {}):
            assert f"| `{prop}` |" in text
    for ref in schema["$defs"]:
        assert f"<json-{name}-{render.label(ref)}>" in text or ref == "segment"
    assert "No other property is allowed." in top.body
    assert "{download}`" in top.body


def test_schema_types_in_words(render):
    words = render._schema_type
    assert words({"type": ["integer", "null"]}, "p") == "integer or null"
    assert words({"type": "array", "items": {"$ref": "#/$defs/x"}}, "p") == \
        "array of {ref}`x <p-x>`"
    assert words({"type": "integer", "minimum": 0}, "p") == "integer (≥ 0)"
    assert words({"enum": ["a", None]}, "p") == 'one of `"a"`, `null`'


def test_api_rst_has_a_directive_per_name(render):
    text = render.api_rst([("pkg.mod", [("class", "A"), ("function", "f")])], facade="pkg")
    assert ".. autoclass:: pkg.mod.A" in text and ".. autofunction:: pkg.mod.f" in text
    assert "Importable from ``pkg``: ``A``, ``f``." in text
