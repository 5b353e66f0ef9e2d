"""XLA's CPU scheduler, set for many tiny ops: run a program's ops one after another.

The detector's kernels are long ``lax.scan`` loops over tiny ops (an online step is a few
thousand flops). XLA's CPU runtime by default uses a *concurrency-optimised* scheduler that
runs independent ops of a step on different threads of its pool; on a 2-core machine the
hand-offs between cores cost more than the ops, and the same kernel runs at half its speed
unless the process is pinned to one core (``taskset -c 0``). Switching that scheduler off
(``--xla_cpu_enable_concurrency_optimized_scheduler=false``) makes the default as fast as
pinned, and it also speeds up the batch and the exact pass (``benchmarks/bench_kernel.py``;
benchmarks/README.md has the figures). Large ops (matrix products) keep their own intra-op
threads; only the interleaving of independent small ops changes. Results are bit-identical: the flag
changes the order ops are run in, not what they compute.

XLA reads ``XLA_FLAGS`` once, when JAX creates its first backend. So :func:`ensure`, called at
the library's first computation (by :func:`cst_bayes.runtime.precision.float64`, with the
compilation
cache) and by the CLI before anything else, appends the flag to ``XLA_FLAGS`` only while no
backend exists yet; after that it can only report that it came too late (:func:`status`).

The caller decides, in order:

1. ``XLA_FLAGS`` already naming ``xla_cpu_enable_concurrency_optimized_scheduler``: left as is;
2. the environment variable ``CST_BAYES_XLA_CPU=off`` (also ``0``, ``false``, ``no``, ``none``):
   nothing is changed;
3. otherwise the flag is appended.

A notebook or program that used JAX before its first call into cst_bayes can call
:func:`ensure` first thing, or set the flag in ``XLA_FLAGS`` itself.
"""

from __future__ import annotations

import os
import sys

__all__ = ["ENV", "FLAG", "ensure", "status"]

ENV = "CST_BAYES_XLA_CPU"
"""The environment variable that turns the setting off (``off``)."""

FLAG = "--xla_cpu_enable_concurrency_optimized_scheduler=false"
"""The flag appended to ``XLA_FLAGS``."""

_OFF = frozenset({"", "0", "off", "false", "no", "none"})
_state: dict[str, str | None] = {"status": None}


def _backends_exist() -> bool:
    try:
        from jax._src import xla_bridge
    except ImportError:  # pragma: no cover - a JAX without the module: assume the worst
        return True
    probe = getattr(xla_bridge, "backends_are_initialized", None)
    return True if probe is None else bool(probe())


def ensure() -> str:
    """Append :data:`FLAG` to ``XLA_FLAGS`` if no JAX backend exists yet (once per process).

    Returns:
        :func:`status`.
    """
    if _state["status"] is not None:
        return _state["status"]
    flags = os.environ.get("XLA_FLAGS", "")
    if "xla_cpu_enable_concurrency_optimized_scheduler" in flags:
        result = "caller"
    elif os.environ.get(ENV, "on").strip().lower() in _OFF:
        result = "off"
    elif "jax" in sys.modules and _backends_exist():
        result = "too late"
    else:
        os.environ["XLA_FLAGS"] = f"{flags} {FLAG}".strip()
        result = "set"
    _state["status"] = result
    return result


def status() -> str | None:
    """What :func:`ensure` did: ``"set"``, ``"caller"`` (``XLA_FLAGS`` already chose),
    ``"off"`` (:data:`ENV`), ``"too late"`` (a backend existed already), or None (not called)."""
    return _state["status"]
