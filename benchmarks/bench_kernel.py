"""Online kernel per step, T = 10^4, N = 120, M = 60, 1 abstraction, m = 2: pinned and not.

Old and new checkouts side by side, each pinned to one core (``taskset``) and not pinned, in
interleaved fresh processes (compile excluded, best of 3 calls per process).

    python benchmarks/bench_kernel.py --old /work/main [--rounds 3]
"""

from __future__ import annotations

import argparse
from pathlib import Path

from _side_by_side import NEW, header, median, rounds, same


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--old", type=Path, required=True)
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--T", type=int, default=10_000)
    a = ap.parse_args()
    v = {f"{w} {'pinned' if pin else 'unpinned'}": (repo, "online", (a.T, 3), pin)
         for w, repo in (("old", a.old), ("new", NEW)) for pin in (False, True)}
    r = rounds(v, a.rounds)
    print("\n" + header(a.old, a.rounds) + "\n")
    print("| online kernel, us/step | unpinned | pinned | unpinned / pinned |")
    print("|---|---:|---:|---:|")
    for w in ("old", "new"):
        u, p = median(r[f"{w} unpinned"], "per_step_us"), median(r[f"{w} pinned"], "per_step_us")
        print(f"| {w} | {u:.1f} | {p:.1f} | {u / p:.2f} |")
    uo, un = median(r["old unpinned"], "per_step_us"), median(r["new unpinned"], "per_step_us")
    print(f"\nold/new unpinned: {uo / un:.2f}x; results identical: "
          f"{same(r['old unpinned'], r['new unpinned'])}")


if __name__ == "__main__":
    main()
