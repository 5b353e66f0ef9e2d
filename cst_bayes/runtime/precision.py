"""Float64 for the library's own computations, without touching the caller's JAX setting.

The statistics need double precision (Eq. 12's log-determinants and residuals of near-exact
fits), but ``import cst_bayes`` must not flip ``jax_enable_x64`` for the whole process. Every
public function that computes with JAX is wrapped in :func:`float64`: it runs inside
``jax.enable_x64(True)`` and restores the caller's setting on return (or exception). Results
are JAX or NumPy arrays in float64 either way.

Calling a plugin's pure functions directly (``model.log_evidence(...)``) runs in the caller's
precision: they are meant to be traced inside the engine. Wrap such calls in
``with jax.enable_x64(True):`` when you make them yourself.

The wrapper is also the library's one entry point into JAX, so it turns on the persistent
compilation cache on the first call (:func:`cst_bayes.runtime.compile_cache.ensure`; a no-op after
that, and never at import) and sets XLA's CPU scheduler for tiny ops while no JAX backend exists yet
(:func:`cst_bayes.runtime.xla_cpu.ensure`).
"""

from __future__ import annotations

import functools
from collections.abc import Callable
from typing import TypeVar

import jax

from cst_bayes.runtime import compile_cache, xla_cpu

__all__ = ["float64"]

F = TypeVar("F", bound=Callable)


def float64(fn: F) -> F:
    """Run ``fn`` with 64-bit JAX types enabled, scoped to the call.

    >>> import jax, jax.numpy as jnp
    >>> @float64
    ... def zeros():
    ...     return jnp.zeros(2)
    >>> before = jax.config.jax_enable_x64
    >>> str(zeros().dtype), jax.config.jax_enable_x64 == before
    ('float64', True)
    """

    @functools.wraps(fn)
    def wrapper(*args, **kwargs):
        xla_cpu.ensure()
        compile_cache.ensure()
        if jax.config.jax_enable_x64:
            return fn(*args, **kwargs)
        with jax.enable_x64(True):
            return fn(*args, **kwargs)

    return wrapper  # type: ignore[return-value]
