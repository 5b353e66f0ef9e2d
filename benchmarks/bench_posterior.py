"""Runtime of the exact posterior at T = 10^3 and 10^4, beside the exact Viterbi.

The exact posterior is a forward scan (the same ``scan_evidence`` pass as the Viterbi, plus
log-sum-exp) and a blocked backward pass (one evidence row per start, computed a block at a
time), so it should cost about 2-3 Viterbis, in O(T^2 |Q|) time and O(T * block * |Q|) memory.
Prints one row per T: seconds of the Viterbi, the forward pass, the backward pass, the whole
posterior, the posterior/Viterbi ratio, the evidence block's memory, and 1000 exact samples.

    python benchmarks/bench_posterior.py [--sizes 1000 10000] [--repeats 1]

Timings exclude compilation (each function runs once before it is timed).
"""

from __future__ import annotations

import argparse
import time

import jax

jax.config.update("jax_enable_x64", True)  # this script's choice; the library scopes its own

from _machine import best_of  # noqa: E402

from cst_bayes.domains.synthetic import piecewise_linear, piecewise_linear_config  # noqa: E402
from cst_bayes.inference import exact  # noqa: E402
from cst_bayes.inference import posterior as P  # noqa: E402


def _timed(fn, repeats: int) -> float:
    return best_of(fn, repeats)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", type=int, nargs="+", default=[1000, 10000])
    parser.add_argument("--repeats", type=int, default=1)
    args = parser.parse_args()
    cfg = piecewise_linear_config(mean_length=150)
    model = cfg.build_model()
    lib = cfg.build_library()
    print(f"device: {jax.devices()[0].platform}; model {model}; p = {cfg.p:.4g}")
    header = (f"{'T':>6} {'viterbi s':>10} {'forward s':>10} {'backward s':>11} "
              f"{'posterior s':>12} {'post/vit':>9} {'block MiB':>10} {'1000 draws s':>13} "
              f"{'E[K]':>7} {'true K':>7}")
    print(header)
    for T in args.sizes:
        frame, cps = piecewise_linear(T, seed=0)
        data = lib.prepare(cfg.demonstration(frame))
        Q = data.phi.shape[1]
        L = P.default_block_size(T, Q)
        W = P.default_count_window(T)
        t_vit = _timed(lambda data=data: exact.viterbi_tables(data=data, model=model, p=cfg.p),
                       args.repeats)
        fw = P.forward(data, model, cfg.p)
        t_fw = _timed(lambda data=data: P.forward(data, model, cfg.p), args.repeats)
        def run_backward(data=data, fw=fw, L=L, W=W):
            return P.backward(data, model, cfg.p, fw.log_forward, fw.log_evidence, L, W)

        t_bw = _timed(run_backward, args.repeats)
        t_all = _timed(lambda data=data: P.posterior_arrays(data, model, cfg.p), args.repeats)
        post = P.posterior_arrays(data, model, cfg.p)
        t0 = time.perf_counter()
        P.sample_segmentations(jax.random.key(0), data, model, cfg.p, post.log_backward, 1000)
        t_draw = time.perf_counter() - t0  # includes the few compilations of the row kernel
        mib = L * T * Q * 8 / 2**20
        print(f"{T:>6} {t_vit:>10.2f} {t_fw:>10.2f} {t_bw:>11.2f} {t_all:>12.2f} "
              f"{t_all / t_vit:>9.2f} {mib:>10.1f} {t_draw:>13.2f} "
              f"{float(post.count_mean):>7.2f} {len(cps) + 1:>7}")


if __name__ == "__main__":
    main()
