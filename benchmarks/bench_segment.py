"""Segmentation speed at equal accuracy: cst_bayes online and exact against peer detectors.

One run, one machine, one seeded data set per size
(``cst_bayes.domains.synthetic.piecewise_linear``: a signal regressed on a covariate with
coefficients that jump at geometric times, mean segment 150, noise 1). Every time sits beside
its F1 score (a detected changepoint matches a true one within 5 steps, one-to-one). Rows:

* cst_bayes online (N = 120, M = 60) at T = 10^3, 10^4, 10^5, with its time per step;
* cst_bayes exact Viterbi, where it is predicted to finish within a minute (O(T^2));
* ruptures Pelt (``CostLinear``; default ``jump=5``, and ``jump=1`` for exact positions) and
  Dynp (``CostLinear``, given the true number of changepoints);
* hildensia's bayesian-changepoint-detection: offline (Fearnhead) and online (Adams-MacKay)
  with the Student-t likelihood, expected length 150;
* ``segment_many`` on 256 demonstrations x 1,000 steps in one call;
* throughput of the online step with N = 120, |Q| = 7, m = 4.

The whole process is pinned to one CPU core (peers included: torch and BLAS get one thread).
Peers run in subprocesses with a time budget (default 120 s); a size whose time predicted from
the previous size (at the peer's known complexity) exceeds the budget, or whose memory would
exceed half the machine's, is skipped with the reason printed. JAX compilation is excluded
from cst_bayes times (a warm-up call on the same shapes first).

Usage: ``python benchmarks/bench_segment.py [--sizes 1000 10000 100000] [--budget 120]
[--no-readme]``. Needs the ``bench`` extra (``pip install -e .[bench]``) for the peers; without
it the peer rows say so. The table is written into ``benchmarks/README.md`` between the
``bench_segment`` markers.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
SEED = 0
MARGIN = 5

# name -> (complexity exponent for the time prediction, memory in bytes as a function of T)
PEERS = {
    "ruptures Pelt (jump=5)": (1.0, lambda T: 0),
    "ruptures Pelt (jump=1)": (2.0, lambda T: 0),
    "ruptures Dynp (true K)": (2.0, lambda T: 8 * (T / 5) ** 2),
    "hildensia offline": (2.0, lambda T: 3 * 8 * T * T),
    "hildensia online BOCPD": (2.0, lambda T: 8 * T * T),
}


def pin_one_core() -> str:
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    os.environ.setdefault("MKL_NUM_THREADS", "1")
    os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
    try:
        core = min(os.sched_getaffinity(0))
        os.sched_setaffinity(0, {core})
        return f"pinned to core {core}"
    except (AttributeError, OSError):
        return "not pinned (no sched_setaffinity)"


def data_for(T: int, seed: int = SEED):
    sys.path.insert(0, str(ROOT))
    from cst_bayes.domains import synthetic

    frame, truth = synthetic.piecewise_linear(T, seed)
    return frame, truth


def f1(pred, truth, margin: int = MARGIN) -> float:
    """F1 of changepoints with a one-to-one greedy match within ``margin`` steps."""
    pred, truth = sorted(pred), sorted(truth)
    if not pred and not truth:
        return 1.0
    used, hits = set(), 0
    for c in truth:
        best = None
        for i, p in enumerate(pred):
            if i not in used and abs(p - c) <= margin and (
                    best is None or abs(p - c) < abs(pred[best] - c)):
                best = i
        if best is not None:
            used.add(best)
            hits += 1
    if hits == 0:
        return 0.0
    precision, recall = hits / len(pred), hits / len(truth)
    return 2 * precision * recall / (precision + recall)


# -- peers, one per subprocess ----------------------------------------------------------------
def run_peer_child(name: str, T: int) -> None:
    import numpy as np

    try:
        import torch

        torch.set_num_threads(1)
    except ImportError:
        pass
    sys.path.insert(0, str(HERE))
    import _peers

    frame, truth = data_for(T)
    y, x = frame["signal"].to_numpy(), frame["x"].to_numpy()
    calls = {
        "ruptures Pelt (jump=5)": lambda: _peers.ruptures_pelt(y, x, 3 * np.log(T)),
        "ruptures Pelt (jump=1)": lambda: _peers.ruptures_pelt(y, x, 3 * np.log(T), jump=1),
        "ruptures Dynp (true K)": lambda: _peers.ruptures_dynp(y, x, len(truth)),
        "hildensia offline": lambda: _peers.hildensia_offline(y, x),
        "hildensia online BOCPD": lambda: _peers.hildensia_online(y, x),
    }
    import warnings

    warnings.simplefilter("ignore")
    _peers.import_all()  # imports are not part of the timed call
    t0 = time.perf_counter()
    cps = calls[name]()
    dt = time.perf_counter() - t0
    print("RESULT " + json.dumps({"time": dt, "cps": [int(c) for c in cps]}))


def run_peer(name: str, T: int, budget: float) -> dict:
    cmd = [sys.executable, str(Path(__file__).resolve()), "--peer", name, "--T", str(T)]
    try:
        out = subprocess.run(cmd, capture_output=True, text=True, timeout=budget + 30,
                             cwd=str(ROOT))
    except subprocess.TimeoutExpired:
        return {"skip": f"killed after {budget:.0f} s budget"}
    for line in out.stdout.splitlines():
        if line.startswith("RESULT "):
            res = json.loads(line[7:])
            if res["time"] > budget:
                res["note"] = "over budget"
            return res
    tail = (out.stderr or out.stdout).strip().splitlines()[-1:] or ["no output"]
    return {"skip": f"failed: {tail[0][:80]}"}


def peers_available() -> str | None:
    try:
        import bayesian_changepoint_detection  # noqa: F401
        import ruptures  # noqa: F401
    except ImportError as exc:
        return f"bench extra not installed ({exc.name}); pip install -e .[bench]"
    return None


# -- cst_bayes --------------------------------------------------------------------------------
def cst_setup():
    sys.path.insert(0, str(ROOT))
    import jax

    jax.config.update("jax_enable_x64", True)
    from cst_bayes.domains import synthetic

    cfg = synthetic.piecewise_linear_config()
    return cfg, cfg.build_model(), cfg.build_library()


def prepare(cfg, library, T, seed=SEED):
    frame, truth = data_for(T, seed)
    return library.prepare(cfg.demonstration(frame)), truth


def time_online(model, params, data, repeats: int) -> tuple[float, list[int]]:
    from cst_bayes.inference import online
    from cst_bayes.inference.result import decode

    online.online_map_segmentation(model, data, params, 0).log_map.block_until_ready()  # compile
    best, res = float("inf"), None
    for i in range(repeats):
        t0 = time.perf_counter()
        res = online.online_map_segmentation(model, data, params, i)
        res.log_map.block_until_ready()
        best = min(best, time.perf_counter() - t0)
    return best, [s for s, _, _ in decode(res)][1:]


def time_exact(model, p, data, warm: bool) -> tuple[float, list[int]]:
    from cst_bayes.inference import exact
    from cst_bayes.inference.result import decode

    if warm:  # compile first (only where a second run is cheap)
        exact.exact_map_segmentation(model, data, p).log_map.block_until_ready()
    t0 = time.perf_counter()
    res = exact.exact_map_segmentation(model, data, p)
    res.log_map.block_until_ready()
    return time.perf_counter() - t0, [s for s, _, _ in decode(res)][1:]


def exact_available() -> bool:
    try:
        from cst_bayes.inference import exact  # noqa: F401
    except ImportError:
        return False
    return True


def bench_many(cfg, model, library, params, B=256, T=1000) -> dict:
    import jax

    from cst_bayes.inference import online
    from cst_bayes.inference.data import stack_padded
    from cst_bayes.inference.result import decode, unstack

    demos = [prepare(cfg, library, T, seed=1000 + i) for i in range(B)]
    batch = stack_padded([d for d, _ in demos])
    keys = jax.random.split(jax.random.key(0), B)
    # compile
    online.online_map_segmentation_batch(model, batch, params, keys).log_map.block_until_ready()
    t0 = time.perf_counter()
    res = online.online_map_segmentation_batch(model, batch, params, keys)
    res.log_map.block_until_ready()
    dt = time.perf_counter() - t0
    scores = [f1([s for s, _, _ in decode(r)][1:], truth)
              for r, (_, truth) in zip(unstack(res), demos, strict=True)]
    return {"time": dt, "f1": sum(scores) / len(scores), "steps": B * T}


def bench_throughput(N=120, M=60, Q=7, m=4, T=20_000) -> float:
    import jax.numpy as jnp
    import numpy as np

    from cst_bayes import SegmentationData
    from cst_bayes.inference import online
    from cst_bayes.models.bayes_linear import BayesLinear

    rng = np.random.default_rng(0)
    phi = rng.normal(size=(T, Q, m))
    data = SegmentationData(
        jnp.asarray(phi), jnp.asarray(rng.normal(size=T)), jnp.ones((T, Q), bool),
        jnp.zeros(T, bool), jnp.ones(T, bool), jnp.zeros(T))
    model = BayesLinear(delta=0.01, u=1.0, v=1.0, gamma=0.0)
    params = online.OnlineParams(p=1 / 150, max_particles=N, resample_to=M)
    dt, _ = time_online(model, params, data, repeats=3)
    return T / dt


# -- the run ----------------------------------------------------------------------------------
def machine() -> str:
    import jax
    from _machine import cpu_model, load_average

    cpu, ncpu, load = cpu_model(), os.cpu_count(), load_average()
    return (f"{cpu}, {ncpu} logical CPUs, load average at start {load} (a shared machine: "
            f"expect +-30% on single timings), Python {platform.python_version()}, "
            f"jax {jax.__version__}, {platform.system()}")


def fmt_row(r, base):
    t = r.get("time")
    tstr = f"{t:.3g}" if t is not None else "-"
    per = f"{t / r['T'] * 1e6:.1f}" if t is not None else "-"
    ratio = f"{t / base:.3g}x" if (t is not None and base) else "-"
    f1s = f"{r['f1']:.3f}" if r.get("f1") is not None else "-"
    note = r.get("note", "")
    return f"| {r['method']} | {r['T']:,} | {tstr} | {per} | {ratio} | {f1s} | {note} |"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", type=int, nargs="+", default=[1000, 10_000, 100_000])
    ap.add_argument("--budget", type=float, default=120.0, help="seconds per peer run")
    ap.add_argument("--exact-budget", type=float, default=60.0)
    ap.add_argument("--no-readme", action="store_true")
    ap.add_argument("--peer", help=argparse.SUPPRESS)
    ap.add_argument("--T", type=int, help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    pinned = pin_one_core()
    if args.peer:
        run_peer_child(args.peer, args.T)
        return 0

    from cst_bayes.segmentation.pipeline import online_params

    cfg, model, library = cst_setup()
    params = online_params(cfg)
    desc = machine()
    print(f"# bench_segment: {desc}; {pinned}", flush=True)
    no_peers = peers_available()
    rows, last_peer, exact_last = [], {}, None
    base = {}
    for T in args.sizes:
        data, truth = prepare(cfg, library, T)
        dt, cps = time_online(model, params, data, repeats=3 if T <= 10_000 else 1)
        base[T] = dt
        rows.append({"method": "cst_bayes online N=120 M=60", "T": T, "time": dt,
                     "f1": f1(cps, truth), "note": f"{len(truth)} true changepoints"})
        print(fmt_row(rows[-1], dt), flush=True)
        # exact: O(T^2); predict from the previous size
        row = {"method": "cst_bayes exact Viterbi", "T": T}
        if not exact_available():
            row["note"] = "skipped: cst_bayes.inference.exact not present"
        else:
            pred = None if exact_last is None else exact_last[1] * (T / exact_last[0]) ** 2
            if pred is not None and pred > args.exact_budget:
                row["note"] = (f"skipped: predicted {pred:.0f} s from T={exact_last[0]:,} "
                               f"(O(T^2)) > {args.exact_budget:.0f} s")
            else:
                warm = T <= 2000
                t, cps = time_exact(model, cfg.p, data, warm)
                row.update(time=t, f1=f1(cps, truth), note="" if warm else "incl. compile")
                exact_last = (T, t)
        rows.append(row)
        print(fmt_row(row, dt), flush=True)
        for name, (alpha, mem) in PEERS.items():
            row = {"method": name, "T": T}
            if no_peers:
                row["note"] = no_peers
            elif name in last_peer and "time" not in last_peer[name][1]:
                row["note"] = "skipped: a smaller size already failed or was skipped"
            elif mem(T) > 0.5 * os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES"):
                row["note"] = f"skipped: needs ~{mem(T) / 2**30:.0f} GiB (dense T x T arrays)"
            else:
                prev = last_peer.get(name)
                pred = None if prev is None else prev[1]["time"] * (T / prev[0]) ** alpha
                if pred is not None and pred > args.budget:
                    row["note"] = (f"skipped: predicted >= {pred:.0f} s from T={prev[0]:,} "
                                   f"(O(T^{alpha:g})) > {args.budget:.0f} s budget")
                else:
                    res = run_peer(name, T, args.budget)
                    if "time" in res:
                        row.update(time=res["time"], f1=f1(res["cps"], truth),
                                   note=res.get("note", ""))
                    else:
                        row["note"] = res["skip"]
            last_peer[name] = (T, row)
            rows.append(row)
            print(fmt_row(row, dt), flush=True)

    many = bench_many(cfg, model, library, params)
    rows.append({"method": "cst_bayes segment_many, 256 demos x 1,000", "T": many["steps"],
                 "time": many["time"], "f1": many["f1"],
                 "note": f"one call; {many['steps'] / many['time']:,.0f} steps/s; mean F1"})
    print(fmt_row(rows[-1], None), flush=True)
    sps = bench_throughput()
    rows.append({"method": "cst_bayes online, N=120, |Q|=7, m=4", "T": 20_000,
                 "time": 20_000 / sps, "f1": None,
                 "note": f"throughput {sps:,.0f} steps/s (target >= 50,000)"})
    print(fmt_row(rows[-1], None), flush=True)

    per_step = {T: base[T] / T * 1e6 for T in base}
    flat = ""
    if len(per_step) > 1:
        lo, hi = min(per_step), max(per_step)
        flat = (f"Online per-step time: {per_step[lo]:.1f} us at T={lo:,}, "
                f"{per_step[hi]:.1f} us at T={hi:,} (ratio {per_step[hi] / per_step[lo]:.2f}; "
                "target <= 1.5).")
    header = ("| method | T | time (s) | per step (us) | time / cst online | F1 (5-step margin) "
              "| note |\n|---|---:|---:|---:|---:|---:|---|")
    lines = [header]
    for r in rows:
        lines.append(fmt_row(r, base.get(r["T"]) if "segment_many" not in r["method"]
                             and "|Q|=7" not in r["method"] else None))
    table = "\n".join(lines)
    print("\n" + table + "\n\n" + flat)
    if not args.no_readme:
        write_readme(table, flat, desc, pinned, args)
    return 0


START, END = "<!-- bench_segment:start -->", "<!-- bench_segment:end -->"


def write_readme(table, flat, desc, pinned, args):
    path = HERE / "README.md"
    text = path.read_text() if path.exists() else "# Benchmarks\n"
    section = (
        f"{START}\n## Segmentation: `bench_segment.py`\n\n"
        f"Machine: {desc}; {pinned}. Data: "
        "`cst_bayes.domains.synthetic.piecewise_linear(T, seed=0)` "
        f"(mean segment 150, noise 1); cst_bayes uses `piecewise_linear_config()` (gamma = 0, "
        f"linear basis in x, k = 150). Peer budget {args.budget:.0f} s per run; ruptures' "
        f"penalty is 3 log T (noise variance 1). JAX compilation excluded except where noted. "
        f"Regenerate with `python benchmarks/bench_segment.py`.\n\n{table}\n\n{flat}\n{END}"
    )
    if START in text and END in text:
        pre, rest = text.split(START, 1)
        post = rest.split(END, 1)[1]
        text = pre + section + post
    else:
        text = text.rstrip() + "\n\n" + section + "\n"
    path.write_text(text)
    print(f"wrote {path}")


if __name__ == "__main__":
    sys.exit(main())
