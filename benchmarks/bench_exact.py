"""Exact Viterbi and exact posterior (forward-backward), old and new checkouts side by side.

Interleaved fresh processes; the Viterbi at T <= 3,000 is timed warm (best of one call after a
compiling call), at larger T as one call with its compilation (as a user runs it once); the
posterior as one call with compilation.

    python benchmarks/bench_exact.py --old /work/main [--sizes 1000 10000] [--posterior]
"""

from __future__ import annotations

import argparse
from pathlib import Path

from _side_by_side import NEW, header, median, rounds, same


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--old", type=Path, required=True)
    ap.add_argument("--rounds", type=int, default=1)
    ap.add_argument("--sizes", type=int, nargs="+", default=[1000, 10_000])
    ap.add_argument("--posterior", action="store_true", help="also the exact posterior")
    a = ap.parse_args()
    kinds = ["viterbi"] + (["posterior"] if a.posterior else [])
    v = {f"{w} {k} {T}": (repo, k, (T,), False) for T in a.sizes for k in kinds
         for w, repo in (("old", a.old), ("new", NEW))}
    r = rounds(v, a.rounds)
    print("\n" + header(a.old, a.rounds) + "\n")
    print("| pass | T | old (s) | new (s) | old/new | same result |")
    print("|---|---:|---:|---:|---:|---|")
    for T in a.sizes:
        for k in kinds:
            o, n = r[f"old {k} {T}"], r[f"new {k} {T}"]
            print(f"| {k} | {T:,} | {median(o, 'seconds'):.2f} | {median(n, 'seconds'):.2f} | "
                  f"{median(o, 'seconds') / median(n, 'seconds'):.2f}x | {same(o, n)} |")


if __name__ == "__main__":
    main()
