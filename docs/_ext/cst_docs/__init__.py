"""Sphinx directives that generate the reference pages from the code.

=========================  ======================================================================
directive                  renders
=========================  ======================================================================
``cst-config-keys``        ``cst_bayes.config.config_keys()``: every TOML key, per table and owner
``cst-cli``                ``cst_bayes.cli.build_parser()`` and every subparser below it
``cst-json-schema PATH``   a JSON Schema file (PATH relative to the page); option ``:prefix:``
``cst-public-api``         autodoc of every name in ``cst_bayes.__all__``, from its defining module
=========================  ======================================================================

The first three parse their generated text as the page's own markup, MyST Markdown; the API
directive emits reStructuredText (autodoc's), so a MyST page calls it inside ``{eval-rst}``.
A reference written in a docstring to a public name, ``:class:`~cst_bayes.SkillChain```, is
resolved to the name's defining module (``cst_bayes.segmentation.chain.SkillChain``), where the
API page documents it.
"""

from __future__ import annotations

import importlib
import inspect
import json
from pathlib import Path
from typing import Any

from docutils import nodes
from docutils.parsers.rst import directives
from sphinx.application import Sphinx
from sphinx.util.docutils import SphinxDirective

from cst_docs import render

__all__ = ["setup"]

FACADE = "cst_bayes"


class _Generated(SphinxDirective):
    """A directive whose output is the :class:`~cst_docs.render.Section` list of
    :meth:`sections`, each body parsed as the host page's markup (MyST)."""

    has_content = False

    def sections(self) -> list[render.Section]:
        raise NotImplementedError

    def run(self) -> list[nodes.Node]:
        self.env.note_reread()  # generated from the code: re-read at every build
        try:
            sections = self.sections()
        except Exception as exc:  # the page says what failed, and -W fails the build
            raise self.error(f"{self.name}: {type(exc).__name__}: {exc}") from exc
        return [self._node(s) for s in sections]

    def _node(self, section: render.Section) -> nodes.section:
        """A section node, its label registered as an explicit target of the page."""
        node = nodes.section()
        node["names"].append(section.label)
        node += nodes.title(section.title, section.title)
        self.state.document.note_explicit_target(node, node)
        if section.body:
            node += self.parse_text_to_nodes(section.body)
        for child in section.children:
            node += self._node(child)
        return node


class ConfigKeys(_Generated):
    """Every configuration key, from ``cst_bayes.config.config_keys()``."""

    def sections(self) -> list[render.Section]:
        from cst_bayes.config import config_keys

        return render.config_sections(config_keys())


class CommandLine(_Generated):
    """The ``cst-bayes`` command line, from ``cst_bayes.cli.build_parser()``."""

    def sections(self) -> list[render.Section]:
        from cst_bayes.cli import build_parser

        return render.cli_sections(build_parser())


class JsonSchema(_Generated):
    """A JSON Schema file, from its own descriptions."""

    required_arguments = 1
    option_spec = {"prefix": directives.unchanged_required}

    def sections(self) -> list[render.Section]:
        rel, path = self.env.relfn2path(self.arguments[0], self.env.docname)
        self.env.note_dependency(rel)
        schema = json.loads(Path(path).read_text())
        prefix = self.options.get("prefix", "json-" + Path(path).name.split(".")[0])
        return render.schema_sections(schema, prefix, source=self.arguments[0])


def public_names() -> dict[str, str]:
    """``{name: defining module}`` for every name of ``cst_bayes.__all__``."""
    facade = importlib.import_module(FACADE)
    return {name: facade._WHERE[name] for name in facade.__all__}


def _kind(obj: Any) -> str:
    if inspect.isclass(obj):
        return "exception" if issubclass(obj, BaseException) else "class"
    return "function" if callable(obj) else "data"


class PublicApi(SphinxDirective):
    """Autodoc of the public API, one section per defining module (in ``__all__`` order).

    Its output is reStructuredText: use it in an ``{eval-rst}`` block of a MyST page.
    """

    def run(self) -> list[nodes.Node]:
        self.env.note_reread()  # the docstrings may have changed
        groups: dict[str, list[tuple[str, str]]] = {}
        for name, module in public_names().items():
            obj = getattr(importlib.import_module(module), name)
            groups.setdefault(module, []).append((_kind(obj), name))
        text = render.api_rst(list(groups.items()), facade=FACADE)
        return self.parse_text_to_nodes(text, allow_section_headings=True)


def _resolve_public_alias(app: Sphinx, env, node, contnode):
    """Resolve ``cst_bayes.NAME[.attr]`` to ``<defining module>.NAME[.attr]``."""
    if node.get("refdomain") != "py":
        return None
    target = node.get("reftarget", "")
    head, _, rest = target.partition(".")
    if head != FACADE or not rest:
        return None
    name, _, attr = rest.partition(".")
    module = public_names().get(name)
    if module is None:
        return None
    new = f"{module}.{name}" + (f".{attr}" if attr else "")
    domain = env.domains["py"]
    return domain.resolve_xref(env, node["refdoc"], app.builder, node["reftype"], new, node,
                               contnode)


def setup(app: Sphinx) -> dict[str, Any]:
    app.add_directive("cst-config-keys", ConfigKeys)
    app.add_directive("cst-cli", CommandLine)
    app.add_directive("cst-json-schema", JsonSchema)
    app.add_directive("cst-public-api", PublicApi)
    app.connect("missing-reference", _resolve_public_alias)
    return {"version": "1", "parallel_read_safe": True, "parallel_write_safe": True}
