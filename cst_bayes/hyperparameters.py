"""Empirical-Bayes hyperparameters: the settings that maximise the exact marginal likelihood.

The paper's Discussion (Section 8) finds CST robust to every parameter except the noise prior,
which "need only be manually set once per domain". The exact posterior already computes what
setting it needs: the log evidence ``log p(y | theta)`` of a demonstration, summed over every
segmentation (:mod:`cst_bayes.inference.marginal`). :func:`fit_hyperparameters` maximises it,
summed over one or several demonstrations, over the chosen hyperparameters ``theta``: the noise
prior (``sigma2_v``, ``beta_v``), the weight precision ``delta`` and the expected segment length
``expected_length``.

The search, in the natural logs of the values (every one is a positive scale):

1. **A grid** over wide, data-scaled ranges (:func:`search_ranges`), evaluated in batches in
   one compiled program. The evidence can have several local maxima in the noise scale (a
   small ``sigma2_v`` explains the data by many short segments, a large one by a few long
   ones), so a local method alone could settle on the wrong one; the grid finds the basin.
2. **A trust region with the exact Hessian** (:func:`scipy.optimize.minimize`,
   ``trust-constr``) from the best grid point, within bounds 100 times wider than the grid on
   each side. Gradient and Hessian come from forward-mode differentiation through the forward
   pass (:mod:`cst_bayes.inference.marginal` says why not reverse mode); the trust region
   stays robust where the evidence is not concave, and converges in few evaluations.
3. **Sharpness**: the exact Hessian ``H`` of the log evidence in the log-values at the
   optimum. ``log_sd = sqrt(diag(inv(-H)))`` is the Laplace standard deviation of each
   log-value under a flat prior on the logs: ``log_sd = 0.1`` means the data pin the value to
   about 10%. A value at a bound (the evidence still rising there) is reported in
   ``at_bound``, and its ``log_sd`` is ``inf``.

A config may set any fittable option to ``"auto"``; :func:`~cst_bayes.segment` and
:func:`~cst_bayes.segment_many` then fit it on the demonstrations being segmented
(:func:`resolve_auto`) and write the fitted values into the resolved config that every output
records.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from functools import partial
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from cst_bayes.errors import ConfigError, SegmentationError
from cst_bayes.runtime.precision import float64

__all__ = ["AUTO", "HyperparameterFit", "fit_hyperparameters", "fittable_options",
           "resolve_auto", "search_ranges"]

AUTO = "auto"
"""The config value that asks for a hyperparameter fitted on the data being segmented."""

ENGINE_FITTABLE = ("expected_length",)
"""Engine keys that can be fitted (``k``, the expected segment length)."""

GRID_POINTS = {1: 17, 2: 9, 3: 5, 4: 4}
"""Grid points per fitted option, by the number of options (17, 81, 125 and 256 in all)."""

WIDEN = 100.0
"""The refinement's bounds: the grid's range widened by this factor on each side."""

AT_BOUND = 0.01
"""An optimum within this distance of a bound, in the natural log (1%), is reported there."""

_BATCH = 8  # grid points per vectorised batch when delta is fitted (the statistics are batched)
_BATCH_SHARED = 64  # ... and when it is not (the statistics are shared by the batch)


class HyperparameterFit(NamedTuple):
    """The result of :func:`fit_hyperparameters`.

    Attributes:
        values: the fitted values, by option name.
        log_evidence: the summed log marginal likelihood at ``values``.
        log_sd: Laplace standard deviation of the natural log of each value (``inf`` at a
            bound or where the curvature is not negative).
        hessian: ``(d, d)`` Hessian of the log evidence in the log-values, ``names`` order.
        names: the fitted options, in order.
        at_bound: the options whose optimum lies on a bound of the search.
        start_log_evidence: the log evidence at the config's own values, when it gave them
            all as numbers (None otherwise): ``log_evidence - start_log_evidence`` is the log
            Bayes factor of the fit against them.
        evaluations: how many times the log evidence was evaluated (grid and refinement).
        config: the config with the fitted values written in (:class:`~cst_bayes.CSTConfig`).
        grid: ``(points, log_evidence)``: the grid's values ``(n, d)`` (not their logs; the
            config's own values last when it gave them all) and the log evidence at each
            ``(n,)``, for plotting the surface.
    """

    values: dict[str, float]
    log_evidence: float
    log_sd: dict[str, float]
    hessian: np.ndarray
    names: tuple[str, ...]
    at_bound: tuple[str, ...]
    start_log_evidence: float | None
    evaluations: int
    config: Any
    grid: tuple[np.ndarray, np.ndarray]


def fittable_options(config) -> tuple[str, ...]:
    """The options of ``config`` that can be fitted: its segment model's
    :attr:`~cst_bayes.SegmentModel.fittable` and ``expected_length``."""
    return tuple(config._model_class("cst").fittable) + ENGINE_FITTABLE


def resolve_auto(config, demos: Sequence[Any]):
    """``config`` with its ``"auto"`` options fitted on ``demos`` (pooled), or ``config`` itself
    when it has none; what :func:`~cst_bayes.segment` and :func:`~cst_bayes.segment_many` do
    before they resolve a config.

    >>> from cst_bayes import CSTConfig
    >>> cfg = CSTConfig(model_options={"gamma": 0.0, "sigma2_v": 1.0, "beta_v": 1.0},
    ...                 abstractions=({"name": "c", "columns": [], "basis": "constant"},))
    >>> resolve_auto(cfg, []) is cfg
    True
    """
    if not config.auto_options:
        return config
    return fit_hyperparameters(list(demos), config).config


def _check_names(config, params: Sequence[str]) -> tuple[str, ...]:
    if isinstance(params, str):
        params = (params,)
    names = tuple(params)
    allowed = fittable_options(config)
    if not names:
        raise ConfigError(f"params is empty: name one or more of {list(allowed)}")
    bad = [n for n in names if n not in allowed]
    if bad:
        raise ConfigError(f"cannot fit {bad} with model {config.model!r}; fittable: "
                          f"{list(allowed)}")
    if len(set(names)) != len(names):
        raise ConfigError(f"params names an option twice: {list(names)}")
    if len(names) > max(GRID_POINTS):
        raise ConfigError(f"at most {max(GRID_POINTS)} options at once, got {list(names)}")
    return names


def _targets(config, demos) -> np.ndarray:
    """Every demonstration's regression targets, pooled: the rewards (``gamma = 0``) or their
    returns truncated at the demonstration's end (Eq. 13)."""
    from cst_bayes.returns import truncated_returns

    probe = config.build_model()
    gamma = float(getattr(probe, "gamma", 0.0))
    out = []
    for d in demos:
        y = np.asarray(probe.targets_of(d), dtype=float)
        out.append(truncated_returns(y, gamma) if gamma > 0 and y.ndim == 1 else y.ravel())
    return np.concatenate(out)


def search_ranges(names: Sequence[str], targets: np.ndarray, lengths: Sequence[int]
                  ) -> dict[str, tuple[float, float]]:
    """The grid's range of each option, from the scale of the data.

    * ``sigma2_v``: ``[1e-6, 10] x var(targets)``: the noise cannot much exceed the targets'
      whole variance, and six decades below it cover any signal-to-noise ratio in practice;
    * ``beta_v``: ``[1e-3, 1e3]`` pseudo-observations (from a nearly flat prior on the noise to
      one that pins every segment's noise near ``sigma2_v``);
    * ``delta``: ``[1e-6, 1e2] / var(targets)``: a weight standard deviation from ten times the
      targets' scale down to a tenth of it, at unit feature scale, for a noise variance near
      the targets' own;
    * ``expected_length``: ``[2, total steps]``.

    Raises:
        ConfigError: the targets have no spread, so no scale can be read from them.
    """
    var = float(np.var(targets))
    if not (np.isfinite(var) and var > 0):
        raise ConfigError("cannot fit hyperparameters: the regression targets of the "
                          "demonstrations have no spread (constant or non-finite)")
    table = {"sigma2_v": (1e-6 * var, 10.0 * var), "beta_v": (1e-3, 1e3),
             "delta": (1e-6 / var, 1e2 / var),
             "expected_length": (2.0, float(max(3, sum(int(n) for n in lengths))))}
    return {n: table[n] for n in names}


def _start_config(config, names: tuple[str, ...], demos):
    """``config`` with every fitted option at a fixed placeholder (the grid, built from the
    data, decides where the search starts), a noise prior in the ``(sigma2_v, beta_v)`` form
    when one is fitted, and the other half of a half-fitted noise prior estimated from the
    data (``gamma = 0``)."""
    from cst_bayes.priors import ESTIMATED_BETA_V, robust_noise_variance

    opts = {k: v for k, v in config.model_options.items() if not (k in names and v == AUTO)}
    fields: dict[str, Any] = {}
    rewards = [np.asarray(d.rewards, dtype=float).ravel() for d in demos]
    # constants, so that every series of a length bucket reuses one compiled fit
    mid = {"sigma2_v": 1.0, "beta_v": 1.0, "delta": 1.0}
    noise = {"sigma2_v", "beta_v"} & set(names)
    if noise and "u" in opts and "v" in opts:  # rewrite (u, v) as (sigma2_v, beta_v)
        u, v = opts.pop("u"), opts.pop("v")
        opts["sigma2_v"], opts["beta_v"] = float(u) / float(v), float(v)
    for n in noise:
        opts[n] = mid[n]
    other = {"sigma2_v", "beta_v"} - noise
    # a config validates only with both halves of the noise prior, or neither with gamma = 0
    if noise and other and other.pop() not in opts:
        if "beta_v" not in opts:
            opts["beta_v"] = ESTIMATED_BETA_V
        else:
            opts["sigma2_v"] = robust_noise_variance(rewards)
    if "delta" in names:
        opts["delta"] = mid["delta"]
    if "expected_length" in names:
        fields["expected_length"] = 10.0
    for k, v in opts.items():
        if isinstance(v, str) and v == AUTO:
            raise ConfigError(f"[cst] {k} = \"auto\" but {k} is not among the fitted options "
                              f"{list(names)}")
    if isinstance(config.expected_length, str) and "expected_length" not in names:
        raise ConfigError("[cst] expected_length = \"auto\" but expected_length is not among "
                          f"the fitted options {list(names)}")
    return config.replace(model_options=opts, **fields)


@float64
def fit_hyperparameters(
    demos: Sequence[Any] | Any,
    config,
    params: Sequence[str] | None = None,
    ranges: Mapping[str, tuple[float, float]] | None = None,
    grid_points: int | None = None,
) -> HyperparameterFit:
    """Fit hyperparameters by maximising the exact log marginal likelihood (empirical Bayes).

    Args:
        demos: one or several demonstrations (:class:`~cst_bayes.Demonstration`, DataFrames
            or file paths); their log evidences are summed (they share the hyperparameters).
        config: a :class:`~cst_bayes.CSTConfig` or the path of a TOML file.
        params: the options to fit, from :func:`fittable_options` (for ``bayes_linear``:
            ``sigma2_v``, ``beta_v``, ``delta``, ``expected_length``). Default: the options the
            config sets to ``"auto"``, else the noise prior ``("sigma2_v", "beta_v")``.
        ranges: ``{name: (low, high)}`` replacing the data-scaled grid ranges of
            :func:`search_ranges` for some options.
        grid_points: grid points per option (default :data:`GRID_POINTS`, by the number of
            options); at least 2.

    Returns:
        A :class:`HyperparameterFit`; its ``config`` has the fitted values written in.

    Raises:
        ConfigError: an option cannot be fitted, a range is invalid, or the data have no scale.
        SegmentationError: no setting of the grid gives a finite evidence (no feasible
            segmentation).

    Example: a level signal with three segments and unit noise; the noise prior fitted.

    >>> import numpy as np, pandas as pd
    >>> from cst_bayes import CSTConfig, fit_hyperparameters
    >>> rng = np.random.default_rng(0)
    >>> y = np.repeat([0.0, 4.0, -2.0], 100) + rng.normal(0, 1.0, 300)
    >>> cfg = CSTConfig(model_options={"gamma": 0.0, "delta": 0.01}, expected_length=100.0,
    ...                 abstractions=({"name": "level", "columns": [], "basis": "constant"},))
    >>> fit = fit_hyperparameters(pd.DataFrame({"reward": y}), cfg, params=["sigma2_v"])
    >>> round(fit.values["sigma2_v"], 1)  # noise variance 1; beta_v = 1 from the data estimate
    1.0
    """
    from cst_bayes.config import as_config
    from cst_bayes.inference.buckets import bucket_length, pad_steps

    config = as_config(config)
    if not isinstance(demos, list | tuple):
        demos = [demos]
    demos = [config.demonstration(d, f"demonstration-{i}") for i, d in enumerate(demos)]
    if not demos:
        raise ConfigError("fit_hyperparameters: no demonstrations given")
    names = _check_names(config, params if params is not None else
                         (config.auto_options or ("sigma2_v", "beta_v")))
    given = {n: _given_value(config, n) for n in names}
    pre = _start_config(config, names, demos).resolved(demos)
    targets = _targets(pre, demos)
    lengths = [d.num_steps for d in demos]
    box = search_ranges(names, targets, lengths)
    for n, (lo, hi) in dict(ranges or {}).items():
        if n not in names:
            raise ConfigError(f"ranges names {n!r}, which is not fitted ({list(names)})")
        if not (np.isfinite(lo) and np.isfinite(hi) and 0 < lo < hi):
            raise ConfigError(f"ranges[{n!r}] must be (low, high) with 0 < low < high, "
                              f"got {(lo, hi)!r}")
        box[n] = (float(lo), float(hi))
    if grid_points is not None and not (isinstance(grid_points, int) and grid_points >= 2):
        raise ConfigError(f"grid_points must be a whole number >= 2, got {grid_points!r}")
    lo = np.log([box[n][0] for n in names])
    hi = np.log([box[n][1] for n in names])
    wide = np.log(WIDEN)
    bounds = list(zip(lo - wide, hi + wide, strict=True))
    if "expected_length" in names:  # k >= 1: p = 1/k is a probability
        i = names.index("expected_length")
        bounds[i] = (max(bounds[i][0], 0.0), bounds[i][1])

    model, library = pre.build_model(), pre.build_library()
    datas, lasts = [], []
    for d in demos:
        data = library.prepare(d, model)
        T = data.phi.shape[0]
        datas.append(pad_steps(data, bucket_length(T)))
        lasts.append(T - 1)
    log_p = float(np.log(pre.p))

    datas, lasts = tuple(datas), jnp.asarray(lasts)

    k = GRID_POINTS[len(names)] if grid_points is None else int(grid_points)
    axes = [np.linspace(a, b, k) for a, b in zip(lo, hi, strict=True)]
    points = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, len(names))
    start = None
    if all(v is not None for v in given.values()):
        start = np.log([given[n] for n in names])
        points = np.vstack([points, start])
    values = np.asarray(_grid_values(model, names, jnp.asarray(points), datas, log_p, lasts))
    evaluations = len(points)
    if not np.isfinite(values).any():
        raise SegmentationError("no hyperparameter setting of the search grid gives a "
                                "finite log evidence: no segmentation of the "
                                "demonstrations is feasible (check the motor rule)")
    start_value = float(values[-1]) if start is not None else None
    x0 = points[int(np.nanargmax(np.where(np.isfinite(values), values, -np.inf)))]

    from scipy.optimize import BFGS, Bounds, minimize

    def second_order(x):
        val, grad, hess = _value_grad_hess(model, names, jnp.asarray(x), datas, log_p, lasts)
        val, grad, hess = float(val), np.asarray(grad, float), np.asarray(hess, float)
        if not (np.isfinite(val) and np.isfinite(grad).all() and np.isfinite(hess).all()):
            return -1e300, np.zeros_like(grad), -np.eye(len(grad))
        return val, grad, 0.5 * (hess + hess.T)

    def first_order(x):  # for fits whose Hessian is costly
        val, grad = _value_and_grad(model, names, jnp.asarray(x), datas, log_p, lasts)
        val, grad = float(val), np.asarray(grad, float)
        if not (np.isfinite(val) and np.isfinite(grad).all()):
            return -1e300, np.zeros_like(grad)
        return val, grad

    evaluate, first_order = _memoised(second_order), _memoised(first_order)

    # a trust region in the log-values (initial radius 1: a factor e), robust where the
    # evidence is not concave. The exact Hessian when the fitted options leave the segments'
    # statistics alone (then value, gradient and Hessian cost one forward pass); otherwise
    # its tangents would multiply the statistics' work by d + d^2, and a quasi-Newton
    # (BFGS) Hessian from the gradients replaces it until the optimum
    in_statistics = model.statistics_options
    exact = not set(names) & set(model.fittable if in_statistics is None else in_statistics)
    source = evaluate if exact else first_order
    res = minimize(lambda x: -source(x)[0], x0, jac=lambda x: -source(x)[1],
                   hess=(lambda x: -evaluate(x)[2]) if exact else BFGS(),
                   method="trust-constr",
                   bounds=Bounds([b[0] for b in bounds], [b[1] for b in bounds]),
                   options={"maxiter": 200, "gtol": 1e-8, "xtol": 1e-10})
    x = np.clip(res.x, [b[0] for b in bounds], [b[1] for b in bounds])
    best, _, H = evaluate(x)
    grid_best = float(np.max(values[np.isfinite(values)]))
    if best < grid_best:  # never worse than the grid
        x = x0
        best, _, H = evaluate(x)
    evaluations += len(evaluate.cache) + len(first_order.cache)
    at_bound = tuple(n for n, xi, (b0, b1) in zip(names, x, bounds, strict=True)
                     if xi - b0 < AT_BOUND or b1 - xi < AT_BOUND)
    sd = _laplace_sd(H)
    log_sd = {n: (float("inf") if n in at_bound else float(s))
              for n, s in zip(names, sd, strict=True)}
    fitted = {n: float(np.exp(xi)) for n, xi in zip(names, x, strict=True)}
    return HyperparameterFit(values=fitted, log_evidence=best, log_sd=log_sd, hessian=H,
                             names=names, at_bound=at_bound, start_log_evidence=start_value,
                             evaluations=evaluations, config=with_values(pre, config, fitted),
                             grid=(np.exp(points), values))


def _memoised(compute):
    """``compute(x)`` cached on the bytes of ``x`` (the optimiser asks for the value, the
    gradient and the Hessian at one point separately); ``.cache`` holds the results."""
    cache: dict[bytes, Any] = {}

    def get(x):
        x = np.asarray(x, dtype=float)
        key = x.tobytes()
        if key not in cache:
            cache[key] = compute(x)
        return cache[key]

    get.cache = cache
    return get


def _total(model, names, x, datas, log_p, lasts):
    """The log evidence summed over the demonstrations, at log-values ``x``."""
    from cst_bayes.inference.marginal import log_marginal_from_log_values

    return sum(log_marginal_from_log_values(model, names, x, data, log_p, lasts[i])
               for i, data in enumerate(datas))


@partial(jax.jit, static_argnames=("model", "names"))
def _grid_values(model, names, points, datas, log_p, lasts):
    """:func:`_total` at every row of ``points``, vectorised in batches."""
    batch = _BATCH if "delta" in names else _BATCH_SHARED
    return jax.lax.map(lambda x: _total(model, names, x, datas, log_p, lasts), points,
                       batch_size=batch)


@partial(jax.jit, static_argnames=("model", "names"))
def _value_and_grad(model, names, x, datas, log_p, lasts):
    """:func:`_total` and its gradient, by one forward-mode tangent per option."""
    def along(v):
        return jax.jvp(lambda y: _total(model, names, y, datas, log_p, lasts), (x,), (v,))

    val, grad = jax.vmap(along)(jnp.eye(x.shape[0], dtype=x.dtype))
    return val[0], grad


@partial(jax.jit, static_argnames=("model", "names"))
def _value_grad_hess(model, names, x, datas, log_p, lasts):
    """:func:`_total`, its gradient and its Hessian, all in forward mode (one tangent per
    option for the gradient, one per pair for the Hessian). Options that do not enter the
    segments' statistics (the noise prior, ``expected_length``) leave the statistics without
    tangents, so then the three cost about one forward pass."""
    eye = jnp.eye(x.shape[0], dtype=x.dtype)

    def grad_and_value(y):
        val, grad = jax.vmap(
            lambda v: jax.jvp(lambda z: _total(model, names, z, datas, log_p, lasts),
                              (y,), (v,)))(eye)
        return grad, (val[0], grad)

    hess, (val, grad) = jax.jacfwd(grad_and_value, has_aux=True)(x)
    return val, grad, hess


def _given_value(config, name: str) -> float | None:
    """The numeric value ``config`` gives ``name``, or None (absent or ``"auto"``)."""
    if name == "expected_length":
        v = config.expected_length
    elif name in ("sigma2_v", "beta_v") and "u" in config.model_options \
            and "v" in config.model_options:
        u, v0 = config.model_options["u"], config.model_options["v"]
        v = float(u) / float(v0) if name == "sigma2_v" else v0
    else:
        v = config.model_options.get(name)
    return float(v) if isinstance(v, int | float) and not isinstance(v, bool) else None


def _laplace_sd(H: np.ndarray) -> np.ndarray:
    """``sqrt(diag(inv(-H)))``, ``inf`` where ``-H`` is not positive definite."""
    try:
        np.linalg.cholesky(-H)
    except np.linalg.LinAlgError:
        d = np.diag(H)
        return np.where(d < 0, 1.0 / np.sqrt(np.abs(np.where(d < 0, d, -1.0))), np.inf)
    return np.sqrt(np.diag(np.linalg.inv(-H)))


def with_values(resolved, original, values: Mapping[str, float]):
    """The config ``original`` with ``values`` written in: the model options as
    ``resolved`` completed them (the data estimates and defaults included) and every fitted
    option replaced; ``expected_length`` as the engine field."""
    opts = dict(resolved.model_options)
    fields: dict[str, Any] = {}
    for n, v in values.items():
        if n == "expected_length":
            fields["expected_length"] = float(v)
        else:
            opts[n] = float(v)
    if isinstance(original.expected_length, str) and "expected_length" not in fields:
        raise ConfigError("expected_length = \"auto\" but it was not fitted")
    return original.replace(model_options=opts, **fields)
