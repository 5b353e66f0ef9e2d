"""How sensitive the Red Room's Table 2 segmentation is to the robot's align turn and to CST's
settings, one change at a time.

Rows of two kinds, each counting the demonstrations (seeds ``100 s + i`` for the chosen seeds
``s``, as in ``bench_red_room_table2.py``) that segment into exactly the ten skills A-J with
the online MAP detector:

* robot: the demonstrations are recorded again with one constant of the align phase changed
  (:data:`~cst_bayes.domains.red_room.controllers.W_ALIGN`, the opening turn's rate, or
  :data:`~cst_bayes.domains.red_room.controllers.W_ALIGN_STEP`, its first-step limit), then
  segmented with the paper's settings;
* CST: the default demonstrations segmented with one setting of
  :func:`~cst_bayes.domains.red_room.config.red_room_config` changed.

Usage::

    .venv/bin/python benchmarks/bench_red_room_sensitivity.py --seeds 0 --demos 5

Prints a markdown table (one row per setting: A-J count and the segment counts).
"""

from __future__ import annotations

import argparse
import math
import os
import time

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")
os.environ.setdefault("JAX_PLATFORMS", "cpu")


def _record(seeds: list[int], n: int, **robot: float) -> list:
    from cst_bayes.domains.red_room import controllers
    from cst_bayes.domains.red_room.recorder import record_demonstrations

    saved = {k: getattr(controllers, k) for k in robot}
    try:
        for k, v in robot.items():
            setattr(controllers, k, v)
        return [f for s in seeds for f in record_demonstrations(n=n, seed=100 * s)]
    finally:
        for k, v in saved.items():
            setattr(controllers, k, v)


def _count(frames: list, torso: dict | None = None, **settings) -> tuple[int, list[int]]:
    from cst_bayes.domains.red_room.config import red_room_config
    from cst_bayes.domains.red_room.experiment import PAPER_TABLE2
    from cst_bayes.segmentation import segment

    expected = [a for _, a, _ in PAPER_TABLE2]
    config = red_room_config(seed=0, torso=torso, **settings)
    library, model = config.build_library(), config.build_model()
    ok, lengths = 0, []
    for i, f in enumerate(frames):
        chain = segment(config.demonstration(f, name=f"d{i}"), config, method="online",
                        with_merge=True, library=library, model=model)
        ok += chain.abstractions == expected
        lengths.append(len(chain))
    return ok, lengths


def main(argv: list[str] | None = None) -> int:
    """Run the rows and print the table."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", default="0", help="comma-separated seeds (default 0)")
    ap.add_argument("--demos", type=int, default=5)
    ap.add_argument("--only", default="", help="comma-separated row kinds: robot, cst")
    args = ap.parse_args(argv)
    from cst_bayes.domains.red_room.config import WORLD_DIAGONAL
    from cst_bayes.domains.red_room.room import OBJECTS

    seeds = [int(s) for s in args.seeds.split(",")]
    kinds = set(args.only.split(",")) if args.only else {"robot", "cst"}
    t0 = time.perf_counter()
    rows: list[tuple[str, int, list[int]]] = []
    base = _record(seeds, args.demos)
    rows.append(("as used (paper's settings, W_ALIGN 6, W_ALIGN_STEP 3)", *_count(base)))
    if "robot" in kinds:
        for label, robot in (("opening turn at 3 rad/s (W_ALIGN = 3)", {"W_ALIGN": 3.0}),
                             ("opening turn at 4.5 rad/s (W_ALIGN = 4.5)", {"W_ALIGN": 4.5}),
                             ("no first-step limit (W_ALIGN_STEP = 6)", {"W_ALIGN_STEP": 6.0})):
            rows.append((label, *_count(_record(seeds, args.demos, **robot))))
    if "cst" in kinds:
        d = WORLD_DIAGONAL
        for label, kw in (("delta = 1e-2", {"delta": 1e-2}), ("delta = 1e-6", {"delta": 1e-6}),
                          ("k = 50", {"expected_length": 50.0}),
                          ("k = 500", {"expected_length": 500.0}),
                          ("sigma_v^2 = 30^2", {"sigma2_v": 30.0**2}),
                          ("sigma_v^2 = 120^2", {"sigma2_v": 120.0**2})):
            rows.append((label, *_count(base, **kw)))
        for label, (s, a) in (("ranges [0, D] x [-pi, pi]", ((0.0, d), (-math.pi, math.pi))),
                              ("ranges [-D, D] x [-2 pi, 2 pi]",
                               ((-d, d), (-2 * math.pi, 2 * math.pi))),
                              ("ranges [-4D, 4D] x [-4 pi, 4 pi]",
                               ((-4 * d, 4 * d), (-4 * math.pi, 4 * math.pi)))):
            rows.append((label, *_count(base, torso={o: (s, a) for o in OBJECTS})))
    n = len(base)
    print(f"| setting (seeds {args.seeds}, {n} demonstrations) | Table 2 exactly | segments |")
    print("|---|---|---|")
    for label, ok, lengths in rows:
        print(f"| {label} | {ok}/{n} | {', '.join(map(str, lengths))} |")
    print(f"\nWall time {time.perf_counter() - t0:.0f} s.")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
