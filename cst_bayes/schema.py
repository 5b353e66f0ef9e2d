"""The configuration schema as data: every TOML key with its type, default, meaning and valid
values.

The engine declares its own keys (:data:`cst_bayes.config.ENGINE_KEYS`); a plugin declares its
options in the class attribute ``options``, a tuple of :class:`Option`. The parser accepts
exactly the declared keys, and the configuration reference of the documentation is generated
from :func:`cst_bayes.config.config_keys`, so a key cannot exist without a description.

>>> Option("order", "integer", "1", "basis order n", ">= 0").name
'order'
"""

from __future__ import annotations

import dataclasses

__all__ = ["REQUIRED", "ConfigKey", "Option"]

REQUIRED = "required"
"""The ``default`` of a key that has none."""


@dataclasses.dataclass(frozen=True)
class Option:
    """One option of a plugin (a key of its TOML table), as the plugin declares it.

    Attributes:
        name: the TOML key.
        type: its TOML type in words (``"float"``, ``"integer"``, ``"array of strings"``).
        default: the default in words (``"1e-4"``, :data:`REQUIRED`, ``"none"``).
        description: what it means, one or more sentences.
        valid: the valid values in words (``"> 0"``, ``"in [0, 1]"``); empty when any value of
            the type is valid.
    """

    name: str
    type: str
    default: str
    description: str
    valid: str = ""


@dataclasses.dataclass(frozen=True)
class ConfigKey:
    """One key of a configuration file, for the reference documentation.

    Attributes:
        table: ``"cst"``, ``"columns"``, ``"abstraction"`` or ``"merge"``.
        name: the key.
        type: its TOML type in words.
        default: the default in words (:data:`REQUIRED` when there is none).
        description: what it means.
        valid: the valid values in words ("" when any value of the type is).
        owner: ``"engine"``, or the plugin that reads it (``"model bayes_linear"``,
            ``"abstraction fourier"``).
    """

    table: str
    name: str
    type: str
    default: str
    description: str
    valid: str
    owner: str

    @classmethod
    def of(cls, table: str, option: Option, owner: str) -> ConfigKey:
        """The key ``option`` of a plugin's table."""
        return cls(table, option.name, option.type, option.default, option.description,
                   option.valid, owner)
