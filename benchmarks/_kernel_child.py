"""Child process of the speed benchmarks: times one kernel in the repository given as argv[1].

Run as ``python _kernel_child.py REPO WHAT [ARGS]`` by ``bench_kernel.py``, ``bench_batch.py``
and ``bench_exact.py`` (not a benchmark itself). ``REPO`` is put first on ``sys.path``, so the
same child times the code of any checkout (the old commit beside the new one). Prints one JSON
line: ``{"seconds": ..., "check": ...}``; ``check`` is a digest of the result so that old and new
can be compared for equality.
"""

from __future__ import annotations

import json
import sys
import time

REPO, WHAT, *ARGS = sys.argv[1:]
sys.path.insert(0, REPO)

import jax  # noqa: E402

jax.config.update("jax_enable_x64", True)
import numpy as np  # noqa: E402
from _machine import best_of  # noqa: E402

from cst_bayes.domains.synthetic import piecewise_linear, piecewise_linear_config  # noqa: E402

CFG = piecewise_linear_config()


def prepared(T: int, seed: int):
    frame, _ = piecewise_linear(T, seed=seed)
    return CFG.build_library().prepare(CFG.demonstration(frame))




def digest(res) -> list:
    from cst_bayes.inference.result import decode

    return [round(float(res.log_map), 9), decode(res)[:50]]


def main() -> None:
    from cst_bayes.inference import online

    model = CFG.build_model()
    params = online.OnlineParams(p=1 / 150, max_particles=120, resample_to=60)
    if WHAT == "online":
        T, repeats = int(ARGS[0]), int(ARGS[1])
        data = prepared(T, 0)
        dt = best_of(lambda: online.online_map_segmentation(model, data, params, 0), repeats)
        out = {"seconds": dt, "per_step_us": dt / T * 1e6,
               "check": digest(online.online_map_segmentation(model, data, params, 0))}
    elif WHAT == "many":
        from cst_bayes.inference.data import stack_padded
        from cst_bayes.inference.result import unstack

        B, T = int(ARGS[0]), int(ARGS[1])
        batch = stack_padded([prepared(T, 1000 + i) for i in range(B)])
        keys = jax.random.split(jax.random.key(0), B)
        run = lambda: online.online_map_segmentation_batch(model, batch, params, keys)  # noqa: E731
        dt = best_of(run, 1)
        res = unstack(run())
        out = {"seconds": dt, "steps_per_s": B * T / dt,
               "check": [digest(r) for r in res[:4]] + [sum(float(r.log_map) for r in res)]}
    elif WHAT == "segment_many":  # the public call: batches per core, chains built
        from cst_bayes.segmentation import segment_many

        B, T = int(ARGS[0]), int(ARGS[1])
        frames = [piecewise_linear(T, seed=1000 + i)[0] for i in range(B)]
        segment_many(frames[:2], CFG, seed=0)  # compile
        t0 = time.perf_counter()
        chains = segment_many(frames, CFG, seed=0)
        dt = time.perf_counter() - t0
        out = {"seconds": dt, "steps_per_s": B * T / dt,
               "check": [sum(float(c.log_map) for c in chains),
                         [list(c.changepoints) for c in chains[:3]]]}
    elif WHAT in ("viterbi", "posterior"):
        T = int(ARGS[0])
        data = prepared(T, 0)
        if WHAT == "viterbi":
            from cst_bayes.inference.exact import exact_map_segmentation

            run = lambda: exact_map_segmentation(model, data, CFG.p)  # noqa: E731
            t0 = time.perf_counter()
            res = jax.block_until_ready(run())
            first = time.perf_counter() - t0
            dt = best_of(run, 1) if T <= 3000 else first
            out = {"seconds": dt, "first_call": first, "check": digest(res)}
        else:
            from cst_bayes.inference import posterior as P

            t0 = time.perf_counter()
            post = jax.block_until_ready(P.posterior_arrays(data, model, CFG.p))
            dt = time.perf_counter() - t0
            leaves = [np.asarray(x) for x in jax.tree.leaves(post)
                      if hasattr(x, "dtype") and np.issubdtype(np.asarray(x).dtype, np.floating)]
            sums = [float(np.sum(np.where(np.isfinite(x), x, 0))) for x in leaves]
            out = {"seconds": dt, "check": [round(x, 6) for x in sums]}
    else:
        raise SystemExit(f"unknown WHAT {WHAT!r}")
    print(json.dumps(out))


main()
