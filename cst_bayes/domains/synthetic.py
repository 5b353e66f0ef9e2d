"""Seeded synthetic demonstrations with known segmentations, for tests, notebooks and the demo.

* :func:`point_robot`: the paper's Figure 5 in the plane: a point robot drives to a door, a key
  and a lock in turn (or any sequence of named objects); it logs its distance and bearing to
  each, a reward of -1 per step, and its velocity command. With gamma = 1 the return truncated at
  a segment's end is linear in the distance to that segment's target, so each segment is best
  explained by its own object's abstraction.
* :func:`piecewise_linear`: an ordinary changepoint problem (gamma = 0, the signal as "reward"):
  a regression of the signal on a covariate whose coefficients jump at geometric intervals.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import pandas as pd

from cst_bayes.config import CSTConfig

__all__ = ["OBJECTS", "ROOM", "point_robot", "point_robot_config", "example_config",
           "piecewise_linear", "piecewise_linear_config"]

ROOM = (600.0, 400.0)
"""Width and height (cm) of the point robot's room."""

OBJECTS: dict[str, tuple[float, float]] = {
    "door": (120.0, 330.0),
    "key": (480.0, 300.0),
    "lock": (400.0, 60.0),
}
"""Default object positions (cm)."""

_DIST_RANGE = (0.0, float(np.hypot(*ROOM)))


def point_robot(
    seed: int,
    sequence: Sequence[str] = ("door", "key", "lock"),
    objects: dict[str, tuple[float, float]] | None = None,
    start: tuple[float, float] | None = None,
    speed: float = 6.0,
    stop_distance: float = 15.0,
    sensor_noise: float = 0.5,
    motion_noise: float = 0.3,
    wait_steps: int = 0,
) -> tuple[pd.DataFrame, list[tuple[int, int, str]]]:
    """A point robot visiting ``sequence`` of objects, logged at 8 Hz.

    Args:
        seed: seeds the start position (when ``start`` is None) and all noise.
        sequence: the objects to visit, in order.
        objects: name -> (x, y) in cm; defaults to :data:`OBJECTS`.
        start: the start position; default: random in the lower-left quarter of the room.
        speed: cm per step.
        stop_distance: a target is reached within this distance.
        sensor_noise: standard deviation (cm, and cm/100 rad) of the logged distances/bearings.
        motion_noise: standard deviation (cm) of each step's displacement.
        wait_steps: steps spent standing still after reaching the first object (a "wait skill",
            footnote 7; labelled ``"wait"`` in the truth).

    Returns:
        ``(frame, truth)``: columns ``x``, ``y``, ``vx``, ``vy``, ``reward`` and for each object
        ``{o}_dist``, ``{o}_angle`` (bearing in radians); ``truth`` is ``[(start, end, object)]``.
    """
    objects = dict(OBJECTS if objects is None else objects)
    unknown = [o for o in sequence if o not in objects]
    if unknown:
        raise ValueError(f"unknown object(s) {unknown}; known: {sorted(objects)}")
    rng = np.random.default_rng(seed)
    pos = np.array(start if start is not None else rng.uniform([30, 30], [250, 180]), float)
    rows, truth = [], []
    heading = 0.0

    def log(vel):
        nonlocal heading
        if np.linalg.norm(vel) > 1e-9:
            heading = float(np.arctan2(vel[1], vel[0]))
        row = {"x": pos[0], "y": pos[1], "vx": vel[0], "vy": vel[1], "reward": -1.0}
        for name, (ox, oy) in objects.items():
            d = np.hypot(ox - pos[0], oy - pos[1]) + rng.normal(0, sensor_noise)
            ang = np.arctan2(oy - pos[1], ox - pos[0]) - heading
            ang = (ang + np.pi) % (2 * np.pi) - np.pi + rng.normal(0, sensor_noise / 100)
            row[f"{name}_dist"] = float(np.clip(d, *_DIST_RANGE))
            row[f"{name}_angle"] = float(np.clip(ang, -np.pi, np.pi))
        rows.append(row)

    for i, name in enumerate(sequence):
        target = np.asarray(objects[name], float)
        begin = len(rows)
        while np.linalg.norm(target - pos) > stop_distance:
            direction = (target - pos) / np.linalg.norm(target - pos)
            vel = speed * direction
            log(vel)
            pos += vel + rng.normal(0, motion_noise, 2)
            pos = np.clip(pos, 0.0, ROOM)
        truth.append((begin, len(rows), name))
        if i == 0 and wait_steps:
            begin = len(rows)
            for _ in range(wait_steps):
                log(np.zeros(2))
            truth.append((begin, len(rows), "wait"))
    return pd.DataFrame(rows), truth


def point_robot_config(
    objects: Sequence[str] = tuple(OBJECTS), order: int = 2, **cst
) -> CSTConfig:
    """A config with one abstraction per object over (distance, bearing), Fourier basis.

    The default order is 2, not the paper's 1: over this room's distance range (0-721 cm) a
    1st-order Fourier basis bends too much to fit a return that is linear in distance, and long
    approach segments split in two (docs/paper.md, "Choices the paper leaves open").
    """
    abstractions = [
        {"name": name, "columns": [f"{name}_dist", f"{name}_angle"], "basis": "fourier",
         "order": order, "ranges": [list(_DIST_RANGE), [-np.pi, np.pi]]}
        for name in objects
    ]
    opts = {"delta": 1e-4, "gamma": 1.0, "sigma2_v": 4.0, "beta_v": 1e-4}
    opts.update({k: cst.pop(k) for k in list(cst) if k in ("delta", "gamma", "sigma2_v",
                                                          "beta_v", "u", "v")})
    kw = {"expected_length": 60.0, "max_particles": 120, "resample_to": 60, **cst}
    return CSTConfig(model_options=opts, abstractions=tuple(abstractions), **kw)


example_config = point_robot_config


def piecewise_linear(
    T: int, seed: int, mean_length: float = 150.0, noise: float = 1.0, min_length: int = 10
) -> tuple[pd.DataFrame, list[int]]:
    """A signal ``y_t = a_k + b_k x_t + noise`` whose coefficients jump at geometric times.

    Returns:
        ``(frame, changepoints)``: columns ``x`` (a covariate in [0, 1]) and ``signal``;
        ``changepoints`` are the true segment starts after 0.
    """
    rng = np.random.default_rng(seed)
    cps, t = [], 0
    while True:
        t += max(min_length, int(rng.geometric(1.0 / mean_length)))
        if t >= T - min_length:
            break
        cps.append(t)
    x = rng.uniform(0, 1, T)
    y = np.empty(T)
    bounds = [0, *cps, T]
    for s, e in zip(bounds[:-1], bounds[1:], strict=True):
        a, b = rng.normal(0, 5, 2)
        y[s:e] = a + b * x[s:e] + rng.normal(0, noise, e - s)
    return pd.DataFrame({"x": x, "signal": y}), cps


def piecewise_linear_config(mean_length: float = 150.0, **cst) -> CSTConfig:
    """Changepoint config for :func:`piecewise_linear`: gamma = 0, a linear basis in ``x``."""
    abstraction = {"name": "linear", "columns": ["x"], "basis": "polynomial", "order": 1}
    opts = {"delta": 1e-2, "gamma": 0.0, "sigma2_v": 1.0, "beta_v": 1.0}
    kw = {"expected_length": mean_length, "max_particles": 120, "resample_to": 60, **cst}
    return CSTConfig(model_options=opts, reward_column="signal", abstractions=(abstraction,), **kw)


def from_prior(
    T: int, seed: int, sigma2_v: float = 4.0, beta_v: float = 8.0, delta: float = 0.02,
    expected_length: float = 40.0,
) -> tuple[pd.DataFrame, list[int]]:
    """A signal drawn from the changepoint model itself, with known hyperparameters.

    The generative model that the exact posterior inverts (one ``constant`` abstraction,
    ``gamma = 0``): segment lengths geometric with ``p = 1/expected_length`` (the last one cut
    at ``T``); in each segment a noise variance ``sigma^2 ~ InvGamma(beta_v / 2, beta_v
    sigma2_v / 2)`` (footnote 4, :func:`cst_bayes.noise_prior`), a level ``w ~ N(0, sigma^2 /
    delta)`` and ``y_t = w + N(0, sigma^2)``. The data for testing
    :func:`cst_bayes.fit_hyperparameters`.

    Returns:
        ``(frame, changepoints)``: the column ``signal``; the true segment starts after 0.
    """
    rng = np.random.default_rng(seed)
    y = np.empty(T)
    cps, s = [], 0
    while s < T:
        e = min(T, s + int(rng.geometric(1.0 / expected_length)))
        s2 = beta_v * sigma2_v / rng.chisquare(beta_v)
        y[s:e] = rng.normal(0.0, np.sqrt(s2 / delta)) + rng.normal(0.0, np.sqrt(s2), e - s)
        if s > 0:
            cps.append(s)
        s = e
    return pd.DataFrame({"signal": y}), cps


def from_prior_config(**cst) -> CSTConfig:
    """The config of :func:`from_prior`'s model (``gamma = 0``, one constant abstraction); the
    keys of ``cst`` (numbers or ``"auto"``) go to ``[cst]``."""
    return CSTConfig.from_settings({"gamma": 0.0, **cst}, reward_column="signal",
                                   abstractions=({"name": "level", "columns": [],
                                                  "basis": "constant"},))
