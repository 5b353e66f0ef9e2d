"""``segment_many``: its engine (one batched call) and the public call, 256 x 1,000 steps.

Old and new checkouts side by side in interleaved fresh processes (compile excluded). The
engine row is one ``online_map_segmentation_batch`` call; the public row is
``segment_many(frames, config)``, which the new code splits into one batch per core run in
threads (:mod:`cst_bayes.runtime.cores`) and which builds the chains.

    python benchmarks/bench_batch.py --old /work/main [--rounds 2] [--B 256] [--T 1000]
"""

from __future__ import annotations

import argparse
from pathlib import Path

from _side_by_side import NEW, header, median, rounds, same


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--old", type=Path, required=True)
    ap.add_argument("--rounds", type=int, default=2)
    ap.add_argument("--B", type=int, default=256)
    ap.add_argument("--T", type=int, default=1000)
    a = ap.parse_args()
    v = {f"{w} {what}": (repo, what, (a.B, a.T), False)
         for what in ("many", "segment_many") for w, repo in (("old", a.old), ("new", NEW))}
    r = rounds(v, a.rounds)
    print("\n" + header(a.old, a.rounds) + "\n")
    print(f"| {a.B} x {a.T:,} | old s | new s | old steps/s | new steps/s | new/old | "
          "same result |")
    print("|---|---:|---:|---:|---:|---:|---|")
    for what, label in (("many", "engine, one batched call"),
                        ("segment_many", "segment_many(frames, config)")):
        o, n = r[f"old {what}"], r[f"new {what}"]
        print(f"| {label} | {median(o, 'seconds'):.2f} | {median(n, 'seconds'):.2f} | "
              f"{median(o, 'steps_per_s'):,.0f} | {median(n, 'steps_per_s'):,.0f} | "
              f"{median(n, 'steps_per_s') / median(o, 'steps_per_s'):.2f}x | {same(o, n)} |")


if __name__ == "__main__":
    main()
