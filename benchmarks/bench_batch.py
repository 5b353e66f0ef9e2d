"""``segment_many``'s engine: 256 demonstrations x 1,000 steps in one batched call.

Old and new checkouts side by side in interleaved fresh processes (compile excluded).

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
    v = {w: (repo, "many", (a.B, a.T), False) for w, repo in (("old", a.old), ("new", NEW))}
    r = rounds(v, a.rounds)
    print("\n" + header(a.old, a.rounds) + "\n")
    print(f"| segment_many engine, {a.B} x {a.T:,} | seconds | steps/s |")
    print("|---|---:|---:|")
    for w in ("old", "new"):
        print(f"| {w} | {median(r[w], 'seconds'):.2f} | {median(r[w], 'steps_per_s'):,.0f} |")
    ratio = median(r["new"], "steps_per_s") / median(r["old"], "steps_per_s")
    print(f"\nnew/old throughput: {ratio:.2f}x; results identical: {same(r['old'], r['new'])}")


if __name__ == "__main__":
    main()
