"""Run the Red Room pipeline and print timings: ``python -m cst_bayes.domains.red_room``.

Learns the task, records 5 demonstrations of the learned policy, and optionally saves them
(``--out DIR``: CSV files, a rendered image and a top-down map of the trajectories).
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

from cst_bayes.domains.red_room.learning import learn_task
from cst_bayes.domains.red_room.recorder import (
    EXPECTED_SKILLS,
    record_demonstration,
    skill_sequence,
)
from cst_bayes.domains.red_room.sim import RedRoom


def main(argv: list[str] | None = None) -> int:
    """Entry point."""
    ap = argparse.ArgumentParser(prog="python -m cst_bayes.domains.red_room",
                                 description=__doc__)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("-n", type=int, default=5, help="number of demonstrations")
    ap.add_argument("--out", type=Path, default=None, help="save CSVs and pictures here")
    args = ap.parse_args(argv)

    t0, c0 = time.perf_counter(), time.process_time()
    result = learn_task(seed=args.seed)
    print(result.summary())
    print(f"learning: {time.perf_counter() - t0:.1f} s wall, {time.process_time() - c0:.1f} s CPU")
    frames = []
    with RedRoom(seed=args.seed) as sim:
        for i in range(args.n):
            t1, c1 = time.perf_counter(), time.process_time()
            sim.reset(seed=args.seed + i)
            frame = record_demonstration(sim, result.policy)
            frames.append(frame)
            ok = tuple(skill_sequence(frame)) == EXPECTED_SKILLS
            print(f"demonstration {i}: {len(frame)} steps ({len(frame) / 8:.0f} s robot time), "
                  f"{time.perf_counter() - t1:.2f} s wall, {time.process_time() - c1:.2f} s CPU, "
                  f"10 skills in order: {ok}")
            if args.out is not None and i == 0:
                from cst_bayes.domains.red_room.render import render_image

                render_image(sim, args.out / "red_room.png", 640, 480)
    print(f"total: {time.perf_counter() - t0:.1f} s wall, {time.process_time() - c0:.1f} s CPU")
    if args.out is not None:
        from matplotlib.figure import Figure

        from cst_bayes.domains.red_room.render import draw_room

        args.out.mkdir(parents=True, exist_ok=True)
        fig = Figure(figsize=(8, 4.5))
        ax = fig.add_subplot()
        draw_room(ax, door_open=True)
        for i, frame in enumerate(frames):
            frame.to_csv(args.out / f"red_room_demo_{i}.csv", index=False)
            ax.plot(frame["x"], frame["y"], lw=1, label=f"demo {i}")
        ax.legend(fontsize=7, loc="lower left")
        fig.savefig(args.out / "red_room_map.png", dpi=120)
        print(f"saved to {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
