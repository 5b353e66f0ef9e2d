"""Typed exceptions: one per place where input enters the toolkit.

Every message names the offending field (column, key, plugin name) and, where there is one, the fix.
"""

from __future__ import annotations

__all__ = ["CSTError", "ConfigError", "DemonstrationError", "PluginError", "SegmentationError"]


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
