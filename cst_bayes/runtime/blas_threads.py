"""One BLAS thread for the command line: the library's matrices are small.

The merge step factorises ``m x m`` matrices (``m`` = 36 or 216 for the Red Room's Fourier
bases) hundreds of times, the initiation classifiers run L-BFGS over 7,000 x 216 features,
and the ridge policies solve small systems. OpenBLAS splits each such call over all cores;
on a small machine that shares its cores with anything else, the hand-off between threads
costs far more than such small factorisations (benchmarks/README.md has the figures). JAX's
CPU linear algebra calls the same LAPACK, so the setting covers it too.

:func:`limit` caps the BLAS thread pools of the running process: ``OPENBLAS_NUM_THREADS`` for
the libraries not loaded yet (free when called first thing, as the command line does; loading
SciPy's OpenBLAS early to cap it would cost an import), ``threadpoolctl`` (which scikit-learn
already depends on) for those already loaded. The ``cst-bayes`` commands call it before they start
(:func:`cst_bayes.cli.guard.run_guarded`); the library itself never changes a caller's
thread pools: a notebook that wants the same can call ``cst_bayes.runtime.blas_threads.limit()``.

The environment variable ``CST_BAYES_BLAS_THREADS`` chooses: a number of threads (default
1), or ``off`` to leave the pools as they are (``OPENBLAS_NUM_THREADS`` and friends then
apply as usual).
"""

from __future__ import annotations

import os
import sys

__all__ = ["ENV", "limit"]

ENV = "CST_BAYES_BLAS_THREADS"
"""The environment variable: a thread count, or ``off``."""

_OFF = frozenset({"", "off", "none", "false", "no"})


def limit(threads: int | None = None) -> int | None:
    """Cap the process's BLAS thread pools.

    Args:
        threads: the cap; None reads :data:`ENV` (default 1).

    Returns:
        The cap applied, or None when :data:`ENV` is ``off``.

    Raises:
        ValueError: :data:`ENV` is neither a positive integer nor ``off``.
    """
    if threads is None:
        raw = os.environ.get(ENV, "1").strip().lower()
        if raw in _OFF:
            return None
        try:
            threads = int(raw)
        except ValueError:
            threads = 0
        if threads < 1:
            raise ValueError(f"{ENV} must be a positive number of threads or 'off', got "
                             f"{os.environ.get(ENV)!r}")
    # NumPy and SciPy each bring their own OpenBLAS (64- and 32-bit integers; JAX's CPU
    # LAPACK calls SciPy's). One loaded later reads the variable when it starts; one already
    # loaded is capped through threadpoolctl (which sees only libraries already loaded).
    os.environ["OPENBLAS_NUM_THREADS"] = str(threads)
    if "numpy" in sys.modules or "scipy" in sys.modules:
        from threadpoolctl import threadpool_limits

        threadpool_limits(limits=threads, user_api="blas")
    return threads
