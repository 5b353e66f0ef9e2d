"""Throughput of ``segment-many`` on Dask: 1 and 2 local workers against one process.

One run, one machine, one data set: ``--n`` demonstrations of ``--steps`` steps
(``cst_bayes.domains.synthetic.piecewise_linear(steps, seed=i)``, written as Parquet files),
segmented with ``piecewise_linear_config()`` (online, N = 120, M = 60) three ways, side by side:

* **single process**: :func:`cst_bayes.segmentation.pipeline.segment_many` in this process, on
  the demonstrations already in memory, in batches of ``--batch-size`` (each with its derived
  seeds, the same work the workers do), JAX compilation included (one compile per batch shape,
  as a worker pays it);
* **segment-many, W workers** (W = 1, 2): :func:`cst_bayes.distributed.segment_files` on a
  ``LocalCluster`` of W worker processes, from the files to ``STEM.json``, ``segments.parquet``
  and ``manifest.json`` on disk. The cluster's start is timed apart; each worker compiles
  once per batch shape.

Throughput is steps per second of wall time (and per CPU second, which a shared machine's
load distorts less: the workers' CPU time is read from each process before and after its run,
compilation included); scaling efficiency is the 2-worker throughput
over twice the 1-worker throughput. The distributed segments are checked equal to the
single-process ones (same seeds, so the same chains). The peak resident memory of every worker
process is read after its run (``ru_maxrss``).

Usage: ``python benchmarks/bench_segment_many.py [--n 10000] [--steps 1000] [--batch-size 64]
[--jobs 1 2] [--memory-batches 16 64 256] [--memory-only]``; the memory table is the peak
resident memory of a fresh process running one batch (a worker's footprint per task).
Prints markdown tables (pasted into ``benchmarks/README.md``).
"""

from __future__ import annotations

import argparse
import os
import platform
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))

from _machine import cpu_model, load_average  # noqa: E402


def _peak_rss_mib() -> float:
    import resource

    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def _cpu_s() -> float:
    import resource

    use = resource.getrusage(resource.RUSAGE_SELF)
    return use.ru_utime + use.ru_stime


def _idle_rss_mib() -> float:
    """A worker's resident memory with cst_bayes and JAX imported, before any task."""
    import psutil

    import cst_bayes.segmentation.pipeline  # noqa: F401

    return psutil.Process().memory_info().rss / 2**20


_MEMORY_CODE = """
import resource, sys
from cst_bayes.distributed import demo_seed
from cst_bayes.domains import synthetic
from cst_bayes.segmentation.pipeline import segment_many
B, T = int(sys.argv[1]), int(sys.argv[2])
config = synthetic.piecewise_linear_config()
idle = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
frames = [synthetic.piecewise_linear(T, seed=i)[0] for i in range(B)]
segment_many(frames, config, keys=[demo_seed(0, str(i)) for i in range(B)])
print(idle, resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024)
"""


def memory_table(batches: list[int], steps: int) -> None:
    """Peak resident memory of a fresh process that runs one ``segment_many`` batch (what a
    worker holds for one task, its imports and the compile included)."""
    import subprocess

    print()
    print(f"Peak RSS of one process running one batch of {steps:,}-step demonstrations "
          "(online, N = 120, M = 60):")
    print()
    print("| batch size | after imports (MiB) | peak (MiB) |")
    print("|---:|---:|---:|")
    for b in batches:
        out = subprocess.run([sys.executable, "-c", _MEMORY_CODE, str(b), str(steps)],
                             capture_output=True, text=True, check=True).stdout.split()
        print(f"| {b} | {float(out[0]):,.0f} | {float(out[1]):,.0f} |", flush=True)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=10_000, help="demonstrations (default 10,000)")
    ap.add_argument("--steps", type=int, default=1_000, help="steps each (default 1,000)")
    ap.add_argument("--batch-size", type=int, default=64)
    ap.add_argument("--jobs", dest="workers", type=int, nargs="+", default=[1, 2],
                    help="local worker counts to compare (segment-many --jobs; default 1 2)")
    ap.add_argument("--memory-batches", type=int, nargs="*", default=[],
                    help="also measure one process's peak memory for these batch sizes")
    ap.add_argument("--memory-only", action="store_true", help="only the memory table")
    args = ap.parse_args(argv)
    os.environ.setdefault("JAX_PLATFORMS", "cpu")
    if args.memory_only:
        memory_table(args.memory_batches or [16, 64, 256], args.steps)
        return 0

    import jax
    import numpy as np

    from cst_bayes.distributed import demo_seed, local_client, plan_batches, segment_files
    from cst_bayes.domains import synthetic
    from cst_bayes.segmentation.pipeline import segment_many

    config = synthetic.piecewise_linear_config()
    steps_total = args.n * args.steps
    load_start = load_average()
    print(f"# bench_segment_many: {args.n:,} demos x {args.steps:,} steps, batch "
          f"{args.batch_size}; {cpu_model()}, {os.cpu_count()} logical CPUs, load average "
          f"{load_start}; Python {platform.python_version()}, jax {jax.__version__}",
          flush=True)

    with tempfile.TemporaryDirectory(prefix="bench_segment_many.") as tmp:
        tmp = Path(tmp)
        (tmp / "demos").mkdir()
        t0 = time.perf_counter()
        frames = {}
        for i in range(args.n):
            name = f"demo{i:06d}"
            frames[name] = synthetic.piecewise_linear(args.steps, seed=i)[0]
            frames[name].to_parquet(tmp / "demos" / f"{name}.parquet", index=False)
        print(f"# wrote {args.n:,} Parquet files in {time.perf_counter() - t0:.1f} s",
              flush=True)

        # single process: segment_many over the same batches, compile included
        names = sorted(frames)
        plan = plan_batches([args.steps] * len(names), args.batch_size)
        t0, c0 = time.perf_counter(), _cpu_s()
        base_rows = []
        for batch in plan:
            batch_names = [names[i] for i in batch]
            demos = [config.demonstration(frames[n], n) for n in batch_names]
            chains = segment_many(demos, config, keys=[demo_seed(config.seed, n)
                                                       for n in batch_names])
            base_rows += [(c.demo, s.start, s.end) for c in chains for s in c.segments]
        base_s, base_cpu = time.perf_counter() - t0, _cpu_s() - c0
        rows = [("single process `segment_many`", 1, base_s, None, base_cpu, None,
                 _peak_rss_mib())]
        print(f"# single process: {base_s:.1f} s", flush=True)

        for w in args.workers:
            t0 = time.perf_counter()
            with local_client(w, dashboard=False) as client:
                client.wait_for_workers(w)
                start_s = time.perf_counter() - t0
                idle = client.run(_idle_rss_mib)
                cpu0 = client.run(_cpu_s)
                t0 = time.perf_counter()
                frame = segment_files(tmp / "demos", config, client, out_dir=tmp / f"out{w}",
                                      batch_size=args.batch_size)
                run_s = time.perf_counter() - t0
                rss = client.run(_peak_rss_mib)
                cpu = sum(client.run(_cpu_s).values()) - sum(cpu0.values())
            assert not frame.attrs["failed"], frame.attrs["failed"][:3]
            got = sorted(zip(frame.demo, frame.start, frame.end, strict=True))
            assert got == sorted(base_rows), "distributed segments differ from single-process"
            rows.append((f"`segment-many`, {w} local worker(s)", w, run_s, start_s, cpu,
                         float(np.max(list(idle.values()))), float(np.max(list(rss.values())))))
            print(f"# {w} worker(s): {run_s:.1f} s (+{start_s:.1f} s cluster start)",
                  flush=True)

    tput = {r[1] if r[3] is not None else 0: steps_total / r[2] for r in rows}
    print()
    print(f"{args.n:,} demos x {args.steps:,} steps = {steps_total:,} steps; batch "
          f"{args.batch_size}; load average {load_start} at start, {load_average()} at end.")
    print()
    print("| run | wall (s) | steps/s | vs single process | CPU s (all processes) | "
          "steps per CPU s | worker RSS idle / peak (MiB) |")
    print("|---|---:|---:|---:|---:|---:|---:|")
    for label, _w, secs, _start, cpu, idle, rss in rows:
        mem = f"{rss:,.0f} (this process)" if idle is None else f"{idle:,.0f} / {rss:,.0f}"
        print(f"| {label} | {secs:.1f} | {steps_total / secs:,.0f} | "
              f"{steps_total / secs / tput[0]:.2f}x | {cpu:.1f} | {steps_total / cpu:,.0f} | "
              f"{mem} |")
    if 1 in tput and 2 in tput:
        print()
        print(f"Scaling efficiency (2 workers / (2 x 1 worker)): {tput[2] / (2 * tput[1]):.2f}")
    if args.memory_batches:
        memory_table(args.memory_batches, args.steps)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
