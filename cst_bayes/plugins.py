"""Entry-point lookup for segment models and abstractions.

The engine never imports a plugin module by name. Built-in plugins (``models/``,
``abstractions/``) register in ``pyproject.toml`` under the entry-point groups
``cst_bayes.models`` and ``cst_bayes.abstractions`` exactly as a third-party package would::

    [project.entry-points."cst_bayes.abstractions"]
    radial = "my_package.radial:Radial"
"""

from __future__ import annotations

from functools import cache
from importlib.metadata import EntryPoint, entry_points
from typing import Any

from cst_bayes.errors import PluginError

__all__ = ["MODEL_GROUP", "ABSTRACTION_GROUP", "installed", "load_model", "load_abstraction"]

MODEL_GROUP = "cst_bayes.models"
ABSTRACTION_GROUP = "cst_bayes.abstractions"


def installed(group: str) -> dict[str, EntryPoint]:
    """Return the installed plugins of an entry-point group, by name."""
    return {ep.name: ep for ep in entry_points(group=group)}


@cache
def _load(group: str, name: str) -> Any:
    available = installed(group)
    if name not in available:
        names = ", ".join(sorted(available)) or "(none)"
        kind = group.rsplit(".", 1)[-1]
        raise PluginError(
            f"unknown {kind[:-1]} plugin {name!r}; installed {kind}: {names} "
            f"(register one under the entry-point group {group!r})"
        )
    try:
        return available[name].load()
    except Exception as exc:  # a broken third-party plugin must say which one it is
        raise PluginError(f"plugin {name!r} of group {group!r} failed to load: {exc}") from exc


def load_model(name: str) -> type:
    """Return the segment-model class registered as ``name`` in ``cst_bayes.models``."""
    from cst_bayes.segment_model import SegmentModel

    cls = _load(MODEL_GROUP, name)
    if not (isinstance(cls, type) and issubclass(cls, SegmentModel)):
        raise PluginError(f"model plugin {name!r} is {cls!r}, not a SegmentModel subclass")
    return cls


def load_abstraction(name: str) -> type:
    """Return the abstraction class registered as ``name`` in ``cst_bayes.abstractions``."""
    from cst_bayes.abstraction import Abstraction

    cls = _load(ABSTRACTION_GROUP, name)
    if not (isinstance(cls, type) and issubclass(cls, Abstraction)):
        raise PluginError(f"abstraction plugin {name!r} is {cls!r}, not an Abstraction subclass")
    return cls
