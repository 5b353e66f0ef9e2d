"""A scikit-learn estimator for :func:`cst_bayes.changepoints`, in ruptures' form."""

from __future__ import annotations

from typing import Any

from sklearn.base import BaseEstimator

from cst_bayes.errors import ConfigError
from cst_bayes.timeseries import changepoints

__all__ = ["ChangepointDetector"]


class ChangepointDetector(BaseEstimator):
    """:func:`~cst_bayes.changepoints` as a scikit-learn estimator, in ruptures' form:
    ``fit(y).predict()``.

    Args:
        preset: as :func:`~cst_bayes.changepoints`.
        method: as :func:`~cst_bayes.changepoints`.
        seed: as :func:`~cst_bayes.changepoints`.
        overrides: a dict of ``[cst]`` settings, as :func:`~cst_bayes.changepoints`'s keywords.

    Attributes:
        result_: the :class:`ChangepointResult` of the last :meth:`fit`.

    >>> import numpy as np
    >>> rng = np.random.default_rng(1)
    >>> y = np.r_[np.zeros(100), 5 * np.ones(100)] + rng.normal(0, 1, 200)
    >>> ChangepointDetector().fit(y).predict()  # ruptures' breakpoints: segment ends
    [100, 200]
    """

    def __init__(self, preset: str = "timeseries", method: str = "exact",
                 seed: int | None = None, overrides: dict[str, Any] | None = None) -> None:
        self.preset = preset
        self.method = method
        self.seed = seed
        self.overrides = overrides

    def fit(self, X: Any, y: Any = None) -> ChangepointDetector:
        """Segment the series ``X`` (the ``y`` of :func:`~cst_bayes.changepoints`);
        scikit-learn's ``y`` is ignored: the problem is unsupervised."""
        self.result_ = changepoints(X, preset=self.preset, method=self.method, seed=self.seed,
                                    **(self.overrides or {}))
        return self

    def predict(self) -> list[int]:
        """The breakpoints of the fitted series: each segment's end, the length last."""
        if not hasattr(self, "result_"):
            raise ConfigError("ChangepointDetector.predict: call fit(y) first")
        return self.result_.breakpoints

    def fit_predict(self, X: Any, y: Any = None) -> list[int]:
        """:meth:`fit` then :meth:`predict`."""
        return self.fit(X).predict()
