"""Sphinx configuration of the cst_bayes documentation (``./run docs``).

The pages are MyST Markdown; the notebooks in ``notebooks/`` are rendered with their stored
outputs (never executed here) from a copy made at build time into ``docs/notebooks/``, which git
ignores. The reference pages are generated from the code: the configuration schema
(``cst_bayes.config.config_keys``), the argparse parsers, the JSON schemas and the docstrings,
by the extension in ``docs/_ext/cst_docs``.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
sys.path.insert(0, str(HERE / "_ext"))


def _for_docs(notebook: bytes) -> bytes:
    """A notebook as the docs render it: its Markdown links into ``docs/`` (written relative to
    ``notebooks/``, ``../docs/page.md``) rewritten relative to the copy in ``docs/notebooks/``
    (``../page.md``); nothing else changes."""
    data = json.loads(notebook)
    for cell in data.get("cells", []):
        if cell.get("cell_type") == "markdown":
            source = cell["source"]
            text = "".join(source) if isinstance(source, list) else source
            cell["source"] = text.replace("](../docs/", "](../")
    return (json.dumps(data, indent=1, ensure_ascii=False) + "\n").encode()


def _copy_notebooks(source: Path, dest: Path) -> None:
    """Mirror ``source/*.ipynb`` into ``dest`` (see :func:`_for_docs`): write new or changed
    ones, drop stale ones.

    Unchanged copies keep their modification time, so an incremental build re-reads only the
    notebooks that changed.
    """
    dest.mkdir(exist_ok=True)
    wanted = {p.name: p for p in sorted(source.glob("*.ipynb"))}
    for name, path in wanted.items():
        target = dest / name
        text = _for_docs(path.read_bytes())
        if not target.exists() or target.read_bytes() != text:
            target.write_bytes(text)
    for stale in dest.glob("*.ipynb"):
        if stale.name not in wanted:
            stale.unlink()


_copy_notebooks(ROOT / "notebooks", HERE / "notebooks")

# -- project ----------------------------------------------------------------------------------
project = "cst_bayes"
author = "The cst_bayes developers"
copyright = "The cst_bayes developers, MIT licence"
try:
    from importlib.metadata import version as _version

    release = _version("cst-bayes")
except Exception:  # a source tree that is not installed
    release = "unknown"
version = release

# -- extensions -------------------------------------------------------------------------------
extensions = [
    "myst_nb",
    "sphinx.ext.autodoc",
    "sphinx.ext.napoleon",
    "sphinx.ext.mathjax",
    "cst_docs",
]

root_doc = "index"
# quotes and ellipses only: "--out" in prose and help texts stays two hyphens
smartquotes_action = "qe"
exclude_patterns = [
    "_build",
    "_ext",
    "results/**",
    "**/.ipynb_checkpoints",
]

# -- MyST and notebooks -----------------------------------------------------------------------
myst_enable_extensions = ["colon_fence", "deflist", "dollarmath", "attrs_inline"]
myst_heading_anchors = 4
nb_execution_mode = "off"
nb_merge_streams = True

# -- autodoc (Google-style docstrings through napoleon) ---------------------------------------
autodoc_member_order = "bysource"
autodoc_default_options = {"members": True, "show-inheritance": True}
autodoc_typehints = "signature"
autodoc_typehints_format = "short"
napoleon_google_docstring = True
napoleon_numpy_docstring = False
napoleon_use_ivar = True
napoleon_use_rtype = False

# -- HTML -------------------------------------------------------------------------------------
html_theme = "furo"
html_title = f"cst_bayes {release}"
html_static_path: list[str] = []
