"""The properties an abstraction plugin must have for the engine to rely on it.

States are drawn uniformly inside the declared ``ranges`` when the abstraction has them (both
ends included as rows), standard normal otherwise; ``T = 16`` rows. Features are compared
exactly where the same code runs twice (determinism, the config round trip, reading by column
name) and to 1e-12 relative where jit may fuse operations differently from eager execution
(a few ulps of float64).
"""

from __future__ import annotations

import tomllib

import jax
import jax.numpy as jnp
import numpy as np
import pandas as pd
import tomli_w

from cst_bayes.errors import DemonstrationError
from cst_bayes.runtime.precision import float64
from cst_bayes.testing._check import (
    Check,
    CheckSkipped,
    assert_close,
    check_rejects_unknown_key,
    fail,
)

__all__ = ["abstraction_checks", "T"]

T = 16
"""Rows of state the properties use."""
REL_JIT = 1e-12


def _ranges(abstraction):
    ranges = getattr(abstraction, "ranges", None)
    return None if ranges is None else np.asarray(ranges, dtype=float)


def _states(abstraction, rng, t: int = T) -> np.ndarray:
    d = len(abstraction.columns)
    ranges = _ranges(abstraction)
    if ranges is None:
        return rng.normal(size=(t, d))
    lo, hi = ranges[:, 0], ranges[:, 1]
    x = lo + (hi - lo) * rng.uniform(size=(t, d))
    x[0], x[-1] = lo, hi
    return x


def _sizes(abstraction, t: int = T) -> str:
    return (f"T={t}, d={len(abstraction.columns)} columns {list(abstraction.columns)}, "
            f"m={abstraction.num_features}")


def _features(abstraction, states) -> np.ndarray:
    return np.asarray(abstraction.features(jnp.asarray(states, dtype=jnp.float64)))


def _toml_table(abstraction) -> dict:
    """``abstraction.config`` without ``None`` values (TOML has no null: None means unset, as
    :meth:`cst_bayes.CSTConfig.to_toml` writes it)."""
    return {k: v for k, v in abstraction.config.items() if v is not None}


def _rebuilt(abstraction):
    table = tomllib.loads(tomli_w.dumps(_toml_table(abstraction)))
    return type(abstraction).from_config(table)


@float64
def features_match_declared_count(abstraction, rng) -> str:
    prop = "features_match_declared_count"
    m = abstraction.num_features
    if isinstance(m, bool) or not isinstance(m, int | np.integer) or m < 1:
        fail(prop, _sizes(abstraction), f"num_features is {m!r}, expected an integer >= 1")
    checked = []
    for t in (T, 1):
        states = _states(abstraction, rng, t)
        abstraction.check_states(states)
        phi = _features(abstraction, states)
        sizes = _sizes(abstraction, t)
        if phi.shape != (t, m):
            fail(prop, sizes, f"features returned shape {phi.shape}, expected (T, num_features) "
                              f"= {(t, m)}")
        if not np.all(np.isfinite(phi)):
            fail(prop, sizes, f"features are not finite inside the declared ranges "
                              f"({int(np.sum(~np.isfinite(phi)))} values)")
        checked.append(str(phi.shape))
    where = "inside the declared ranges, ends included" if _ranges(abstraction) is not None \
        else "on standard normal states"
    return f"shapes {', '.join(checked)} = (T, {m}), finite {where}"


@float64
def out_of_range_rejected_unless_clip(abstraction, rng) -> str:
    prop = "out_of_range_rejected_unless_clip"
    ranges = _ranges(abstraction)
    if ranges is None:
        raise CheckSkipped(f"{prop}: the abstraction declares no ranges")
    if getattr(abstraction, "clip", False):
        abstraction = abstraction.with_options(clip=False)
    sizes = _sizes(abstraction)
    base = _states(abstraction, rng)
    cases = 0
    for j, column in enumerate(abstraction.columns):
        lo, hi = ranges[j]
        for value in (hi + 0.1 * (hi - lo), lo - 0.1 * (hi - lo)):
            states = base.copy()
            states[T // 2, j] = value
            try:
                abstraction.check_states(states)
            except DemonstrationError as exc:
                if column not in str(exc):
                    fail(prop, sizes, f"column {column!r} = {value:g} outside [{lo:g}, {hi:g}] "
                                      f"raised an error that does not name the column: {exc}")
            except Exception as exc:
                fail(prop, sizes, f"column {column!r} = {value:g} outside [{lo:g}, {hi:g}] "
                                  f"raised {type(exc).__name__}({exc}), expected a "
                                  "DemonstrationError naming the column")
            else:
                fail(prop, sizes, f"column {column!r} = {value:g} outside its declared range "
                                  f"[{lo:g}, {hi:g}] was accepted (expected a "
                                  "DemonstrationError naming the column, unless clip)")
            cases += 1
    if "clip" not in abstraction.option_names():
        return f"{cases} out-of-range values rejected by column; no clip option"
    clipped = abstraction.with_options(clip=True)
    states = base.copy()
    states[T // 2] = ranges[:, 1] + 0.1 * (ranges[:, 1] - ranges[:, 0])
    states[T // 3] = ranges[:, 0] - 0.1 * (ranges[:, 1] - ranges[:, 0])
    clipped.check_states(states)
    out = assert_close(prop, sizes, "clip=True features of out-of-range states vs of the "
                       "states clipped to the ranges", _features(clipped, states),
                       _features(clipped, np.clip(states, ranges[:, 0], ranges[:, 1])), 1e-12,
                       1e-12)
    return f"{cases} out-of-range values rejected by column; with clip: {out}"


@float64
def deterministic(abstraction, rng) -> str:
    prop = "deterministic"
    states = _states(abstraction, rng)
    first, second = _features(abstraction, states), _features(abstraction, states)
    out = assert_close(prop, _sizes(abstraction), "features of the same states twice", second,
                       first, 0.0)
    again = _features(_rebuilt(abstraction), states)
    assert_close(prop, _sizes(abstraction), "features of a rebuilt copy", again, first, 0.0)
    return f"{out} (and equal for a copy rebuilt from its config)"


@float64
def jittable(abstraction, rng) -> str:
    prop = "jittable"
    traces = [0]

    def counted(states):
        traces[0] += 1
        return abstraction.features(states)

    fn = jax.jit(counted)
    a, b = _states(abstraction, rng), _states(abstraction, rng)
    sizes = _sizes(abstraction)
    try:
        jitted = np.asarray(fn(jnp.asarray(a)))
    except Exception as exc:  # a host-side conversion, Python control flow on values, ...
        fail(prop, sizes, f"features cannot be jitted: {type(exc).__name__}: "
                          f"{str(exc).splitlines()[0]}")
    out = assert_close(prop, sizes, "jit features vs eager", jitted, _features(abstraction, a),
                       0.0, REL_JIT)
    fn(jnp.asarray(b))
    if traces[0] != 1:
        fail(prop, sizes, f"features traced {traces[0]} times for equal shapes, expected 1")
    stacked = jnp.asarray(np.stack([a, b]))
    batch = np.asarray(jax.vmap(abstraction.features)(stacked))
    assert_close(prop, sizes, "vmap features vs one by one", batch,
                 np.stack([_features(abstraction, a), _features(abstraction, b)]), 0.0, REL_JIT)
    return f"one trace; {out}; vmap agrees"


@float64
def from_config_round_trip(abstraction, rng) -> str:
    prop = "from_config_round_trip"
    sizes = _sizes(abstraction)
    try:
        text = tomli_w.dumps(_toml_table(abstraction))
    except (TypeError, ValueError) as exc:
        fail(prop, sizes, f"config {abstraction.config!r} is not TOML: {exc}")
    again = type(abstraction).from_config(tomllib.loads(text))
    if tomli_w.dumps(_toml_table(again)) != text:
        fail(prop, sizes, f"config changed in the round trip: {abstraction.config!r} -> "
                          f"{again.config!r}")
    states = _states(abstraction, rng)
    out = assert_close(prop, sizes, "features after the round trip",
                       _features(again, states), _features(abstraction, states), 0.0)
    rejected = check_rejects_unknown_key(prop, sizes, type(abstraction).from_config,
                                         abstraction.config)
    return f"{sorted(abstraction.config)} through TOML; {out}; {rejected}"


@float64
def names_its_columns(abstraction, rng) -> str:
    from cst_bayes.abstraction import AbstractionLibrary
    from cst_bayes.demonstration import Demonstration

    prop = "names_its_columns"
    sizes = _sizes(abstraction)
    cols = abstraction.columns
    if not isinstance(cols, tuple) or not all(isinstance(c, str) and c for c in cols) \
            or len(set(cols)) != len(cols):
        fail(prop, sizes, f"columns is {cols!r}, expected a tuple of distinct names")
    if list(cols) != list(abstraction.config.get("columns", [])):
        fail(prop, sizes, f"columns {list(cols)} differ from config['columns'] "
                          f"{abstraction.config.get('columns')!r}")
    states = _states(abstraction, rng)
    frame = {c: states[:, j] for j, c in enumerate(cols)}
    frame["decoy_column"] = rng.normal(size=T) * 1e6  # read by no one
    frame["reward"] = -np.ones(T)
    order = list(frame)[::-1]  # the frame's column order differs from the abstraction's
    demo = Demonstration(pd.DataFrame(frame)[order], name="kit")
    got = np.asarray(AbstractionLibrary([abstraction]).features(demo))[:, 0, :]
    out = assert_close(prop, sizes, "library features read by column name vs features(states)",
                       got, _features(abstraction, states), 0.0)
    return f"reads {list(cols)} by name; {out}"


_TOL_TEXT = {
    "features_match_declared_count": "exact shape, finite",
    "out_of_range_rejected_unless_clip": "an error naming the column; clip: 1e-12",
    "deterministic": "bitwise equal",
    "jittable": f"1 trace; {REL_JIT:g} relative",
    "from_config_round_trip": "equal config, bitwise equal features",
    "names_its_columns": "bitwise equal",
}


def abstraction_checks() -> list[Check]:
    """Every abstraction property, in the order :func:`check_abstraction` runs them."""
    fns = [features_match_declared_count, out_of_range_rejected_unless_clip, deterministic,
           jittable, from_config_round_trip, names_its_columns]
    return [Check(f.__name__, f, _TOL_TEXT[f.__name__]) for f in fns]
