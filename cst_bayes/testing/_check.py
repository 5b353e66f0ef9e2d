"""One property of the conformance kit: a named check, its result, and the comparison helper.

A check is a function ``fn(plugin, rng) -> str`` that returns a one-line summary of the
numbers it compared, raises :class:`AssertionError` (the property fails) or
:class:`CheckSkipped` (the property does not apply to this plugin, with the reason).
"""

from __future__ import annotations

import dataclasses
import unittest
from collections.abc import Callable
from typing import Any

import numpy as np

__all__ = ["Check", "CheckResult", "CheckSkipped", "assert_close", "fail"]


class CheckSkipped(unittest.SkipTest):
    """The property does not apply to this plugin (pytest reports it as skipped)."""


@dataclasses.dataclass(frozen=True)
class CheckResult:
    """The outcome of one property: ``status`` is ``"pass"``, ``"fail"`` or ``"skip"``."""

    name: str
    status: str
    detail: str

    def line(self) -> str:
        """``PASS name: detail`` (what ``cst-bayes check-plugin`` prints)."""
        return f"{self.status.upper():4s} {self.name}: {self.detail}"


@dataclasses.dataclass(frozen=True)
class Check:
    """A named property. Calling it runs it: ``check(plugin, rng=0) -> detail``.

    Attributes:
        name: the property's name (a pytest id).
        fn: ``fn(plugin, rng: numpy.random.Generator) -> str``.
        tolerance: the tolerance it uses and why, in words (documentation and reports).
    """

    name: str
    fn: Callable[[Any, np.random.Generator], str]
    tolerance: str = ""

    def __call__(self, plugin: Any, rng: int = 0) -> str:
        return self.fn(plugin, np.random.default_rng(rng))

    def run(self, plugin: Any, rng: int = 0) -> CheckResult:
        """Run it, turning its outcome into a :class:`CheckResult` (never raising for a
        failed property; any other exception is reported as a failure too, by type)."""
        try:
            detail = self(plugin, rng)
        except CheckSkipped as exc:
            return CheckResult(self.name, "skip", str(exc))
        except AssertionError as exc:
            return CheckResult(self.name, "fail", " ".join(str(exc).split()))
        except Exception as exc:  # a crash inside a property is a failure of that property
            return CheckResult(self.name, "fail",
                               f"{self.name}: raised {type(exc).__name__}: "
                               f"{' '.join(str(exc).split())}")
        return CheckResult(self.name, "pass", detail)

    def __repr__(self) -> str:
        return f"Check({self.name!r})"


def fail(prop: str, sizes: str, message: str) -> None:
    """Raise the :class:`AssertionError` of property ``prop`` with the sizes used."""
    raise AssertionError(f"{prop} [{sizes}]: {message}")


def assert_close(prop: str, sizes: str, what: str, got: Any, want: Any, atol: float,
                 rtol: float = 0.0) -> str:
    """Assert ``|got - want| <= atol + rtol * max|want|`` element-wise (both finite).

    Raises:
        AssertionError: naming the property, the sizes, the quantity, the two numbers that
            differ most and the tolerance.

    Returns:
        A one-line summary: the largest difference and the tolerance.
    """
    g = np.asarray(got, dtype=float)
    w = np.asarray(want, dtype=float)
    if g.shape != w.shape:
        fail(prop, sizes, f"{what}: shapes differ, got {g.shape}, expected {w.shape}")
    tol = atol + rtol * (float(np.max(np.abs(w))) if w.size and np.all(np.isfinite(w)) else 0.0)
    if g.size == 0:
        return f"{what}: empty"
    diff = np.abs(g - w)
    bad = ~(np.isfinite(g) & np.isfinite(w))
    i = int(np.argmax(np.where(bad, np.inf, diff)))
    gi, wi = float(g.reshape(-1)[i]), float(w.reshape(-1)[i])
    err = float(diff.reshape(-1)[i]) if not bad.any() else float("nan")
    index = tuple(int(k) for k in np.unravel_index(i, g.shape))
    where = "" if g.ndim == 0 else f" at index {index}"
    if bad.any() or err > tol:
        fail(prop, sizes, f"{what}{where}: got {gi:.17g}, expected {wi:.17g}, |diff| = "
                          f"{err:.3g} > tolerance {tol:.3g} (atol {atol:g}, rtol {rtol:g})")
    return f"{what}: max |diff| {err:.2g} <= {tol:.2g}"


def check_rejects_unknown_key(prop: str, sizes: str, build: Callable[[dict], Any],
                              table: dict[str, Any]) -> str:
    """``build(table + {unknown: 1})`` must raise a ConfigError that names the unknown key."""
    from cst_bayes.errors import ConfigError

    bad_key = "no_such_option"
    try:
        build({**table, bad_key: 1.0})
    except ConfigError as exc:
        if bad_key not in str(exc):
            fail(prop, sizes, f"an unknown key gave ConfigError({str(exc)!r}), which does not "
                              f"name {bad_key!r}")
    else:
        fail(prop, sizes, f"from_config accepted the unknown key {bad_key!r}")
    return "unknown key rejected by name"
