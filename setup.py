"""Which packages install, and from where (everything else is in pyproject.toml).

The built-in plugins live in ``models/`` and ``abstractions/`` at the repository root and install
inside the package, as ``cst_bayes.models`` and ``cst_bayes.abstractions``: nothing with a
generic name lands top-level in site-packages. pyproject.toml cannot combine package discovery
with such a mapping, hence this file.
"""

from setuptools import find_namespace_packages, setup

PLUGIN_FOLDERS = {"cst_bayes.models": "models", "cst_bayes.abstractions": "abstractions"}

setup(
    # namespace discovery, so that the data folders (domains/*/data, schemas) install too
    packages=find_namespace_packages(include=["cst_bayes", "cst_bayes.*"],
                                     exclude=["*.__pycache__"]) + sorted(PLUGIN_FOLDERS),
    package_dir=PLUGIN_FOLDERS,
)
