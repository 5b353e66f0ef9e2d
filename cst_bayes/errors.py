"""Typed exceptions: one per place where input enters the toolkit.

Every message names the offending field (column, key, plugin name) and, where there is one, the fix.
"""

from __future__ import annotations

__all__ = ["CSTError", "ConfigError", "DemonstrationError", "MissingExtraError", "PluginError",
           "SegmentationError", "one_line", "require_extra"]


class CSTError(ValueError):
    """Base class of every error cst_bayes raises on bad input."""


class ConfigError(CSTError):
    """A configuration value (TOML key, hyperparameter, abstraction option) is invalid."""


class DemonstrationError(CSTError):
    """A demonstration is malformed: missing column, non-numeric or non-finite value, too short."""


class PluginError(CSTError):
    """A plugin name is unknown, or a plugin does not honour its base-class contract."""


class SegmentationError(CSTError):
    """A segmentation given as input is malformed: segments that do not tile the steps, a
    batched detector result where one was expected, a skill-forest document that does not
    parse."""


class MissingExtraError(CSTError, ImportError):
    """A feature needs an optional dependency that is not installed; the message names the
    ``pip install "cst-bayes[EXTRA]"`` that adds it."""


def require_extra(module: str, extra: str, feature: str, packages: tuple[str, ...] = ()):
    """Import ``module``, or raise :class:`MissingExtraError` naming the extra that provides it.

    Args:
        module: the importable name (``"pybullet"``).
        extra: the ``cst-bayes`` extra that installs it (``"sim"``).
        feature: what needs it, for the message (``"the Red Room simulator"``).
        packages: the top-level packages the extra installs (default: ``module``'s own); a
            missing one of them means the extra is missing, any other missing module is a
            broken install and propagates.

    Returns:
        The imported module.

    >>> require_extra("no_such_module_xyz", "sim", "the simulator")
    Traceback (most recent call last):
    ...
    cst_bayes.errors.MissingExtraError: the simulator needs no_such_module_xyz, which is not \
installed: pip install "cst-bayes[sim]"
    """
    import importlib

    try:
        return importlib.import_module(module)
    except ModuleNotFoundError as exc:
        ours = packages or (module.split(".")[0],)
        if exc.name is not None and exc.name.split(".")[0] not in ours:
            raise  # the module is there but one of its own imports is broken
        raise MissingExtraError(f"{feature} needs {module}, which is not installed: "
                                f'pip install "cst-bayes[{extra}]"') from exc


def one_line(exc: BaseException) -> str:
    """The message of ``exc`` on one line (an OSError as ``filename: strerror``)."""
    if isinstance(exc, OSError) and exc.strerror:
        where = exc.filename if exc.filename is not None else ""
        text = f"{where}: {exc.strerror}" if where else exc.strerror
    else:
        text = str(exc) or type(exc).__name__
    return " ".join(text.split())
