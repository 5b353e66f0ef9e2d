"""A third-party plugin package, as someone outside the project would write it.

It is not installed: the test puts ``tests/plugins`` on ``sys.path``, where the
``cst_thirdparty-0.1.dist-info/entry_points.txt`` registers one entry in every group:
an abstraction, a segment model, a resampler, an overlap test and a command.
"""

from typing import NamedTuple

import jax.numpy as jnp
import numpy as np

from cst_bayes import Abstraction, ConfigError, SegmentModel


class Radial(Abstraction):
    """Gaussian bumps over the first state variable, plus a constant."""

    example_config = {"name": "bumps", "columns": ["x"], "centres": [0.0, 0.5, 1.0],
                      "width": 0.3}
    """What ``cst-bayes check-plugin radial`` builds it from."""

    def __init__(self, name, columns, motor=None, centres=(0.0, 1.0), width=1.0):
        super().__init__(name, columns, motor)
        if width <= 0:
            raise ConfigError(f"abstraction {name!r}: 'width' must be > 0, got {width!r}")
        self.centres = tuple(float(c) for c in centres)
        self.width = float(width)

    @property
    def num_features(self):
        return len(self.centres) + 1

    def features(self, states):
        d = states[:, :1] - jnp.asarray(self.centres)[None, :]
        return jnp.concatenate([jnp.ones_like(d[:, :1]), jnp.exp(-0.5 * (d / self.width) ** 2)],
                               axis=1)


class GaussStats(NamedTuple):
    A: jnp.ndarray
    b: jnp.ndarray
    yy: jnp.ndarray


class KnownNoiseRegression(SegmentModel):
    """y = Phi w + N(0, s2), w ~ N(0, t2 I), regressing the reward signal (gamma = 0)."""

    example_config = {"s2": 0.5, "t2": 4.0}
    """What ``cst-bayes check-plugin known_noise_regression`` builds it from."""
    separate_is_sum = True
    """Eq. 15 is the sum of the two evidences: no parameter is shared (the noise is known)."""

    def __init__(self, s2=1.0, t2=10.0):
        self.s2, self.t2 = float(s2), float(t2)

    def batch_stats(self, phi, reward):
        """The statistics from the data in one pass (the kit compares ``update`` with it)."""
        return GaussStats(phi.T @ phi, phi.T @ reward, reward @ reward)

    @classmethod
    def from_config(cls, table):
        bad = sorted(set(table) - {"s2", "t2"})
        if bad:
            raise ConfigError(f"unknown key(s) {bad} for KnownNoiseRegression; valid: ['s2', 't2']")
        return cls(**table)

    def init(self, m):
        return GaussStats(jnp.zeros((m, m)), jnp.zeros(m), jnp.zeros(()))

    def update(self, stats, phi_t, r_t):
        return GaussStats(stats.A + jnp.outer(phi_t, phi_t), stats.b + r_t * phi_t,
                          stats.yy + r_t**2)

    def log_evidence(self, stats, n):
        m = stats.A.shape[-1]
        ratio = self.s2 / self.t2
        M = stats.A + ratio * jnp.eye(m)
        _, logdet = jnp.linalg.slogdet(M)
        quad = stats.yy - stats.b @ jnp.linalg.solve(M, stats.b)
        return -0.5 * (n * jnp.log(2 * jnp.pi * self.s2) + logdet - m * jnp.log(ratio)
                       + quad / self.s2)

    def merge(self, a, b):
        return GaussStats(a.A + b.A, a.b + b.b, a.yy + b.yy)

    def log_evidence_separate(self, a, b, n_a, n_b):
        return self.log_evidence(a, n_a) + self.log_evidence(b, n_b)


TRACES = {"keep_heaviest": 0, "centroids_near": 0}
"""How often each function below ran (a resampler runs once per trace, under ``jit``)."""


def keep_heaviest(key, log_weights, alive, M):
    """A deterministic resampler (``cst_bayes.resamplers``): keep the ``M`` heaviest particles."""
    TRACES["keep_heaviest"] += 1
    lw = jnp.where(alive, log_weights, -jnp.inf)
    order = jnp.argsort(-lw)
    keep = jnp.zeros(lw.shape, bool).at[order[:M]].set(True) & alive
    return jnp.where(jnp.sum(alive) <= M, alive, keep)


def centroids_near(states_a, states_b, radius=0.5):
    """An overlap test (``cst_bayes.overlap_tests``): the centroids are within ``radius``."""
    TRACES["centroids_near"] += 1
    a, b = np.asarray(states_a, float), np.asarray(states_b, float)
    if len(a) == 0 or len(b) == 0:
        return False
    return bool(np.linalg.norm(a.mean(axis=0) - b.mean(axis=0)) <= radius)
