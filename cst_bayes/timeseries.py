"""Changepoints of a time series in one call, with a preset that needs no tuning.

:func:`changepoints` is the entry for users who come from ruptures or R's changepoint: an array,
a pandas Series or a DataFrame in, the segment starts, a table of segments and the posterior
probability of a change at each step out. It builds the configuration itself from a **preset**:

``"timeseries"``
    The series is standardised by a robust noise scale (its median, and the normal-consistent
    MAD of its step-to-step changes, :func:`cst_bayes.priors.robust_noise_variance`), so every
    setting below is in units of the noise. Two abstractions explain each segment: a constant
    ``level`` and a ``trend`` linear in time. The noise prior (``sigma2_v``, ``beta_v``) and the
    expected segment length are fitted to the series by maximising its marginal likelihood
    (:func:`cst_bayes.fit_hyperparameters`); the weight precision is ``delta = 1e-2`` (a
    segment's level or slope of up to about ten noise sds is a priori unremarkable). With
    several columns the segments regress them jointly (the ``mniw`` model, an inverse-Wishart
    noise prior centred on the identity, which standardisation makes the noise's scale) and
    only the expected length is fitted.

The result's segments are in the input's units and carry its index labels (timestamps, years).
:class:`~cst_bayes.ChangepointDetector` (:mod:`cst_bayes.estimator`) wraps the call as a
scikit-learn estimator with ruptures' ``fit(y).predict()`` convention.
"""

from __future__ import annotations

import dataclasses
import json
from collections.abc import Mapping
from typing import Any

import numpy as np
import pandas as pd

from cst_bayes.errors import ConfigError, DemonstrationError

__all__ = ["METHODS", "PRESETS", "ChangepointResult", "changepoints"]

PRESETS: dict[str, dict[str, Any]] = {
    "timeseries": {
        "delta": 1e-2,
        "sigma2_v": "auto",
        "beta_v": "auto",
        "expected_length": "auto",
        "max_particles": 120,
        "resample_to": 60,
    },
}
"""The presets' ``[cst]`` settings (for one column; see the module docstring)."""

METHODS = ("exact", "online")
_TIME = "__time__"
_STEP = "__step__"
_ABSTRACTIONS = (
    {"name": "level", "columns": [], "basis": "constant"},
    {"name": "trend", "columns": [_TIME], "basis": "polynomial", "order": 1,
     "ranges": [[0.0, 1.0]]},
)


@dataclasses.dataclass(frozen=True)
class ChangepointResult:
    """The changepoints of a series.

    Attributes:
        locations: ``(K,)`` int positions (0-based) where a new segment starts, after 0.
        segments: one row per segment: ``start``, ``end`` (exclusive positions), ``n``,
            ``first``/``last`` (the input's index labels of its first and last step),
            ``model`` (the abstraction: ``level`` or ``trend``), ``mean`` (the fitted mean over
            the segment), ``value_start``/``value_end`` (the fitted value at its first and last
            step) and ``slope`` (per step), in the input's units; per column with several.
        log_map: the log joint probability of the segmentation and the (standardised) data.
        changepoint_prob: ``(T,)`` posterior probability that a segment starts at each step
            (``method="exact"``; None for ``"online"``).
        config: the configuration used, every fitted value written in
            (:class:`~cst_bayes.CSTConfig`).
        center: the values subtracted before segmenting, one per column.
        scale: the robust noise scales divided by, one per column.
        method: ``"exact"`` or ``"online"``.
        index: the input's index.
    """

    locations: np.ndarray
    segments: pd.DataFrame
    log_map: float
    changepoint_prob: np.ndarray | None
    config: Any
    center: np.ndarray
    scale: np.ndarray
    method: str
    index: pd.Index

    @property
    def breakpoints(self) -> list[int]:
        """ruptures' convention: the end of every segment, the series' length last."""
        return [*(int(x) for x in self.locations), len(self.index)]

    def to_dict(self) -> dict[str, Any]:
        """A JSON-ready dict: locations, labels, segments, log MAP, posterior, config."""
        seg = self.segments.copy()
        for col in ("first", "last"):
            seg[col] = [_label(v) for v in seg[col]]
        return {
            "locations": [int(x) for x in self.locations],
            "labels": [_label(self.index[int(x)]) for x in self.locations],
            "segments": json.loads(seg.to_json(orient="records")),
            "log_map": self.log_map,
            "method": self.method,
            "changepoint_prob": None if self.changepoint_prob is None
            else [float(x) for x in self.changepoint_prob],
            "center": [float(x) for x in self.center],
            "scale": [float(x) for x in self.scale],
            "config": self.config.to_dict(),
        }

    def to_json(self) -> str:
        """:meth:`to_dict` as JSON text."""
        return json.dumps(self.to_dict(), indent=1, default=_label)

    def __repr__(self) -> str:
        return (f"ChangepointResult({len(self.locations)} changes at "
                f"{[_label(self.index[int(x)]) for x in self.locations]}, method={self.method!r})")


def _label(value: Any) -> Any:
    """An index label as JSON: numbers as numbers, anything else (timestamps) as text."""
    if isinstance(value, np.integer | int) and not isinstance(value, bool):
        return int(value)
    if isinstance(value, np.floating | float):
        return float(value)
    return str(value)


def _as_frame(y: Any) -> pd.DataFrame:
    """The series as a numeric DataFrame (one column per signal), index kept."""
    if isinstance(y, pd.Series):
        frame = y.to_frame(name=str(y.name) if y.name is not None else "y")
    elif isinstance(y, pd.DataFrame):
        frame = y.copy()
        frame.columns = [str(c) for c in frame.columns]
    else:
        arr = np.asarray(y)
        if arr.ndim == 1:
            frame = pd.DataFrame({"y": arr})
        elif arr.ndim == 2:
            frame = pd.DataFrame(arr, columns=[f"y{i}" for i in range(arr.shape[1])])
        else:
            raise DemonstrationError(f"y: expected a 1-D or 2-D array (steps x columns), got "
                                     f"shape {arr.shape}")
    if frame.shape[1] == 0:
        raise DemonstrationError("y has no columns")
    if frame.columns.duplicated().any():
        raise DemonstrationError(f"y has duplicate column names {list(frame.columns)}")
    for col in frame.columns:
        if not pd.api.types.is_numeric_dtype(frame[col]) or pd.api.types.is_bool_dtype(
                frame[col]):
            raise DemonstrationError(f"y: column {col!r} is not numeric "
                                     f"(dtype {frame[col].dtype})")
        values = frame[col].to_numpy(dtype=float)
        bad = np.flatnonzero(~np.isfinite(values))
        if bad.size:
            raise DemonstrationError(f"y: column {col!r} is NaN or infinite at position "
                                     f"{int(bad[0])} (label {frame.index[int(bad[0])]!r}); "
                                     "drop or fill such steps first")
    if len(frame) < 3:
        raise DemonstrationError(f"y has {len(frame)} steps; changepoints need at least 3")
    return frame


def _standardised(frame: pd.DataFrame) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    from cst_bayes.priors import robust_noise_variance

    values = frame.to_numpy(dtype=float)
    center = np.median(values, axis=0)
    scale = np.empty(values.shape[1])
    for j, col in enumerate(frame.columns):
        try:
            scale[j] = np.sqrt(robust_noise_variance([values[:, j]]))
        except ConfigError as exc:
            raise DemonstrationError(f"y: column {col!r}: {exc}") from exc
    return (values - center) / scale, center, scale


def _config(preset: str, columns: list[str], overrides: Mapping[str, Any],
            period: float | None = None, harmonics: int = 2):
    from cst_bayes.config import CSTConfig

    if preset not in PRESETS:
        raise ConfigError(f"preset {preset!r} is unknown; presets: {sorted(PRESETS)}")
    settings = {**PRESETS[preset], "gamma": 0.0}
    if len(columns) > 1:  # a joint regression of the columns: mniw, identity noise scale
        d = len(columns)
        for key in ("sigma2_v", "beta_v"):
            settings.pop(key)
        settings.update(model="mniw", targets=list(columns), nu=float(d + 2), psi=1.0)
    settings.update(overrides)
    abstractions = list(_ABSTRACTIONS)
    if period is not None:
        abstractions.append({"name": "seasonal", "columns": [_STEP], "basis": "seasonal",
                             "period": period, "harmonics": harmonics})
    return CSTConfig.from_settings(settings, reward_column=columns[0],
                                   abstractions=tuple(abstractions))


def _segment_table(frame, std, scale, center, segs, phi, names, delta) -> pd.DataFrame:
    """Per segment: the posterior-mean fit (ridge with ``delta``, gamma = 0, on the segment's
    own features ``phi`` ``(T, Q, m)``) in input units."""
    T = len(frame)
    rows = []
    single = frame.shape[1] == 1
    for s, e, name in segs:
        x = phi[s:e, names.index(name)]
        w = np.linalg.solve(x.T @ x + delta * np.eye(x.shape[1]), x.T @ std[s:e])
        fitted = (x @ w) * scale + center  # (n, columns)
        row: dict[str, Any] = {"start": s, "end": e, "n": e - s, "first": frame.index[s],
                               "last": frame.index[e - 1], "model": name}
        for j, col in enumerate(frame.columns):
            tag = "" if single else f"{col}_"
            # the trend's coefficient of t in [0, 1], per step; no trend term: 0
            slope = float(w[1, j] * scale[j] / max(T - 1, 1)) if name == "trend" else 0.0
            row.update({f"{tag}mean": float(fitted[:, j].mean()),
                        f"{tag}value_start": float(fitted[0, j]),
                        f"{tag}value_end": float(fitted[-1, j]), f"{tag}slope": slope})
        rows.append(row)
    return pd.DataFrame(rows)


def changepoints(y: Any, preset: str = "timeseries", method: str = "exact",
                 seed: int | None = None, period: float | None = None, harmonics: int = 2,
                 **overrides: Any) -> ChangepointResult:
    """Find the changepoints of a time series.

    Args:
        y: the series: a 1-D array, a pandas Series, a 2-D array or a DataFrame (several
            columns segmented jointly); every value finite, at least 3 steps.
        preset: the settings (module docstring); ``"timeseries"``.
        method: ``"exact"`` (the exact MAP segmentation and the exact posterior probability of
            a change at each step: ``O(T^2)``, seconds for a few thousand steps) or
            ``"online"`` (the particle filter, Figure 4: linear in ``T``; no posterior).
        seed: the online detector's seed (default 0).
        period: a known period, in steps (12 for monthly data with a yearly cycle): adds a
            third segment model, ``seasonal``, a level plus ``harmonics`` harmonics of it
            (:class:`~cst_bayes.abstractions.seasonal.Seasonal`), so that the seasonal swing
            is not read as changes.
        harmonics: harmonics of ``period`` in the seasonal model (default 2).
        **overrides: ``[cst]`` settings that replace the preset's (``expected_length=50``,
            ``sigma2_v=1.0, beta_v=1.0``, ``max_particles``, ...), in standardised units.

    Returns:
        A :class:`ChangepointResult`.

    Raises:
        DemonstrationError: ``y`` is not a finite numeric series of at least 3 steps, or has no
            noise to scale by (constant or coarsely quantised steps).
        ConfigError: an unknown preset, method or setting.

    Example: two level shifts in unit noise.

    >>> import numpy as np
    >>> from cst_bayes import changepoints
    >>> rng = np.random.default_rng(0)
    >>> y = np.r_[np.zeros(100), 3 * np.ones(100), -np.ones(100)] + rng.normal(0, 1, 300)
    >>> result = changepoints(y)
    >>> result.locations.tolist()
    [100, 200]
    >>> result.segments[["start", "end", "model", "mean"]].round(2)
       start  end  model  mean
    0      0  100  level  0.08
    1    100  200  level  2.95
    2    200  300  level -1.14
    """
    from cst_bayes.demonstration import Demonstration
    from cst_bayes.hyperparameters import resolve_auto
    from cst_bayes.segmentation.pipeline import segment
    from cst_bayes.segmentation.posterior import SegmentationPosterior

    if method not in METHODS:
        raise ConfigError(f"method must be one of {list(METHODS)}, got {method!r}")
    frame = _as_frame(y)
    std, center, scale = _standardised(frame)
    columns = [f"c{j}" for j in range(std.shape[1])]
    data = pd.DataFrame(std, columns=columns)
    data[_TIME] = np.arange(len(frame)) / max(len(frame) - 1, 1)
    data[_STEP] = np.arange(len(frame), dtype=float)
    config = _config(preset, columns, overrides, period, harmonics)
    demo = Demonstration(data, reward=columns[0], name="series")
    config = resolve_auto(config, [demo]).resolved([demo])
    prob = None
    if method == "exact":
        post = SegmentationPosterior.from_config(config, demo)
        segs, log_map = post.map_segments, post.map_log
        prob = np.asarray(post.changepoint_prob)
    else:
        chain = segment(demo, config, method="online", seed=seed)
        segs = [(s.start, s.end, s.abstraction) for s in chain.segments]
        log_map = float(chain.log_map)
    delta = float(config.model_options.get("delta", 1e-4))
    library = config.build_library()
    phi = np.asarray(library.features(demo))
    table = _segment_table(frame, std, scale, center, segs, phi, list(library.names), delta)
    return ChangepointResult(locations=np.asarray([s for s, _, _ in segs[1:]], dtype=int),
                             segments=table, log_map=float(log_map), changepoint_prob=prob,
                             config=config, center=center, scale=scale, method=method,
                             index=frame.index)
