"""CSTConfig: the TOML schema, its validation, and builders for models and libraries.

A minimal file for a plain signal (the ``reward`` column segmented as it is, ``gamma = 0``; the
noise prior is then estimated from the data when the file gives none)::

    [cst]
    gamma = 0.0
    [[abstraction]]
    name = "level"
    columns = []
    basis = "constant"

A robot demonstration (returns regressed on two state variables, Eq. 12)::

    [cst]
    expected_length = 150    # k; geometric segment lengths, p = 1/k
    max_particles = 120      # N
    resample_to = 60         # M
    gamma = 1.0
    delta = 1e-4             # weight prior precision lambda
    sigma2_v = 3600.0        # with beta_v; or give u and v directly (exactly one pair)
    beta_v = 1e-6
    [columns]
    reward = "reward"
    motor = "motor_mode"     # optional
    [[abstraction]]
    name = "torso-button"
    columns = ["button_dist", "button_angle"]
    basis = "fourier"        # an entry-point name; the keys below go to that plugin
    order = 1
    ranges = [[0.0, 400.0], [-3.1416, 3.1416]]
    motor = "torso"          # optional
    [merge]                  # optional: skill-tree merging (Section 4)
    order = 5
    sigma2_v = 250000.0
    beta_v = 1e-6

Every key is declared once, with its type, default and meaning (:data:`ENGINE_KEYS` and the
plugins' ``options``; :func:`config_keys` lists them all, and the configuration reference is
generated from it). Every table rejects unknown keys, naming the key and the valid ones: a typo
is never ignored. Keys of ``[cst]`` that the engine does not own (``delta``, ``gamma``, the
noise prior) go to the segment-model plugin named by ``model`` (default ``bayes_linear``), which
validates them. A model never falls back on a domain's priors: what the file leaves out is
either a documented default of the model, estimated from the data being segmented
(:meth:`CSTConfig.resolved`), or an error that says what to add.
"""

from __future__ import annotations

import dataclasses
import tomllib
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import tomli_w

from cst_bayes import plugins
from cst_bayes.errors import ConfigError, DemonstrationError, PluginError
from cst_bayes.schema import ConfigKey

__all__ = ["ENGINE_KEYS", "CSTConfig", "ConfigKey", "MergeConfig", "as_config", "config_keys"]

MAX_PARTICLES = 100_000
"""The largest ``max_particles`` a config accepts: every slot carries a statistics pytree."""
MAX_SEED = 2**63 - 1
"""The largest seed (JAX PRNG seeds are 64-bit integers)."""


def _engine_keys() -> tuple[ConfigKey, ...]:
    """The engine's keys, from the data file ``cst_bayes/data/engine_keys.toml``."""
    text = (Path(__file__).parent / "data" / "engine_keys.toml").read_text()
    limits = {"MAX_PARTICLES": f"{MAX_PARTICLES}", "MAX_SEED": f"{MAX_SEED}"}
    return tuple(
        ConfigKey(k["table"], k["name"], k["type"], k["default"],
                  " ".join(k["description"].split()), k.get("valid", "").format(**limits),
                  "engine")
        for k in tomllib.loads(text)["key"])


ENGINE_KEYS: tuple[ConfigKey, ...] = _engine_keys()
"""Every key the engine itself reads, table by table; plugins declare the rest."""

_ENGINE_KEYS = tuple(k.name for k in ENGINE_KEYS if k.table == "cst")
_COLUMN_KEYS = tuple(k.name for k in ENGINE_KEYS if k.table == "columns")
_MERGE_ENGINE_KEYS = tuple(k.name for k in ENGINE_KEYS if k.table == "merge")


def config_keys() -> list[ConfigKey]:
    """Every key a configuration accepts: the engine's and every installed plugin's.

    A model's options are keys of ``[cst]`` (and of ``[merge]``, for the merge model); an
    abstraction's are keys of its ``[[abstraction]]`` table. A plugin that declares no
    ``options`` contributes its option names with an empty description.

    >>> keys = config_keys()
    >>> [k.owner for k in keys if k.table == "cst" and k.name == "sigma2_v"]
    ['model bayes_linear', 'model reward_noise']
    """
    from cst_bayes.abstraction import load_abstraction
    from cst_bayes.segment_model import load_model

    out = list(ENGINE_KEYS)
    for name in plugins.names(plugins.MODELS):
        out.extend(ConfigKey.of("cst", o, f"model {name}") for o in load_model(name).documented())
    for name in plugins.names(plugins.ABSTRACTIONS):
        out.extend(ConfigKey.of("abstraction", o, f"abstraction {name}")
                   for o in load_abstraction(name).documented())
    return out


def _int(table: str, key: str, value: Any, lo: int, hi: int | None = None) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or value < lo:
        raise ConfigError(f"[{table}] {key} must be an integer >= {lo}, got {value!r}")
    if hi is not None and value > hi:
        raise ConfigError(f"[{table}] {key} must be an integer <= {hi}, got {value!r}")
    return value


def _table(name: str, value: Any) -> dict[str, Any]:
    """A TOML table (``[name]``) as a dict; anything else is a ConfigError naming it."""
    if not isinstance(value, dict):
        raise ConfigError(f"[{name}] must be a table of key = value pairs, got "
                          f"{type(value).__name__} {value!r}")
    return dict(value)


def _registered(table: str, key: str, value: Any, group: str) -> str:
    """``value`` must name an installed entry of the entry-point ``group``."""
    available = plugins.names(group)
    if not isinstance(value, str) or value not in available:
        raise ConfigError(f"[{table}] {key} must be one of the installed {group} entries "
                          f"{available}, got {value!r} (a plugin adds one under the entry-point "
                          f"group {group!r})")
    return value


def _float(table: str, key: str, value: Any, lo: float, inclusive: bool = False) -> float:
    ok = isinstance(value, int | float) and not isinstance(value, bool)
    if ok:
        ok = value >= lo if inclusive else value > lo
        ok = ok and value == value and value != float("inf")
    if not ok:
        raise ConfigError(f"[{table}] {key} must be a finite number {'>=' if inclusive else '>'} "
                          f"{lo}, got {value!r}")
    return float(value)


def _without_none(value: Any) -> Any:
    """Drop ``None`` entries (TOML has no null) from nested dicts and lists."""
    if isinstance(value, dict):
        return {k: _without_none(v) for k, v in value.items() if v is not None}
    if isinstance(value, list | tuple):
        return [_without_none(v) for v in value]
    return value


@dataclasses.dataclass(frozen=True)
class MergeConfig:
    """The ``[merge]`` table: statistics and rules for merging chains into trees (Section 4).

    Attributes:
        order: basis order of the merge statistics (the paper: 5th or 3rd order Fourier); it
            replaces ``order`` in every abstraction that has one.
        model_options: the merge model's hyperparameters (its own noise prior and ``delta``;
            ``gamma`` and ``targets`` default to the segmentation's, since both regress the same
            targets). Empty (the default): the merge model is the segmentation model, with the
            same options.
        alignment_variance: variance of the isotropic Gaussians of the alignment bias, in the
            abstraction's scaled state space; None switches the bias off.
        wait_tolerance: a segment whose abstraction state moves less than this (max absolute
            change of any column, in the column's units) is a "wait skill" (footnote 7).
        excise_waits: remove wait skills before merging (default on).
        overlap: the name of the boundary test, an entry of the ``cst_bayes.overlap_tests``
            group (built in: ``bounding_box``, ``none``).
        policy_order: Fourier order of the skills' ridge policies (the paper: 5).
        policy_folds: cross-validation folds choosing the ridge penalty (the paper: 10).

    ``wait_tolerance`` is in the columns' own units: the default suits noise-free sensors; with
    noisy sensing set it above the noise's range (the point robot needs about 5 cm).
    """

    order: int = 5
    model_options: dict[str, Any] = dataclasses.field(default_factory=dict)
    alignment_variance: float | None = None
    wait_tolerance: float = 1e-3
    excise_waits: bool = True
    overlap: str = "bounding_box"
    policy_order: int = 5
    policy_folds: int = 10

    def __post_init__(self) -> None:
        _registered("merge", "overlap", self.overlap, plugins.OVERLAP_TESTS)

    @classmethod
    def from_dict(cls, table: dict[str, Any]) -> MergeConfig:
        table = _table("merge", table)
        engine = {k: table.pop(k) for k in _MERGE_ENGINE_KEYS if k in table}
        kw: dict[str, Any] = {}
        if "order" in engine:
            kw["order"] = _int("merge", "order", engine["order"], 0)
        if "alignment_variance" in engine:
            kw["alignment_variance"] = _float(
                "merge", "alignment_variance", engine["alignment_variance"], 0.0
            )
        if "wait_tolerance" in engine:
            kw["wait_tolerance"] = _float(
                "merge", "wait_tolerance", engine["wait_tolerance"], 0.0, inclusive=True
            )
        if "excise_waits" in engine:
            if not isinstance(engine["excise_waits"], bool):
                raise ConfigError(f"[merge] excise_waits must be true or false, "
                                  f"got {engine['excise_waits']!r}")
            kw["excise_waits"] = engine["excise_waits"]
        if "overlap" in engine:
            kw["overlap"] = engine["overlap"]  # validated by __post_init__
        if "policy_order" in engine:
            kw["policy_order"] = _int("merge", "policy_order", engine["policy_order"], 0)
        if "policy_folds" in engine:
            kw["policy_folds"] = _int("merge", "policy_folds", engine["policy_folds"], 2)
        if table:
            kw["model_options"] = table
        return cls(**kw)

    def to_dict(self) -> dict[str, Any]:
        out: dict[str, Any] = {"order": self.order, **self.model_options}
        if self.alignment_variance is not None:
            out["alignment_variance"] = self.alignment_variance
        out.update(wait_tolerance=self.wait_tolerance, excise_waits=self.excise_waits,
                   overlap=self.overlap, policy_order=self.policy_order,
                   policy_folds=self.policy_folds)
        return out


@dataclasses.dataclass(frozen=True)
class CSTConfig:
    """Everything a run needs; build it from TOML (:meth:`from_toml`) or directly in Python.

    Attributes:
        expected_length: k, the expected segment length (p = 1/k), >= 1.
        max_particles: N, the live-particle count that triggers resampling.
        resample_to: M < N, the number of particles kept by resampling.
        model: entry-point name of the segment model.
        model_options: hyperparameters passed to the model plugin (for ``bayes_linear``:
            ``delta``, ``gamma`` and the noise prior). There is no default noise prior: give
            one, or (``bayes_linear`` with ``gamma = 0``) let :meth:`resolved` estimate it from
            the data.
        resampler: ``stratified_optimal`` (Fearnhead and Liu 2007) or ``systematic``.
        seed: the default PRNG seed of the online detector.
        reward_column: name of the reward column.
        motor_column: name of the motor-mode column, or None (no motor rule).
        action_columns: the continuous action columns the skills' policies predict
            (``[columns] actions``); empty for none.
        abstractions: the ``[[abstraction]]`` tables, in order.
        merge: the ``[merge]`` table, or None when the config has none.
    """

    expected_length: float = 150.0
    max_particles: int = 120
    resample_to: int = 60
    model: str = "bayes_linear"
    model_options: dict[str, Any] = dataclasses.field(default_factory=dict)
    resampler: str = "stratified_optimal"
    seed: int = 0
    reward_column: str = "reward"
    motor_column: str | None = None
    action_columns: tuple[str, ...] = ()
    abstractions: tuple[dict[str, Any], ...] = ()
    merge: MergeConfig | None = None

    def __post_init__(self) -> None:
        if not _is_auto(self.expected_length):
            _float("cst", "expected_length", self.expected_length, 1.0, inclusive=True)
        _int("cst", "max_particles", self.max_particles, 2, MAX_PARTICLES)
        _int("cst", "resample_to", self.resample_to, 1)
        if self.resample_to >= self.max_particles:
            raise ConfigError(
                f"[cst] resample_to ({self.resample_to}) must be < max_particles "
                f"({self.max_particles})"
            )
        _registered("cst", "resampler", self.resampler, plugins.RESAMPLERS)
        _int("cst", "seed", self.seed, 0, MAX_SEED)
        object.__setattr__(self, "abstractions", tuple(dict(a) for a in self.abstractions))
        acts = self.action_columns
        if not isinstance(acts, list | tuple) or not all(isinstance(a, str) for a in acts):
            raise ConfigError(f"[columns] actions must be a list of column names, got {acts!r}")
        object.__setattr__(self, "action_columns", tuple(acts))
        self._validate_model()  # the model options are checked now, not at first use

    # -- construction ------------------------------------------------------------------------
    @classmethod
    def from_settings(cls, settings: Mapping[str, Any], *,
                      merge: Mapping[str, Any] | None = None, **fields: Any) -> CSTConfig:
        """Build from one flat ``[cst]``-like table, the way the domains write their settings.

        Engine keys (``expected_length``, ``max_particles``, ``resample_to``, ``model``,
        ``resampler``, ``seed``) become fields; every other key is a model option. ``merge`` is a
        ``[merge]`` table (see :meth:`MergeConfig.from_dict`); ``fields`` are the other fields
        (``abstractions``, ``reward_column``, ...) and win over ``settings``.

        >>> c = CSTConfig.from_settings(
        ...     {"expected_length": 40.0, "sigma2_v": 4.0, "beta_v": 1e-5},
        ...     abstractions=({"name": "x", "columns": ["x"]},))
        >>> c.expected_length, c.model_options
        (40.0, {'sigma2_v': 4.0, 'beta_v': 1e-05})
        """
        options = dict(settings)
        engine = {k: options.pop(k) for k in _ENGINE_KEYS if k in options}
        if merge is not None:
            fields["merge"] = MergeConfig.from_dict(dict(merge))
        return cls(**{**engine, **fields}, model_options=options)

    @classmethod
    def from_defaults(cls, settings: Mapping[str, Any], merge: Mapping[str, Any], *,
                      overrides: Mapping[str, Any] | None = None,
                      merge_overrides: Mapping[str, Any] | None = None,
                      **fields: Any) -> CSTConfig:
        """A config from a domain's own ``[cst]`` and ``[merge]`` tables, with overrides.

        The built-in domains keep their settings as two flat tables and build their configs
        with this (see :meth:`from_settings` for what the keys become).

        >>> CSTConfig.from_defaults({"gamma": 0.0, "sigma2_v": 1.0, "beta_v": 1.0},
        ...                         {"order": 3}, overrides={"sigma2_v": 2.0}).model_options
        {'gamma': 0.0, 'sigma2_v': 2.0, 'beta_v': 1.0}
        """
        return cls.from_settings({**settings, **(overrides or {})},
                                 merge={**merge, **(merge_overrides or {})}, **fields)

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> CSTConfig:
        """Build from the parsed TOML structure (tables ``cst``, ``columns``, ``abstraction``,
        ``merge``)."""
        data = dict(data)
        top = ("cst", "columns", "abstraction", "merge")
        unknown = sorted(set(data) - set(top))
        if unknown:
            raise ConfigError(f"unknown top-level table(s) {unknown}; valid: {list(top)}")
        cst = _table("cst", data.get("cst", {}))
        kw: dict[str, Any] = {k: cst.pop(k) for k in _ENGINE_KEYS if k in cst}
        if cst:
            kw["model_options"] = cst
        cols = _table("columns", data.get("columns", {}))
        bad = sorted(set(cols) - set(_COLUMN_KEYS))
        if bad:
            raise ConfigError(f"[columns] unknown key(s) {bad}; valid: {sorted(_COLUMN_KEYS)}")
        for key in ("reward", "motor"):
            if key in cols and not isinstance(cols[key], str):
                raise ConfigError(f"[columns] {key} must be a column name, got {cols[key]!r}")
        kw["reward_column"] = cols.get("reward", "reward")
        kw["motor_column"] = cols.get("motor")
        kw["action_columns"] = cols.get("actions", ())
        abstractions = data.get("abstraction", [])
        if not isinstance(abstractions, list) or not all(isinstance(a, dict) for a in abstractions):
            raise ConfigError("'abstraction' must be an array of tables ([[abstraction]])")
        kw["abstractions"] = tuple(abstractions)
        if "merge" in data:
            kw["merge"] = MergeConfig.from_dict(data["merge"])
        return cls(**kw)

    @classmethod
    def from_toml(cls, path: str | Path) -> CSTConfig:
        """Read a TOML config file; errors name the file and the problem."""
        path = Path(path)
        if not path.is_file():
            raise ConfigError(f"config file {str(path)!r} does not exist")
        try:
            data = tomllib.loads(path.read_text())
        except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
            raise ConfigError(f"{path}: malformed TOML: {exc}") from exc
        try:
            return cls.from_dict(data)
        except ConfigError as exc:
            raise ConfigError(f"{path}: {exc}") from exc

    def replace(self, **changes: Any) -> CSTConfig:
        """A validated copy with some fields changed."""
        return dataclasses.replace(self, **changes)

    def to_dict(self) -> dict[str, Any]:
        """The TOML structure that :meth:`from_dict` reads back."""
        cst = {k: getattr(self, k) for k in _ENGINE_KEYS}
        cst.update(self.model_options)
        cols: dict[str, Any] = {"reward": self.reward_column}
        if self.motor_column is not None:
            cols["motor"] = self.motor_column
        if self.action_columns:
            cols["actions"] = list(self.action_columns)
        out: dict[str, Any] = {"cst": cst, "columns": cols,
                               "abstraction": [dict(a) for a in self.abstractions]}
        if self.merge is not None:
            out["merge"] = self.merge.to_dict()
        return out

    def to_toml(self) -> str:
        """Serialise as TOML (:mod:`tomli_w`); :meth:`from_toml` reads it back."""
        return tomli_w.dumps(_without_none(self.to_dict()))

    # -- builders ----------------------------------------------------------------------------
    @property
    def p(self) -> float:
        """The geometric changepoint probability 1/k.

        Raises:
            ConfigError: ``expected_length`` is ``"auto"`` (resolve the config on data first).
        """
        if _is_auto(self.expected_length):
            raise ConfigError('[cst] expected_length = "auto" is fitted on the data: use the '
                              "config resolved on the demonstrations (CSTConfig.resolved)")
        return 1.0 / self.expected_length

    @property
    def auto_options(self) -> tuple[str, ...]:
        """The options set to ``"auto"``, in a fixed order: fitted on the demonstrations of a
        run (:func:`cst_bayes.fit_hyperparameters`) before it resolves the config."""
        out = [k for k, v in self.model_options.items() if _is_auto(v)]
        if _is_auto(self.expected_length):
            out.append("expected_length")
        order = {k: i for i, k in enumerate(("sigma2_v", "beta_v", "delta", "expected_length"))}
        return tuple(sorted(out, key=lambda k: (order.get(k, len(order)), k)))

    def _model_class(self, table: str):
        from cst_bayes.segment_model import load_model

        try:
            return load_model(self.model)
        except PluginError as exc:
            raise PluginError(f"[{table}] {exc}") from exc

    def _merge_options(self) -> dict[str, Any]:
        """``[merge]``'s model options; none: the segmentation model's."""
        opts = dict(self.merge_settings.model_options)
        if not opts:
            return dict(self.model_options)
        for key in ("gamma", "targets"):  # the merge model regresses the same targets
            if key in self.model_options and key not in opts:
                opts[key] = self.model_options[key]
        return opts

    def _build(self, table: str, options: dict[str, Any], targets=None, validate=False):
        cls = self._model_class(table)
        try:
            if validate:
                options = cls.complete_options(options, None)
            return cls.from_config(options)
        except ConfigError as exc:
            extra = (f" (engine keys: {list(_ENGINE_KEYS)})"
                     if table == "cst" and "unknown key" in str(exc) else "")
            raise ConfigError(f"[{table}] {exc}{extra}") from exc

    def _validate_model(self) -> None:
        self._check_auto()
        self._build("cst", _placeholders(self.model_options), validate=True)
        if self.merge is not None and self.merge.model_options:
            self._build("merge", self._merge_options(), validate=True)

    def _check_auto(self) -> None:
        """Only fittable options may be ``"auto"``."""
        auto = [k for k, v in self.model_options.items() if _is_auto(v)]
        if not auto:
            return
        fittable = self._model_class("cst").fittable
        bad = [k for k in auto if k not in fittable]
        if bad:
            raise ConfigError(f'[cst] {bad[0]} = "auto": model {self.model!r} can fit '
                              f"{list(fittable) + ['expected_length']} only")

    def resolved(self, demos: Sequence[Any] | None = None, merge: bool = False) -> CSTConfig:
        """This config with every setting that a run uses written out.

        The model's defaults are filled in (:meth:`SegmentModel.complete_options
        <cst_bayes.SegmentModel.complete_options>`), and options the model estimates from the
        data (the ``bayes_linear`` noise prior when ``gamma = 0`` and the file gives none) are
        estimated from ``demos``, pooled. With ``merge`` the ``[merge]`` table is written out
        too, its defaults and the merge model's options included. Outputs record the resolved
        config, so a run can be repeated from its output alone.

        Args:
            demos: the demonstrations of the run (:class:`~cst_bayes.Demonstration`), or None.
            merge: also resolve ``[merge]`` (skill trees; segments with merge statistics).

        Raises:
            ConfigError: an option is needed that neither the config nor the data gives.

        >>> import numpy as np, pandas as pd
        >>> from cst_bayes import Demonstration
        >>> c = CSTConfig(model_options={"gamma": 0.0},
        ...               abstractions=({"name": "level", "columns": [], "basis": "constant"},))
        >>> y = np.r_[0.0, 1.0, 0.0, 1.0, 0.0]
        >>> opts = c.resolved([Demonstration(pd.DataFrame({"reward": y}))]).model_options
        >>> sorted(opts), round(opts["sigma2_v"], 3), opts["beta_v"]
        (['beta_v', 'delta', 'gamma', 'sigma2_v'], 1.099, 1.0)
        """
        if self.auto_options:
            where = ("none is at hand here" if demos is None else
                     "fit them first (cst_bayes.hyperparameters.resolve_auto, which segment "
                     "and segment_many call)")
            raise ConfigError(f"[cst] {', '.join(self.auto_options)} = \"auto\": fitted on "
                              f"the demonstrations of a run, and {where}")
        cls = self._model_class("cst")
        targets = None
        if demos is None:
            self._no_estimates(cls, "cst", dict(self.model_options))
            if merge and self.merge_settings.model_options:
                self._no_estimates(cls, "merge", self._merge_options())
        else:
            probe = self._build("cst", dict(self.model_options), validate=True)
            targets = [np.asarray(probe.targets_of(d)) for d in demos]
        try:
            options = cls.complete_options(dict(self.model_options), targets)
        except ConfigError as exc:
            raise ConfigError(f"[cst] {exc}") from exc
        self._build("cst", options)  # a data-driven value is validated like a given one
        changes: dict[str, Any] = {"model_options": options}
        if merge:
            merge_table = self.merge_settings
            if merge_table.model_options:
                try:
                    merge_opts = cls.complete_options(self._merge_options(), targets)
                except ConfigError as exc:
                    raise ConfigError(f"[merge] {exc}") from exc
            else:
                merge_opts = dict(options)
            changes["merge"] = dataclasses.replace(merge_table, model_options=merge_opts)
        return self.replace(**changes)

    @staticmethod
    def _no_estimates(cls, table: str, options: dict[str, Any]) -> None:
        needed = cls.estimated_options(options)
        if needed:
            raise ConfigError(f"[{table}] {', '.join(needed)} not given: they are estimated from "
                              "the demonstrations of a run, and none is at hand here; give "
                              "them in the config (cst-bayes segment DEMO writes the estimate "
                              "for one demonstration into its output's config)")

    def build_model(self):
        """The segmentation model (a :class:`~cst_bayes.SegmentModel` instance).

        Raises:
            ConfigError: the options are incomplete and only data can complete them (build it
                from :meth:`resolved`).
        """
        return self._build("cst", dict(self.model_options))

    def build_library(self):
        """The :class:`~cst_bayes.AbstractionLibrary` of the ``[[abstraction]]`` tables."""
        from cst_bayes.abstraction import AbstractionLibrary

        return AbstractionLibrary.from_config(self.abstractions)

    @property
    def merge_settings(self) -> MergeConfig:
        """The ``[merge]`` table, or the :class:`MergeConfig` defaults when there is none."""
        return self.merge if self.merge is not None else MergeConfig()

    def build_merge_model(self):
        """The merge model: the same plugin with the ``[merge]`` hyperparameters (none given:
        the segmentation model's)."""
        return self._build("merge", self._merge_options())

    def build_merge_library(self):
        """The abstraction library with every ``order`` replaced by ``[merge] order``."""
        return self.build_library().with_options(order=self.merge_settings.order)

    def load_demonstration(self, path: str | Path):
        """Read a demonstration file (CSV, or Parquet by its suffix) with this config's reward
        and motor columns (:meth:`~cst_bayes.Demonstration.read`)."""
        from cst_bayes.demonstration import Demonstration

        return Demonstration.read(path, reward=self.reward_column, motor=self.motor_column)

    def demonstration(self, frame, name: str = "demonstration"):
        """Wrap a DataFrame with this config's reward and motor columns, or read the file at a
        path (a :class:`~cst_bayes.Demonstration` is returned as it is).

        Raises:
            DemonstrationError: ``frame`` is neither a DataFrame nor a Demonstration.
        """
        import pandas as pd

        from cst_bayes.demonstration import Demonstration

        if isinstance(frame, Demonstration):
            return frame
        if isinstance(frame, str | Path):
            return self.load_demonstration(frame)
        if not isinstance(frame, pd.DataFrame):
            raise DemonstrationError(f"{name}: expected a Demonstration, a pandas DataFrame or "
                                     f"the path of a file, got {type(frame).__name__}")
        return Demonstration(frame, reward=self.reward_column, motor=self.motor_column, name=name)


def _is_auto(value: Any) -> bool:
    return isinstance(value, str) and value == "auto"


def _placeholders(options: Mapping[str, Any]) -> dict[str, Any]:
    """``options`` with every ``"auto"`` replaced by 1.0, to validate the rest."""
    return {k: 1.0 if _is_auto(v) else v for k, v in options.items()}


def as_config(config: CSTConfig | str | Path) -> CSTConfig:
    """A :class:`CSTConfig` as it is, or one read from the path of a TOML file.

    Raises:
        ConfigError: ``config`` is neither (naming what it is), or the file is bad.
    """
    if isinstance(config, CSTConfig):
        return config
    if isinstance(config, str | Path):
        return CSTConfig.from_toml(config)
    raise ConfigError(f"config: expected a CSTConfig or the path of a TOML file, got "
                      f"{type(config).__name__}")
