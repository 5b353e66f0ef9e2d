"""The Fourier basis for linear value functions (Konidaris, Osentoski & Thomas 2011; Section 2.1).

The order-``n`` basis over ``d`` state variables scaled to [0, 1] has the ``(n + 1)^d`` functions
``phi_c(x) = cos(pi c . x)`` for every integer vector ``c`` in ``{0..n}^d`` (the paper's Eq. 1).
Gradient steps use a per-function learning rate ``alpha / ||c||`` (``alpha`` for ``c = 0``), as
that paper recommends, so that high-frequency functions move less.

>>> import jax, numpy as np
>>> C = coefficients(2, 1)
>>> C.tolist()
[[0, 0], [0, 1], [1, 0], [1, 1]]
>>> with jax.enable_x64(True):  # float64 inputs; the learners pass their own precision
...     np.round(np.asarray(features(np.array([0.5, 0.0]), C)), 6).tolist()
[1.0, 1.0, 0.0, 0.0]

:func:`full_basis` computes the same numbers (for the whole basis, in the same order) from
``2 d`` trigonometric calls instead of ``(n + 1)^d``: ``cos(pi c . x)`` is the real part of
``prod_j exp(i pi c_j x_j)``, and each factor comes from ``cos(pi x_j)``, ``sin(pi x_j)`` by the
multiple-angle recurrence. Pinball's agents evaluate an order-3 basis over 4 variables (256
functions) about 10 times a learning step, which is where the saving matters
(``benchmarks/bench_options.py``; benchmarks/README.md has the figures).

>>> with jax.enable_x64(True):
...     x = np.array([0.3, 0.8])
...     bool(np.allclose(full_basis(x, 2), features(x, coefficients(2, 2))))
True
"""

from __future__ import annotations

import itertools

import jax.numpy as jnp
import numpy as np

__all__ = ["coefficients", "features", "full_basis", "rate_scale"]


def coefficients(d: int, order: int) -> np.ndarray:
    """``((order + 1)^d, d)`` integer frequency vectors, in lexicographic order."""
    if d < 1 or order < 0:
        raise ValueError(f"need d >= 1 and order >= 0, got d={d}, order={order}")
    return np.array(list(itertools.product(range(order + 1), repeat=d)), dtype=np.int64)


def features(x01, coeffs) -> jnp.ndarray:
    """``cos(pi C x)`` for a state ``x01`` ``(d,)`` already scaled to [0, 1]."""
    return jnp.cos(jnp.pi * (jnp.asarray(coeffs, x01.dtype) @ x01))


def full_basis(x01, order: int) -> jnp.ndarray:
    """The full Fourier basis of order ``order`` at ``x01`` ``(..., d)`` (scaled to [0, 1]):
    ``(..., (order + 1)^d)``, equal to ``features(x01, coefficients(d, order))`` up to rounding.

    ``exp(i pi k x_j)`` for ``k = 0..order`` comes from ``cos(pi x_j)``, ``sin(pi x_j)`` by the
    recurrence ``exp(i (k + 1) t) = exp(i k t) exp(i t)``; the basis is the real part of the
    outer product over the ``d`` variables, first variable slowest (the lexicographic order of
    :func:`coefficients`).

    A NumPy ``x01`` is computed in NumPy on the host (no JAX dispatch, nothing to compile for
    each new shape: the replay and initiation-set data come in many lengths); anything else in
    :mod:`jax.numpy`.
    """
    xp = np if isinstance(x01, np.ndarray) else jnp
    x01 = xp.asarray(x01)
    if order < 0 or x01.ndim < 1:
        raise ValueError(f"need order >= 0 and x01 of shape (..., d), got order={order}, "
                         f"shape {x01.shape}")
    t = np.pi * x01
    c1, s1 = xp.cos(t), xp.sin(t)
    re, im = [xp.ones_like(c1)], [xp.zeros_like(s1)]
    for _ in range(order):
        re, im = re + [re[-1] * c1 - im[-1] * s1], im + [re[-1] * s1 + im[-1] * c1]
    re, im = xp.stack(re, -1), xp.stack(im, -1)          # (..., d, order + 1)
    zr, zi = re[..., 0, :], im[..., 0, :]
    lead = x01.shape[:-1]
    for j in range(1, x01.shape[-1]):
        wr, wi = re[..., j, None, :], im[..., j, None, :]
        ar, ai = zr[..., :, None], zi[..., :, None]
        zr = (ar * wr - ai * wi).reshape(lead + (-1,))
        zi = (ar * wi + ai * wr).reshape(lead + (-1,))
    return zr


def rate_scale(coeffs) -> np.ndarray:
    """Per-function learning-rate factors ``1 / ||c||`` (1 for ``c = 0``)."""
    norms = np.linalg.norm(np.asarray(coeffs, float), axis=1)
    return np.where(norms > 0, 1.0 / np.where(norms > 0, norms, 1.0), 1.0)
