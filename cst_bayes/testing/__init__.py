"""A conformance kit for plugin authors, in the spirit of scikit-learn's ``check_estimator``.

:func:`check_segment_model` and :func:`check_abstraction` run every property the engine relies
on (:mod:`.model_properties`, :mod:`.abstraction_properties`) and raise the first failure as an
:class:`AssertionError` naming the property, the sizes used, the two numbers compared and the
tolerance. :func:`parametrize_with_checks` makes each property its own pytest test::

    from cst_bayes.testing import parametrize_with_checks

    @parametrize_with_checks([MyModel(s2=0.5), MyBasis("b", ["x"], order=2)])
    def test_my_plugins(plugin, check):
        check(plugin)

``cst-bayes check-plugin NAME`` runs the kit on an installed plugin. A plugin may declare
``example_config``, the options (for an abstraction: the whole table, ``name`` and ``columns``
included) the command builds it from.
"""

from __future__ import annotations

from typing import Any

from cst_bayes.testing._check import Check, CheckResult, CheckSkipped

__all__ = ["Check", "CheckResult", "CheckSkipped", "abstraction_checks", "check_abstraction",
           "check_segment_model", "checks_for", "model_checks", "parametrize_with_checks",
           "run_checks"]


def model_checks() -> list[Check]:
    """The segment-model properties (see :mod:`cst_bayes.testing.model_properties`)."""
    from cst_bayes.testing.model_properties import model_checks as checks

    return checks()


def abstraction_checks() -> list[Check]:
    """The abstraction properties (see :mod:`cst_bayes.testing.abstraction_properties`)."""
    from cst_bayes.testing.abstraction_properties import abstraction_checks as checks

    return checks()


def checks_for(plugin: Any) -> list[Check]:
    """The properties that apply to ``plugin`` (a SegmentModel or an Abstraction instance).

    Raises:
        TypeError: ``plugin`` is neither (a class instead of an instance, say).
    """
    from cst_bayes.abstraction import Abstraction
    from cst_bayes.segment_model import SegmentModel

    if isinstance(plugin, SegmentModel):
        return model_checks()
    if isinstance(plugin, Abstraction):
        return abstraction_checks()
    raise TypeError(f"expected a SegmentModel or Abstraction instance, got {plugin!r}")


def run_checks(plugin: Any, *, rng: int = 0) -> list[CheckResult]:
    """Every property of ``plugin``, run to the end: one :class:`CheckResult` each."""
    return [check.run(plugin, rng) for check in checks_for(plugin)]


def _raise_first(results: list[CheckResult]) -> list[CheckResult]:
    failed = [r for r in results if r.status == "fail"]
    if failed:
        more = f" (also failed: {[r.name for r in failed[1:]]})" if failed[1:] else ""
        raise AssertionError(failed[0].detail + more)
    return results


def check_segment_model(model: Any, *, rng: int = 0) -> list[CheckResult]:
    """Run every segment-model property on ``model``.

    Returns:
        The results (passed or skipped, with the numbers) when none failed.

    Raises:
        AssertionError: the first failed property (its message names the property, the sizes,
            the numbers compared and the tolerance); later failures are listed by name.
    """
    from cst_bayes.segment_model import SegmentModel

    if not isinstance(model, SegmentModel):
        raise TypeError(f"check_segment_model needs a SegmentModel instance, got {model!r}")
    return _raise_first(run_checks(model, rng=rng))


def check_abstraction(abstraction: Any, *, rng: int = 0) -> list[CheckResult]:
    """Run every abstraction property on ``abstraction`` (see :func:`check_segment_model`)."""
    from cst_bayes.abstraction import Abstraction

    if not isinstance(abstraction, Abstraction):
        raise TypeError(f"check_abstraction needs an Abstraction instance, got {abstraction!r}")
    return _raise_first(run_checks(abstraction, rng=rng))


def _label(plugin: Any) -> str:
    name = getattr(plugin, "name", None)
    return type(plugin).__name__ + (f"[{name}]" if isinstance(name, str) else "")


def parametrize_with_checks(plugins: list[Any]):
    """A ``pytest.mark.parametrize`` over ``(plugin, check)``: one test id per property,
    ``"<Class>-<property>"`` (``<Class>#k`` when a class appears more than once). A property
    that does not apply raises :class:`CheckSkipped`, which pytest reports as a skip."""
    import pytest

    labels = [_label(p) for p in plugins]
    labels = [f"{lab}#{labels[:i].count(lab)}" if labels.count(lab) > 1 else lab
              for i, lab in enumerate(labels)]
    params = [pytest.param(p, c, id=f"{lab}-{c.name}")
              for p, lab in zip(plugins, labels, strict=True) for c in checks_for(p)]
    return pytest.mark.parametrize("plugin, check", params)
