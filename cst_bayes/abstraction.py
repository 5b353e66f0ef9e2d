"""Abstractions (the paper's sigma, tau, Phi) and the ordered library of them.

An abstraction picks a few state variables of a demonstration (the state map sigma), optionally
belongs to one motor mode (the motor map tau) and maps those variables to ``m`` basis functions
(Phi). Features are computed once per demonstration, vectorised, before any detector runs.
"""

from __future__ import annotations

import inspect
from collections.abc import Iterable, Sequence
from typing import TYPE_CHECKING, Any

import jax.numpy as jnp
import numpy as np

from cst_bayes import plugins
from cst_bayes.errors import ConfigError, DemonstrationError, PluginError
from cst_bayes.inference.data import SegmentationData
from cst_bayes.runtime.precision import float64
from cst_bayes.schema import Option

if TYPE_CHECKING:
    from cst_bayes.demonstration import Demonstration

__all__ = ["Abstraction", "AbstractionLibrary", "SegmentationData", "load_abstraction"]

_BASE_KEYS = ("name", "columns", "motor")
MAX_FEATURES = 1024
"""The most basis functions an abstraction may have in a library."""


class Abstraction:
    """Base class of abstraction plugins.

    An abstraction reads the state variables ``columns`` of a demonstration and maps them to
    ``num_features`` basis functions. ``motor`` names the motor mode it belongs to (the paper's
    motor abstraction, Section 6.1); ``None`` means it can explain steps in any motor mode.

    A subclass must implement:

    * ``__init__(self, name, columns, motor=None, **options)``: call ``super().__init__`` and
      store every option as an attribute of the same name (the scikit-learn ``get_params``
      convention), so that :attr:`config` and :meth:`with_options` can rebuild it. Validate the
      options here and raise :class:`~cst_bayes.errors.ConfigError` naming the key.
    * ``num_features`` (property): the number of basis functions ``m``.
    * ``features(states)``: a pure function written in ``jax.numpy`` mapping a ``(T, d)`` array of
      the abstraction's state variables (in the order of ``columns``) to a ``(T, m)`` array.

    It may override ``check_states(states)`` (host-side, NumPy) to reject values its basis cannot
    represent, raising :class:`~cst_bayes.errors.DemonstrationError` naming column, row and value.

    :func:`cst_bayes.testing.check_abstraction` checks the contract (``docs/plugins.md``).

    Register the class under the ``cst_bayes.abstractions`` entry-point group; a config then uses
    it by name (``basis = "radial"``) and every key other than ``name``, ``columns``, ``motor``
    and ``basis`` is passed to ``__init__``.

    Example: a plugin with Gaussian bumps on the first state variable plus a constant.

    >>> import jax.numpy as jnp
    >>> from cst_bayes import Abstraction
    >>> class Radial(Abstraction):
    ...     def __init__(self, name, columns, motor=None, centres=(0.0, 1.0), width=0.5):
    ...         super().__init__(name, columns, motor)
    ...         if width <= 0:
    ...             raise ValueError("width must be > 0")
    ...         self.centres = tuple(float(c) for c in centres)
    ...         self.width = float(width)
    ...     @property
    ...     def num_features(self):
    ...         return len(self.centres) + 1
    ...     def features(self, states):
    ...         d = states[:, :1] - jnp.asarray(self.centres)[None, :]
    ...         bumps = jnp.exp(-0.5 * (d / self.width) ** 2)
    ...         return jnp.concatenate([jnp.ones_like(d[:, :1]), bumps], axis=1)
    >>> bumps = Radial("door-bumps", ["door_dist"], centres=[0.0, 2.0], width=1.0)
    >>> bumps.num_features
    3
    >>> bumps.features(jnp.array([[0.0], [2.0]])).round(3).tolist()
    [[1.0, 1.0, 0.135], [1.0, 0.135, 1.0]]
    >>> bumps.with_options(width=2.0).config["width"]
    2.0
    """

    def __init__(self, name: str, columns: Sequence[str], motor: str | None = None) -> None:
        if not isinstance(name, str) or not name:
            raise ConfigError(f"abstraction name must be a non-empty string, got {name!r}")
        if isinstance(columns, str) or not all(isinstance(c, str) for c in columns):
            raise ConfigError(
                f"abstraction {name!r}: 'columns' must be a list of column names, got {columns!r}"
            )
        if len(set(columns)) != len(columns):
            raise ConfigError(f"abstraction {name!r}: 'columns' has duplicates: {list(columns)}")
        if motor is not None and not isinstance(motor, str):
            raise ConfigError(f"abstraction {name!r}: 'motor' must be a string, got {motor!r}")
        self.name = name
        self.columns = tuple(columns)
        self.motor = motor

    # -- what a subclass implements ---------------------------------------------------------
    @property
    def num_features(self) -> int:
        """The number of basis functions m."""
        raise NotImplementedError(f"{type(self).__name__} must define num_features")

    def features(self, states: jnp.ndarray) -> jnp.ndarray:
        """Map ``(T, d)`` states to ``(T, m)`` features (pure, ``jax.numpy``)."""
        raise NotImplementedError(f"{type(self).__name__} must define features(states)")

    def check_states(self, states: np.ndarray) -> None:
        """Reject states the basis cannot represent (host side). The default accepts all."""

    # -- provided ---------------------------------------------------------------------------
    @classmethod
    def option_names(cls) -> tuple[str, ...]:
        """The plugin-specific keys ``__init__`` accepts."""
        params = inspect.signature(cls.__init__).parameters
        return tuple(p for p in params if p not in ("self", *_BASE_KEYS))

    @classmethod
    def documented(cls) -> tuple[Option, ...]:
        """The plugin's options with type, default and meaning, for the configuration
        reference. Override it to describe them; the default lists each of
        :meth:`option_names` with its default from ``__init__`` and no description."""
        params = inspect.signature(cls.__init__).parameters
        return tuple(Option(name, "", repr(params[name].default), "")
                     for name in cls.option_names())

    @classmethod
    def from_config(cls, table: dict[str, Any]) -> Abstraction:
        """Build from one ``[[abstraction]]`` table (without its ``basis`` key)."""
        name = table.get("name", "?")
        missing = [k for k in ("name", "columns") if k not in table]
        if missing:
            raise ConfigError(f"abstraction {name!r}: missing key(s) {missing}")
        valid = (*_BASE_KEYS, *cls.option_names())
        unknown = sorted(set(table) - set(valid))
        if unknown:
            raise ConfigError(
                f"abstraction {name!r}: unknown key(s) {unknown}; valid keys for "
                f"{cls.__name__}: {sorted(valid + ('basis',))}"
            )
        try:
            return cls(**table)
        except ConfigError:
            raise
        except (TypeError, ValueError) as exc:
            raise ConfigError(f"abstraction {name!r}: {exc}") from exc

    @property
    def config(self) -> dict[str, Any]:
        """The constructor arguments that rebuild this abstraction."""
        out: dict[str, Any] = {"name": self.name, "columns": list(self.columns)}
        if self.motor is not None:
            out["motor"] = self.motor
        for key in self.option_names():
            out[key] = getattr(self, key)
        return out

    def with_options(self, **overrides: Any) -> Abstraction:
        """A copy with some options replaced (e.g. a higher Fourier order for merging)."""
        return type(self).from_config({**self.config, **overrides})

    def __repr__(self) -> str:
        opts = ", ".join(f"{k}={v!r}" for k, v in self.config.items() if k != "name")
        return f"{type(self).__name__}({self.name!r}, {opts})"


class AbstractionLibrary:
    """An ordered, validated collection of abstractions (the candidate models Q).

    Args:
        abstractions: the abstractions, in order. Names must be unique.

    Raises:
        ConfigError: on duplicate names or an empty library.
    """

    def __init__(self, abstractions: Iterable[Abstraction]) -> None:
        self.abstractions: tuple[Abstraction, ...] = tuple(abstractions)
        if not self.abstractions:
            raise ConfigError("the abstraction library is empty; add at least one [[abstraction]]")
        for a in self.abstractions:
            if not isinstance(a, Abstraction):
                raise ConfigError(f"library entries must be Abstraction instances, got {a!r}")
        names = [a.name for a in self.abstractions]
        dupes = sorted({n for n in names if names.count(n) > 1})
        if dupes:
            raise ConfigError(f"abstraction names must be unique; duplicated: {dupes}")
        big = [a for a in self.abstractions if a.num_features > MAX_FEATURES]
        if big:
            raise ConfigError(
                f"abstraction {big[0].name!r} has {big[0].num_features} basis functions, more "
                f"than {MAX_FEATURES} (every segment's statistics hold m x m matrices); lower "
                "its 'order' (or the [merge] order)"
            )

    def __len__(self) -> int:
        return len(self.abstractions)

    def __iter__(self):
        return iter(self.abstractions)

    def __getitem__(self, key: int | str) -> Abstraction:
        if isinstance(key, str):
            return self.abstractions[self.index(key)]
        return self.abstractions[key]

    def index(self, name: str) -> int:
        """Position of the abstraction called ``name``."""
        for i, a in enumerate(self.abstractions):
            if a.name == name:
                return i
        raise ConfigError(f"no abstraction named {name!r}; the library has {list(self.names)}")

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(a.name for a in self.abstractions)

    @property
    def num_features(self) -> int:
        """The largest ``m`` in the library (every abstraction is padded to it)."""
        return max(a.num_features for a in self.abstractions)

    @property
    def columns(self) -> tuple[str, ...]:
        """Every state column any abstraction reads, in first-use order."""
        seen: dict[str, None] = {}
        for a in self.abstractions:
            seen.update(dict.fromkeys(a.columns))
        return tuple(seen)

    def with_options(self, **overrides: Any) -> AbstractionLibrary:
        """Every abstraction that accepts all ``overrides`` gets them (e.g. ``order=5``)."""
        out = []
        for a in self.abstractions:
            keys = a.option_names()
            ok = {k: v for k, v in overrides.items() if k in keys}
            out.append(a.with_options(**ok) if ok else a)
        return AbstractionLibrary(out)

    def validate(self, demo: Demonstration) -> None:
        """Check that every column of every abstraction is present in ``demo``."""
        for a in self.abstractions:
            missing = [c for c in a.columns if c not in demo.frame.columns]
            if missing:
                raise DemonstrationError(
                    f"{demo.name}: abstraction {a.name!r} reads column(s) {missing} that the "
                    f"demonstration lacks; it has {list(demo.frame.columns)}"
                )

    @float64
    def features(self, demo: Demonstration) -> jnp.ndarray:
        """All features of ``demo``: a ``(T, Q, m)`` array, zero-padded to the largest ``m``."""
        self.validate(demo)
        m = self.num_features
        blocks = []
        for a in self.abstractions:
            states = demo.states(a.columns)
            a.check_states(states)
            phi = jnp.asarray(a.features(jnp.asarray(states)), dtype=jnp.float64)
            if phi.shape != (demo.num_steps, a.num_features):
                raise ConfigError(
                    f"abstraction {a.name!r} returned features of shape {phi.shape}, expected "
                    f"{(demo.num_steps, a.num_features)}"
                )
            blocks.append(jnp.pad(phi, ((0, 0), (0, m - a.num_features))))
        return jnp.stack(blocks, axis=1)

    def allowed(self, demo: Demonstration) -> np.ndarray:
        """``(T, Q)`` bool: abstraction ``q`` may explain step ``t`` under the motor rule."""
        T, Q = demo.num_steps, len(self)
        if demo.motor is None:
            return np.ones((T, Q), dtype=bool)
        modes = demo.motor_modes
        out = np.stack(
            [np.ones(T, bool) if a.motor is None else modes == a.motor for a in self.abstractions],
            axis=1,
        )
        orphan = np.flatnonzero(~out.any(axis=1))
        if orphan.size:
            t = int(orphan[0])
            raise DemonstrationError(
                f"{demo.name}: row {t}: no abstraction accepts motor mode {modes[t]!r} (column "
                f"{demo.motor!r}); abstraction motors are {[a.motor for a in self.abstractions]}"
            )
        return out

    @float64
    def prepare(self, demo: Demonstration, model: Any = None) -> SegmentationData:
        """Everything a detector needs from ``demo``, as arrays.

        Args:
            demo: the demonstration.
            model: the segment model, whose :meth:`~cst_bayes.SegmentModel.targets_of` gives
                the targets (``reward``: the reward column by default, the ``targets``
                columns for ``mniw``); None means the reward column.
        """
        allowed = self.allowed(demo)
        forced = np.zeros(demo.num_steps, dtype=bool)
        if demo.motor is not None:
            modes = demo.motor_modes
            forced[1:] = modes[1:] != modes[:-1]
        return SegmentationData(
            phi=self.features(demo),
            reward=jnp.asarray(demo.rewards if model is None else model.targets_of(demo),
                               dtype=jnp.float64),
            allowed=jnp.asarray(allowed),
            forced=jnp.asarray(forced),
            valid=jnp.ones(demo.num_steps, dtype=bool),
            log_bias=jnp.zeros(demo.num_steps),
        )

    @classmethod
    def from_config(cls, tables: Sequence[dict[str, Any]]) -> AbstractionLibrary:
        """Build from the config's ``[[abstraction]]`` tables (each names its ``basis``)."""
        out = []
        for i, table in enumerate(tables):
            table = dict(table)
            if "basis" not in table:
                raise ConfigError(
                    f"[[abstraction]] #{i + 1} ({table.get('name', '?')!r}): missing key 'basis' "
                    "(an entry-point name such as 'fourier')"
                )
            basis = table.pop("basis")
            out.append(load_abstraction(basis).from_config(table))
        return cls(out)

    def __repr__(self) -> str:
        return f"AbstractionLibrary({list(self.names)})"


def load_abstraction(name: str) -> type[Abstraction]:
    """The abstraction class registered as ``name`` in the ``cst_bayes.abstractions`` group.

    Raises:
        PluginError: an unknown name (the message lists the installed ones), a plugin that
            fails to import, or one that is not an :class:`Abstraction` subclass.
    """
    return plugins.load(plugins.ABSTRACTIONS, name, Abstraction, PluginError)
