"""Run ``_kernel_child.py`` for an old and a new checkout, interleaved (not a benchmark).

Shared by ``bench_kernel.py``, ``bench_batch.py`` and ``bench_exact.py``: each variant runs in
its own fresh process with its checkout's ``.venv``; rounds alternate old and new so that both
see the same load, and the median of the rounds is reported.
"""

from __future__ import annotations

import json
import os
import statistics
import subprocess
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
NEW = HERE.parent
sys.path.insert(0, str(HERE))
from _machine import cpu_model, load_average  # noqa: E402,F401


def child(repo: Path, what: str, *args: object, pin: bool = False,
          env_extra: dict[str, str] | None = None) -> dict:
    """One fresh process timing ``what`` in ``repo``; returns the child's JSON line."""
    env = {k: v for k, v in os.environ.items() if not k.startswith(("JAX_", "CST_BAYES"))}
    env.update(JAX_PLATFORMS="cpu", CST_BAYES_CACHE_DIR="off", **(env_extra or {}))
    cmd = [str(repo / ".venv" / "bin" / "python"), str(HERE / "_kernel_child.py"), str(repo),
           what, *map(str, args)]
    if pin:
        cmd = ["taskset", "-c", str(min(os.sched_getaffinity(0))), *cmd]
    out = subprocess.run(cmd, env=env, capture_output=True, text=True, cwd=repo)
    if out.returncode != 0:
        raise SystemExit(f"{' '.join(cmd)} failed:\n{out.stderr[-3000:]}")
    return json.loads(out.stdout.strip().splitlines()[-1])


def rounds(variants: dict[str, tuple], n: int) -> dict[str, list[dict]]:
    """``variants``: name -> (repo, what, args, pin); ``n`` interleaved rounds of all."""
    out: dict[str, list[dict]] = {k: [] for k in variants}
    for _ in range(n):
        for name, (repo, what, args, pin) in variants.items():
            out[name].append(child(repo, what, *args, pin=pin))
            print(name, {k: v for k, v in out[name][-1].items() if k != "check"}, flush=True)
    return out


def median(results: list[dict], key: str) -> float:
    return statistics.median(r[key] for r in results)


def same(results_a: list[dict], results_b: list[dict]) -> bool:
    """Did old and new give the same result digest?"""
    return results_a[0]["check"] == results_b[0]["check"]


def header(old: Path, n: int) -> str:
    return (f"Machine: {cpu_model()}, {os.cpu_count()} logical CPUs, load average "
            f"{load_average()} (shared with other jobs: compare rows of one run); {n} "
            f"interleaved round(s), median; old = {old}, new = {NEW}; fresh process each.")
