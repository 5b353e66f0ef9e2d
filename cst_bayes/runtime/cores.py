"""The cores this process may use, and a map over them in threads.

The detector's compiled kernels release Python's GIL while they run and, with XLA's scheduler
set for tiny ops (:mod:`cst_bayes.runtime.xla_cpu`), each runs on one core. So independent kernels
in two threads use two cores: :func:`thread_map` segments the demonstrations of
:func:`~cst_bayes.segmentation.pipeline.segment_many` (one batch per thread) and of
:func:`~cst_bayes.trees.build.build_tree` side by side (benchmarks/README.md has the
figures).

:func:`available` is the number of cores the process may run on (its CPU affinity), or the
environment variable ``CST_BAYES_THREADS`` (a positive integer; ``1`` runs everything in the
calling thread). Results never depend on it: every demonstration has its own PRNG key and its
own computation.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Iterable, Sequence
from typing import TypeVar

from cst_bayes.errors import ConfigError

__all__ = ["ENV", "available", "thread_map", "split"]

ENV = "CST_BAYES_THREADS"
"""The environment variable that sets :func:`available`."""

T = TypeVar("T")
R = TypeVar("R")


def available() -> int:
    """Threads to use: ``CST_BAYES_THREADS``, else the cores in the process's CPU affinity.

    Raises:
        ConfigError: ``CST_BAYES_THREADS`` is not a positive integer.
    """
    raw = os.environ.get(ENV)
    if raw is not None:
        try:
            n = int(raw)
        except ValueError:
            n = 0
        if n < 1:
            raise ConfigError(f"{ENV} must be a positive number of threads, got {raw!r}")
        return n
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # pragma: no cover - platforms without affinity
        return os.cpu_count() or 1


def thread_map(fn: Callable[[T], R], items: Iterable[T], workers: int | None = None) -> list[R]:
    """``[fn(x) for x in items]``, in up to ``workers`` threads (default :func:`available`).

    The order of the results is the order of ``items``; an exception in any call is raised
    here (the first in item order). JAX's ``jax_enable_x64`` is a per-thread setting; each
    call runs with the caller's (the library's float64 scope reaches into the threads).
    """
    items = list(items)
    workers = available() if workers is None else int(workers)
    if workers <= 1 or len(items) <= 1:
        return [fn(x) for x in items]
    from concurrent.futures import ThreadPoolExecutor

    import jax

    x64 = bool(jax.config.jax_enable_x64)

    def call(x: T) -> R:
        with jax.enable_x64(x64):
            return fn(x)

    with ThreadPoolExecutor(max_workers=min(workers, len(items))) as pool:
        return list(pool.map(call, items))


def split(items: Sequence[T], parts: int) -> list[list[T]]:
    """``items`` in ``parts`` contiguous runs of near-equal length (none empty)."""
    parts = max(1, min(int(parts), len(items)))
    size, extra = divmod(len(items), parts)
    out, lo = [], 0
    for k in range(parts):
        hi = lo + size + (k < extra)
        out.append(list(items[lo:hi]))
        lo = hi
    return out
