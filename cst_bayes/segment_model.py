"""The segment-model protocol: pure functions over NamedTuple sufficient statistics.

A segment model scores how well one abstraction's basis functions explain the (truncated)
returns of a segment, from statistics updated one step at a time (the paper's Figure 6), so that
a detector never re-reads the data of a segment.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any, ClassVar

import jax
import jax.numpy as jnp
import numpy as np

from cst_bayes import plugins
from cst_bayes.errors import ConfigError, DemonstrationError, PluginError
from cst_bayes.runtime.precision import float64
from cst_bayes.schema import Option

__all__ = ["SegmentModel", "load_model", "number_option"]


class SegmentModel:
    """Base class of segment-model plugins.

    The instance holds the hyperparameters (plain Python floats, fixed at construction); its
    methods are pure functions of arrays and NamedTuple pytrees, safe under ``jit``, ``vmap`` and
    ``lax.scan``. A subclass must implement:

    * ``init(m) -> stats``: the statistics of an empty segment for ``m`` basis functions; a
      NamedTuple of arrays whose shapes depend on ``m`` only.
    * ``update(stats, phi_t, r_t) -> stats``: add one step (features ``(m,)``, reward ``()``).
    * ``log_evidence(stats, n) -> ()``: log P(segment | model) of ``n`` steps (Eq. 12).
    * ``merge(a, b) -> stats``: statistics of the union of two segments (Section 4); the
      per-segment traces that only ``update`` needs may be reset.
    * ``log_evidence_separate(a, b, n_a, n_b) -> ()``: log probability of the data of two
      segments (``n_a`` and ``n_b`` steps) when each has its own weights (Eq. 15), over the same
      data as ``log_evidence(merge(a, b), n_a + n_b)`` so the two are comparable.
    * ``from_config(table)`` (classmethod) if it takes hyperparameters: validate every key;
      and ``options``, a tuple of :class:`~cst_bayes.schema.Option` declaring each key's type,
      default and meaning (the configuration reference is generated from it).
    * optionally ``complete_options(table, targets)`` (classmethod): the table with every
      default written out, and options the model can estimate from the data filled in; the
      engine records the result in every output, so that no setting used goes unrecorded.

    Models must be invariant to zero-padded feature columns (a library pads every abstraction
    to its largest ``m``): the evidence of ``[phi, 0]`` must equal that of ``phi``.
    :meth:`update_many`, :meth:`stats_of`, :attr:`config` (the options that rebuild the model,
    from its public attributes), :attr:`target_shape` (``()``: a scalar reward per step) and
    :meth:`targets_of` (the reward column) are provided; a model of vector targets overrides
    the last two (``mniw``). :func:`cst_bayes.testing.check_segment_model` checks all of this
    (``docs/plugins.md`` lists the properties and the optional hooks ``batch_stats``,
    ``gamma``, ``separate_is_sum`` and ``example_config``).

    Example: the mean of the reward signal (gamma = 0) with known noise variance ``s2`` and a
    N(0, ``t2``) prior, ignoring the features; a changepoint model for a piecewise-constant
    signal. Its evidence is a multivariate normal density, checked here against scipy.

    >>> from typing import NamedTuple
    >>> import jax.numpy as jnp, numpy as np
    >>> from scipy.stats import multivariate_normal
    >>> from cst_bayes import SegmentModel
    >>> class MeanStats(NamedTuple):
    ...     sum_y: jnp.ndarray
    ...     sum_y2: jnp.ndarray
    >>> class GaussianMean(SegmentModel):
    ...     def __init__(self, s2=1.0, t2=10.0):
    ...         self.s2, self.t2 = float(s2), float(t2)
    ...     def init(self, m):
    ...         return MeanStats(jnp.zeros(()), jnp.zeros(()))
    ...     def update(self, stats, phi_t, r_t):
    ...         return MeanStats(stats.sum_y + r_t, stats.sum_y2 + r_t**2)
    ...     def log_evidence(self, stats, n):
    ...         s2, t2 = self.s2, self.t2
    ...         quad = stats.sum_y2 - t2 * stats.sum_y**2 / (s2 + n * t2)
    ...         return -0.5 * (n * jnp.log(2 * jnp.pi * s2) + jnp.log1p(n * t2 / s2) + quad / s2)
    ...     def merge(self, a, b):
    ...         return MeanStats(a.sum_y + b.sum_y, a.sum_y2 + b.sum_y2)
    ...     def log_evidence_separate(self, a, b, n_a, n_b):
    ...         return self.log_evidence(a, n_a) + self.log_evidence(b, n_b)
    >>> model = GaussianMean()
    >>> y = np.array([0.3, -1.2, 2.0])
    >>> stats = model.stats_of(jnp.zeros((3, 1)), jnp.asarray(y))
    >>> cov = model.s2 * np.eye(3) + model.t2 * np.ones((3, 3))
    >>> exact = multivariate_normal(np.zeros(3), cov).logpdf(y)
    >>> bool(np.isclose(model.log_evidence(stats, 3), exact))
    True
    """

    def init(self, m: int) -> Any:
        raise NotImplementedError

    # Models are static arguments of ``jit``: equal hyperparameters mean equal models, so two
    # models built from the same config reuse one compiled detector.
    def _identity(self) -> tuple:
        try:
            key = tuple(sorted(vars(self).items()))
            hash(key)
            return (type(self), key)
        except TypeError:
            return (type(self), id(self))

    def __eq__(self, other: object) -> bool:
        return isinstance(other, SegmentModel) and self._identity() == other._identity()

    def __hash__(self) -> int:
        return hash(self._identity())

    def update(self, stats: Any, phi_t: jnp.ndarray, r_t: jnp.ndarray) -> Any:
        raise NotImplementedError

    def log_evidence(self, stats: Any, n: jnp.ndarray) -> jnp.ndarray:
        raise NotImplementedError

    def merge(self, a: Any, b: Any) -> Any:
        raise NotImplementedError

    def log_evidence_separate(
        self, a: Any, b: Any, n_a: jnp.ndarray, n_b: jnp.ndarray
    ) -> jnp.ndarray:
        raise NotImplementedError

    options: ClassVar[tuple[Option, ...]] = ()
    """The model's options (keys of ``[cst]`` and ``[merge]``), with type, default and meaning."""

    fittable: ClassVar[tuple[str, ...]] = ()
    """Options (positive reals) that :func:`cst_bayes.fit_hyperparameters` can fit by maximising
    the marginal likelihood, and that a config may set to ``"auto"``; a model that declares
    some implements :meth:`with_values`."""

    statistics_options: ClassVar[tuple[str, ...] | None] = None
    """The :attr:`fittable` options that :meth:`update` depends on (None: assume all). A fit
    of the others only leaves the statistics without derivatives, which makes its exact
    Hessian cheap."""

    def with_values(self, values: dict[str, Any]) -> SegmentModel:
        """A copy of this model with the :attr:`fittable` options in ``values`` replaced.

        The values may be JAX tracers (the fit differentiates the log evidence through them),
        so the copy skips the validation of :meth:`from_config`. Models without
        :attr:`fittable` options raise.

        Raises:
            PluginError: an option that is not fittable is named.
        """
        raise PluginError(f"segment model {type(self).__name__} declares no fittable options "
                          "(SegmentModel.fittable): its hyperparameters cannot be fitted")

    def _copy_with(self, values: dict[str, Any]) -> SegmentModel:
        """A shallow copy with attributes replaced, after checking ``values`` against
        :attr:`fittable`, for implementations of :meth:`with_values`."""
        import copy

        unknown = sorted(set(values) - set(self.fittable))
        if unknown:
            raise PluginError(f"segment model {type(self).__name__} cannot fit {unknown}; "
                              f"fittable: {list(self.fittable)}")
        return copy.copy(self)

    @classmethod
    def documented(cls) -> tuple[Option, ...]:
        """The declared :attr:`options`."""
        return tuple(cls.options)

    @classmethod
    def estimated_options(cls, table: dict[str, Any]) -> tuple[str, ...]:
        """The options :meth:`complete_options` would estimate from the data for ``table``
        (none by default)."""
        return ()

    @classmethod
    def complete_options(cls, table: dict[str, Any],
                         targets: Sequence[np.ndarray] | None) -> dict[str, Any]:
        """The option table this model runs with, every default written out.

        Args:
            table: the model keys of the config.
            targets: the per-step targets of the demonstrations being segmented (one array
                each, as :meth:`targets_of` reads them), for options the model estimates from
                the data; None when there is no data at hand (a config is being validated):
                then such options get placeholder values that only validate the rest.

        Returns:
            A new table that :meth:`from_config` accepts. The default returns ``table``.

        Raises:
            ConfigError: an option is needed that neither the table nor the data gives; the
                message says what to add.
        """
        return dict(table)

    @classmethod
    def from_config(cls, table: dict[str, Any]) -> SegmentModel:
        """Build from the model keys of a config table; the default accepts none."""
        if table:
            raise ConfigError(
                f"model {cls.__name__} takes no options; unknown key(s) {sorted(table)}"
            )
        return cls()

    # -- provided ---------------------------------------------------------------------------
    target_shape: tuple[int, ...] = ()
    """Shape of one step's target ``r_t``: ``()`` for a scalar reward (the default); a model
    of vector targets (``mniw``) sets ``(d,)``."""

    def targets_of(self, demo: Any) -> np.ndarray:
        """The per-step targets this model regresses, read from a demonstration.

        The default is the reward column, ``(T,)``; a model of vector targets overrides it to
        read its own columns (``(T,) + target_shape``). :meth:`AbstractionLibrary.prepare
        <cst_bayes.AbstractionLibrary.prepare>` stores the result as ``SegmentationData.reward``.
        """
        return demo.rewards

    @property
    def config(self) -> dict[str, Any]:
        """The model options that rebuild this model through :meth:`from_config`.

        The default lists the public attributes (the hyperparameters, scikit-learn's
        ``get_params`` convention), tuples as lists so that the table is TOML; override it when
        the constructor's keys differ from the attributes.
        """
        return {k: list(v) if isinstance(v, tuple) else v
                for k, v in sorted(vars(self).items()) if not k.startswith("_")}

    def _checked_data(self, phi: Any, reward: Any) -> tuple[jnp.ndarray, jnp.ndarray]:
        """``phi`` ``(n, m)`` and ``reward`` ``(n,) + target_shape`` as float64, or a
        :class:`~cst_bayes.errors.DemonstrationError` naming the argument and the shapes."""
        out = []
        for name, x in (("phi", phi), ("reward", reward)):
            arr = np.asarray(x)
            if arr.dtype.kind not in "biuf":
                raise DemonstrationError(f"{type(self).__name__}: {name} must be a real numeric "
                                         f"array, got dtype {arr.dtype}")
            if not np.all(np.isfinite(arr)):
                raise DemonstrationError(f"{type(self).__name__}: {name} holds NaN or inf")
            out.append(arr.astype(np.float64))
        phi, reward = out
        want = (phi.shape[0] if phi.ndim else None, *self.target_shape)
        if phi.ndim != 2 or reward.shape != want:
            raise DemonstrationError(
                f"{type(self).__name__}: phi must be (n, m) and reward (n,) + target_shape "
                f"{self.target_shape}; got phi {phi.shape} and reward {reward.shape}")
        return jnp.asarray(phi), jnp.asarray(reward)

    @float64
    def update_many(self, stats: Any, phi: jnp.ndarray, reward: jnp.ndarray) -> Any:
        """Apply :meth:`update` over rows of ``phi`` ``(n, m)`` and ``reward`` ``(n,)``."""

        def body(s, xs):
            return self.update(s, *xs), None

        stats, _ = jax.lax.scan(body, stats, (phi, reward))
        return stats

    @float64
    def stats_of(self, phi: jnp.ndarray, reward: jnp.ndarray) -> Any:
        """Statistics of one segment given its features ``(n, m)`` and rewards ``(n,)``
        (``(n,) + target_shape`` for vector targets).

        Raises:
            DemonstrationError: a wrong shape or dtype, or a NaN or inf value.
        """
        phi, reward = self._checked_data(phi, reward)
        return self.update_many(self.init(phi.shape[1]), phi, reward)


def load_model(name: str) -> type[SegmentModel]:
    """The segment-model class registered as ``name`` in the ``cst_bayes.models`` group.

    Raises:
        PluginError: an unknown name (the message lists the installed ones), a plugin that
            fails to import, or one that is not a :class:`SegmentModel` subclass.
    """
    return plugins.load(plugins.MODELS, name, SegmentModel, PluginError)


def number_option(model: str, key: str, value: Any, lo: float, hi: float = np.inf,
                  lo_open: bool = True) -> float:
    """A model option checked to be a finite real number in ``(lo, hi]`` (``[lo, hi]`` with
    ``lo_open=False``), as ``float``; for plugins' ``__init__``.

    Raises:
        ConfigError: naming the model, the option, the bound and the value given.

    >>> number_option("bayes_linear", "gamma", 0.9, 0.0, 1.0, lo_open=False)
    0.9
    >>> number_option("bayes_linear", "delta", -1, 0.0)
    Traceback (most recent call last):
    ...
    cst_bayes.errors.ConfigError: model 'bayes_linear': delta must be a finite number > 0, got -1
    """
    ok = isinstance(value, int | float) and not isinstance(value, bool) and np.isfinite(value)
    if ok:
        ok = (value > lo if lo_open else value >= lo) and value <= hi
    if not ok:
        bound = f"> {lo:g}" if lo_open else f"in [{lo:g}, {hi:g}]"
        raise ConfigError(f"model {model!r}: {key} must be a finite number {bound}, "
                          f"got {value!r}")
    return float(value)
