"""XLA's CPU scheduler setting (:mod:`cst_bayes.runtime.xla_cpu`): set before the first backend
only, left to the caller when asked, and without any effect on results.

Each check runs in a fresh process: XLA reads ``XLA_FLAGS`` once, when the first backend is
created, so the pytest process itself (whose conftest already made one) cannot show it.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

from cst_bayes.runtime import xla_cpu

ROOT = Path(__file__).resolve().parents[1]

SEGMENT = """
import json, os, sys
{before}
from cst_bayes.runtime import xla_cpu
from cst_bayes.domains.synthetic import piecewise_linear, piecewise_linear_config
import cst_bayes.segmentation.pipeline as P
cfg = piecewise_linear_config()
chain = P.segment(cfg.demonstration(piecewise_linear(300, seed=3)[0]), cfg, seed=1)
print(json.dumps({{"status": xla_cpu.status(), "flags": os.environ.get("XLA_FLAGS", ""),
                  "log_map": float(chain.log_map), "cps": list(chain.changepoints)}}))
"""


def _run(env: dict[str, str], before: str = "") -> dict:
    full = {k: v for k, v in os.environ.items()
            if not k.startswith(("JAX_", "CST_BAYES", "XLA_"))}
    full.update(env, JAX_PLATFORMS="cpu", CST_BAYES_CACHE_DIR="off")
    out = subprocess.run([sys.executable, "-c", SEGMENT.format(before=before)], env=full,
                         cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr
    return json.loads(out.stdout.strip().splitlines()[-1])


def test_flag_is_set_at_the_first_computation_and_results_do_not_change():
    on = _run({})
    assert on["status"] == "set"
    assert xla_cpu.FLAG in on["flags"].split()
    off = _run({xla_cpu.ENV: "off"})
    assert off["status"] == "off" and xla_cpu.FLAG not in off["flags"]
    # the flag changes the order XLA runs independent ops in, never what they compute
    assert on["log_map"] == off["log_map"] and on["cps"] == off["cps"]


def test_callers_own_xla_flag_is_kept():
    mine = "--xla_cpu_enable_concurrency_optimized_scheduler=true"
    got = _run({"XLA_FLAGS": mine})
    assert got["status"] == "caller" and got["flags"] == mine


def test_too_late_once_a_backend_exists():
    got = _run({}, before="import jax.numpy as jnp; jnp.zeros(1).block_until_ready()")
    assert got["status"] == "too late" and xla_cpu.FLAG not in got["flags"]
