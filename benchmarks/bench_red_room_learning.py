"""How reliably the Red Room task learner finds the optimal controller sequence, over seeds.

Runs :func:`cst_bayes.domains.red_room.learning.learn_task` for seeds 0-49 (``--seeds``) in a
pool of ``--jobs`` processes (BLAS and XLA pinned to one thread each) and reports, per seed,
whether the learned policy is :data:`~cst_bayes.domains.red_room.learning.OPTIMAL_POLICY`, the
episodes it took, the robot (simulated) time in all and of the first and last episodes; then
how many seeds found the optimum and the median and worst episodes and robot time. The paper
(Section 7): the optimal solution after five episodes, roughly one hour of interaction, one
episode falling from about 13 minutes to about 3.

Usage::

    python benchmarks/bench_red_room_learning.py [--seeds 0-49] [--jobs 2] [--out FILE]

Writes the same table into ``benchmarks/red_room_learning.md`` (``--out``).
"""

from __future__ import annotations

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS",
             "NUMEXPR_NUM_THREADS", "VECLIB_MAXIMUM_THREADS"):
    os.environ[_var] = "1"
os.environ["XLA_FLAGS"] = (os.environ.get("XLA_FLAGS", "")
                           + " --xla_cpu_multi_thread_eigen=false intra_op_parallelism_threads=1")
os.environ.setdefault("JAX_PLATFORMS", "cpu")

import argparse  # noqa: E402
import multiprocessing as mp  # noqa: E402
import platform  # noqa: E402
import statistics  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

DEFAULT_OUT = Path(__file__).with_name("red_room_learning.md")


def parse_seeds(text: str) -> list[int]:
    """Seeds from ``"0-49"``, ``"5,23,101"`` or a mix (``"0-9,101"``).

    Args:
        text: comma-separated seeds and inclusive ranges.

    Returns:
        The seeds, in the order given, without repeats.

    Raises:
        argparse.ArgumentTypeError: a part is not a non-negative integer or range.
    """
    seeds: list[int] = []
    for part in filter(None, (p.strip() for p in text.split(","))):
        lo, sep, hi = part.partition("-")
        try:
            rng = range(int(lo), int(hi) + 1) if sep else range(int(lo), int(lo) + 1)
        except ValueError:
            raise argparse.ArgumentTypeError(
                f"{part!r} is not a seed or a range like 0-49") from None
        if not rng or rng.start < 0:
            raise argparse.ArgumentTypeError(f"{part!r} is empty or negative")
        seeds.extend(s for s in rng if s not in seeds)
    if not seeds:
        raise argparse.ArgumentTypeError("no seed given")
    return seeds


def learn_one(seed: int) -> dict:
    """Run the learner for one seed (in a worker process).

    Args:
        seed: the learner's seed.

    Returns:
        The seed's row: optimal, episodes, robot minutes (total, first, last episode), wall
        seconds and the policy found.
    """
    import contextlib
    import io

    with contextlib.redirect_stdout(io.StringIO()):  # pybullet's banner
        from cst_bayes.domains.red_room.learning import learn_task

    t0 = time.perf_counter()
    result = learn_task(seed=seed)
    minutes = [s / 60 for s in result.episode_sim_seconds]
    return {"seed": seed, "optimal": bool(result.optimal), "episodes": result.episodes,
            "robot_min": sum(minutes), "first_min": minutes[0], "last_min": minutes[-1],
            "wall_s": time.perf_counter() - t0, "policy": list(result.policy)}


def table(rows: list[dict]) -> list[str]:
    """The per-seed Markdown table."""
    lines = ["| seed | optimal | episodes | robot time (min) | first episode (min) "
             "| last episode (min) | wall (s) |",
             "|---:|:---:|---:|---:|---:|---:|---:|"]
    for r in rows:
        lines.append(f"| {r['seed']} | {'yes' if r['optimal'] else 'NO'} | {r['episodes']} | "
                     f"{r['robot_min']:.1f} | {r['first_min']:.1f} | {r['last_min']:.1f} | "
                     f"{r['wall_s']:.0f} |")
    return lines


def summary(rows: list[dict]) -> list[str]:
    """The summary lines: seeds optimal, episodes, robot time, and the failures if any."""
    episodes = [r["episodes"] for r in rows]
    robot = [r["robot_min"] for r in rows]
    first = [r["first_min"] for r in rows]
    last = [r["last_min"] for r in rows]
    k = sum(r["optimal"] for r in rows)
    lines = [
        f"- optimal sequence found: **{k}/{len(rows)}** seeds",
        f"- episodes: median {statistics.median(episodes):g}, min {min(episodes)}, "
        f"max {max(episodes)} (paper: 5)",
        f"- robot time: median {statistics.median(robot):.1f} min, max {max(robot):.1f} min "
        "(paper: about an hour)",
        f"- first episode: median {statistics.median(first):.1f} min; last episode: median "
        f"{statistics.median(last):.1f} min (paper: about 13 and 3)",
    ]
    for r in rows:
        if not r["optimal"]:
            lines.append(f"- seed {r['seed']} failed after {r['episodes']} episodes; found: "
                         + ", ".join(r["policy"]))
    return lines


def main(argv: list[str] | None = None) -> int:
    """Entry point."""
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seeds", type=parse_seeds, default=parse_seeds("0-49"),
                    help="seeds, e.g. 0-49 (default) or 5,23,101")
    ap.add_argument("--jobs", type=int, default=2, help="worker processes (default 2)")
    ap.add_argument("--out", type=Path, default=DEFAULT_OUT,
                    help=f"Markdown report (default {DEFAULT_OUT.name} beside this script)")
    args = ap.parse_args(argv)
    if args.jobs < 1:
        ap.error(f"--jobs must be >= 1, got {args.jobs}")

    t0 = time.perf_counter()
    load = os.getloadavg()
    machine = platform.processor() or platform.machine()
    rows: list[dict] = []
    with mp.get_context("spawn").Pool(args.jobs, maxtasksperchild=1) as pool:
        for row in pool.imap_unordered(learn_one, args.seeds):
            rows.append(row)
            print(f"seed {row['seed']:3d}: optimal {'yes' if row['optimal'] else 'NO '} "
                  f"{row['episodes']:2d} episodes {row['robot_min']:6.1f} min robot time "
                  f"({row['first_min']:.1f} -> {row['last_min']:.1f}), {row['wall_s']:.0f} s "
                  f"wall [{len(rows)}/{len(args.seeds)}]", flush=True)
    rows.sort(key=lambda r: r["seed"])
    wall = time.perf_counter() - t0

    body = table(rows) + [""] + summary(rows)
    print("\n".join(body))
    header = [
        "# Red Room task learning over seeds: `bench_red_room_learning.py`", "",
        f"`learn_task(seed)` (defaults: at most 30 episodes, start poses perturbed by up to "
        f"5 cm / 0.1 rad) for {len(rows)} seeds, {args.jobs} worker processes, one BLAS/XLA "
        f"thread each; {wall / 60:.1f} min wall in all. Machine: {machine}, "
        f"{os.cpu_count()} logical CPUs, load average at start "
        f"{load[0]:.1f}, {load[1]:.1f}, {load[2]:.1f}; Python {platform.python_version()}. "
        "Robot time is simulated time; wall time depends on the machine's load. Regenerate "
        "with `python benchmarks/bench_red_room_learning.py`.", "",
    ]
    args.out.write_text("\n".join(header + summary(rows) + [""] + table(rows)) + "\n")
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
