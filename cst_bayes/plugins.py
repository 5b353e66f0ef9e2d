"""Entry-point groups: the one extension mechanism of cst_bayes.

Every extension point is an entry-point group. The built-in plugins register in this project's
``pyproject.toml`` exactly as a third-party package would in its own::

    [project.entry-points."cst_bayes.abstractions"]
    radial = "my_package.radial:Radial"

=============================  =========================================================
group                          an entry is
=============================  =========================================================
``cst_bayes.models``           a :class:`~cst_bayes.SegmentModel` subclass
``cst_bayes.abstractions``     an :class:`~cst_bayes.Abstraction` subclass
``cst_bayes.resamplers``       ``resample(key, log_weights, alive, M) -> keep``
``cst_bayes.overlap_tests``    ``test(states_a, states_b) -> bool``
``cst_bayes.commands``         ``register(subparsers)``, adding one ``cst-bayes`` subcommand
=============================  =========================================================

This module is the lookup only: it imports nothing from the package, so every other module may
use it. The kind-specific loaders (:func:`cst_bayes.load_model`, ...) pass the base class to
check and the error type to raise.
"""

from __future__ import annotations

import functools
import sys
from functools import cache
from importlib.metadata import EntryPoint, entry_points
from typing import Any

__all__ = ["MODELS", "ABSTRACTIONS", "RESAMPLERS", "OVERLAP_TESTS", "COMMANDS", "GROUPS",
           "installed", "names", "load"]

MODELS = "cst_bayes.models"
ABSTRACTIONS = "cst_bayes.abstractions"
RESAMPLERS = "cst_bayes.resamplers"
OVERLAP_TESTS = "cst_bayes.overlap_tests"
COMMANDS = "cst_bayes.commands"
GROUPS = (MODELS, ABSTRACTIONS, RESAMPLERS, OVERLAP_TESTS, COMMANDS)


def installed(group: str) -> dict[str, EntryPoint]:
    """The installed entries of an entry-point group, by name.

    Reading the installed packages' metadata takes tens of milliseconds, so the result is kept
    for as long as ``sys.path`` is unchanged (adding a folder to it, as a plugin's tests do,
    reads the metadata anew).
    """
    return dict(_installed(group, tuple(sys.path)))


@functools.lru_cache(maxsize=32)
def _installed(group: str, path: tuple[str, ...]) -> tuple[tuple[str, EntryPoint], ...]:
    return tuple((ep.name, ep) for ep in entry_points(group=group))


def names(group: str) -> list[str]:
    """The sorted names installed under ``group``."""
    return sorted(installed(group))


def _kind(group: str) -> str:
    """``"cst_bayes.overlap_tests"`` -> ``"overlap test"``."""
    return group.rsplit(".", 1)[-1].removesuffix("s").replace("_", " ")


@cache
def _load(group: str, name: str, value: str) -> Any:
    # keyed on the entry's target too, so a name re-registered elsewhere is loaded anew
    return EntryPoint(name=name, value=value, group=group).load()


def load(group: str, name: str, base: type | None = None,
         error: type[Exception] = LookupError) -> Any:
    """Load the entry ``name`` of ``group``.

    Args:
        group: the entry-point group (one of :data:`GROUPS`).
        name: the entry's name, as a config or the command line gives it.
        base: when given, the entry must be a subclass of it; otherwise it must be callable.
        error: the exception type raised on failure (the engine passes its ``PluginError``).

    Raises:
        error: an unknown name (the message lists what is installed), an entry that fails to
            import, or one of the wrong type.
    """
    kind = _kind(group)
    available = installed(group)
    if not isinstance(name, str) or name not in available:
        listed = ", ".join(sorted(available)) or "(none)"
        raise error(f"unknown {kind} plugin {name!r}; installed {kind}s: {listed} "
                    f"(register one under the entry-point group {group!r})")
    try:
        obj = _load(group, name, available[name].value)
    except Exception as exc:  # a broken third-party plugin must say which one it is
        raise error(f"{kind} plugin {name!r} of group {group!r} failed to load: {exc}") from exc
    if base is not None and not (isinstance(obj, type) and issubclass(obj, base)):
        raise error(f"{kind} plugin {name!r} is {obj!r}, not a {base.__name__} subclass")
    if base is None and not callable(obj):
        raise error(f"{kind} plugin {name!r} is {obj!r}, not callable")
    return obj
