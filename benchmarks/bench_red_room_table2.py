"""Table 2 across seeds: how many Red Room demonstrations segment into exactly the skills A-J,
and how many seeds merge all their demonstrations into one chain.

For each seed s, ``--demos`` demonstrations of the optimal controller sequence
(:data:`~cst_bayes.domains.red_room.learning.OPTIMAL_POLICY`) are recorded with seeds
``s * 100 + i`` (start poses as :func:`~cst_bayes.domains.red_room.recorder.record_demonstrations`
draws them), segmented with the experiment's
configuration (the paper's Section 7 settings, online MAP detector) and merged twice: under the
paper's flat merge prior (sigma2_v = 500^2, beta_v = 1e-6) and under ours
(:data:`~cst_bayes.domains.red_room.experiment.MERGE_PRIOR`). A seed "merges into one chain"
when the forest is one tree of exactly 10 skills, each shared by every demonstration.

Usage::

    .venv/bin/python benchmarks/bench_red_room_table2.py --seeds 20 --demos 5 --jobs 2

Prints a table per seed and the totals, and writes ``benchmarks/red_room_table2.md``. Each
seed's row is also printed as it finishes and appended, as one JSON line, to ``--rows`` (if
given), so that a long run can be split (``--first 5 --seeds 15`` runs seeds 5-19) and its
parts put together (``--from-rows A.jsonl B.jsonl`` writes the report from saved rows).
"""

from __future__ import annotations

import argparse
import json
import os
import time
from pathlib import Path

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")
os.environ.setdefault("XLA_FLAGS", "--xla_cpu_multi_thread_eigen=false "
                      "intra_op_parallelism_threads=1")
os.environ.setdefault("JAX_PLATFORMS", "cpu")

PAPER_MERGE_PRIOR = {"sigma2_v": 500.0**2, "beta_v": 1e-6}
"""The paper's Section 7 merge noise prior (flat)."""


def _one_chain(forest, names: list[str]) -> bool:
    """Whether ``forest`` is one tree of 10 skills, each with a segment of every demonstration."""
    return (len(forest.trees) == 1 and len(forest.nodes) == 10
            and all(set(node.demos) == set(names) for node in forest.nodes.values()))


def run_seed(seed: int, n_demos: int) -> dict:
    """Record, segment and merge one seed's demonstrations.

    Args:
        seed: the seed; demonstration ``i`` uses seed ``seed * 100 + i``.
        n_demos: demonstrations per seed.

    Returns:
        A row: the seed, per demonstration whether it segments into A-J (and its segment
        count), and whether the chains merge into one chain under each prior.
    """
    from cst_bayes.domains.red_room.config import red_room_config
    from cst_bayes.domains.red_room.experiment import MERGE_PRIOR, PAPER_TABLE2
    from cst_bayes.domains.red_room.recorder import record_demonstrations
    from cst_bayes.segmentation import segment
    from cst_bayes.trees import SkillForest, merge_chain

    t0 = time.perf_counter()
    expected = [a for _, a, _ in PAPER_TABLE2]
    frames = record_demonstrations(n=n_demos, seed=seed * 100)
    config = red_room_config(seed=0)
    library, model = config.build_library(), config.build_model()
    demos = [config.demonstration(f, name=f"s{seed}d{i}") for i, f in enumerate(frames)]
    chains = [segment(d, config, method="online", with_merge=True, library=library,
                      model=model) for d in demos]
    ok = [c.abstractions == expected for c in chains]
    merged = {}
    for label, prior in (("paper", PAPER_MERGE_PRIOR), ("ours", MERGE_PRIOR)):
        cfg = red_room_config(seed=0, merge=prior)
        forest = SkillForest()
        merge_library, merge_model = cfg.build_merge_library(), cfg.build_merge_model()
        for chain, demo in zip(chains, demos, strict=True):
            forest = merge_chain(forest, chain, demo, merge_library, merge_model, cfg.merge)
        merged[label] = _one_chain(forest, [d.name for d in demos])
        merged[f"{label}_skills"] = len(forest.nodes)
        merged[f"{label}_trees"] = len(forest.trees)
    return {"seed": seed, "ok": ok, "segments": [len(c) for c in chains],
            "start_poses": [tuple(round(v, 1) for v in f[["x", "y", "theta"]].iloc[0])
                            for f in frames],
            **merged, "seconds": round(time.perf_counter() - t0, 1)}


def _job(args: tuple[int, int]) -> dict:
    return run_seed(*args)


def report(rows: list[dict], demos: int, note: str) -> str:
    """The Markdown report: one line per seed, then the totals."""
    rows = sorted(rows, key=lambda r: r["seed"])
    n_demo = sum(len(r["ok"]) for r in rows)
    n_ok = sum(sum(r["ok"]) for r in rows)
    lines = ["# Red Room: Table 2 across seeds", "",
             f"{len(rows)} seeds x {demos} demonstrations of the optimal controller "
             "sequence (demonstration i of seed s: seed 100 s + i; start poses as the recorder "
             "draws them, docs/red_room.md), segmented with the paper's Section 7 "
             "settings (online MAP detector) and merged under the paper's flat merge prior "
             "(sigma2_v = 500^2, beta_v = 1e-6) and under ours (sigma2_v = 40^2, "
             "beta_v = 1000). \"one chain\": one tree of 10 skills, each shared by every "
             "demonstration.", "",
             "| seed | A-J | segments | one chain (paper prior) | one chain (ours) | s |",
             "|---|---|---|---|---|---|"]
    for r in rows:
        lines.append(
            f"| {r['seed']} | {sum(r['ok'])}/{len(r['ok'])} | "
            f"{', '.join(map(str, r['segments']))} | "
            f"{'yes' if r['paper'] else 'no'} ({r['paper_trees']} tree(s), "
            f"{r['paper_skills']} skills) | "
            f"{'yes' if r['ours'] else 'no'} ({r['ours_trees']} tree(s), "
            f"{r['ours_skills']} skills) | {r['seconds']} |")
    paper = sum(r["paper"] for r in rows)
    ours = sum(r["ours"] for r in rows)
    lines += ["", f"**Demonstrations segmenting into exactly A-J: {n_ok}/{n_demo} "
              f"({100 * n_ok / max(n_demo, 1):.0f}%).** Seeds merging all {demos} into one "
              f"chain: paper's prior {paper}/{len(rows)}, ours {ours}/{len(rows)}.",
              "", note]
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    """Run the benchmark and write its report."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=20, help="how many seeds (default 20)")
    ap.add_argument("--first", type=int, default=0, help="the first seed (default 0)")
    ap.add_argument("--demos", type=int, default=5)
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--rows", type=Path, default=None,
                    help="append each seed's row to this JSON-lines file")
    ap.add_argument("--from-rows", type=Path, nargs="+", default=None,
                    help="write the report from saved rows instead of running")
    ap.add_argument("--out", default=str(Path(__file__).with_name("red_room_table2.md")))
    args = ap.parse_args(argv)
    if args.from_rows:
        rows = [json.loads(line) for f in args.from_rows
                for line in f.read_text().splitlines() if line.strip()]
        text = report(rows, args.demos, "Put together from saved rows ("
                      + ", ".join(f.name for f in args.from_rows) + ").")
        print(text)
        Path(args.out).write_text(text)
        return 0
    t0 = time.perf_counter()
    tasks = [(s, args.demos) for s in range(args.first, args.first + args.seeds)]
    rows = []

    def keep(row: dict) -> None:
        rows.append(row)
        print(json.dumps(row), flush=True)
        if args.rows is not None:
            with args.rows.open("a") as fh:
                fh.write(json.dumps(row) + "\n")

    if args.jobs > 1:
        import multiprocessing as mp

        with mp.get_context("spawn").Pool(args.jobs) as pool:
            for row in pool.imap_unordered(_job, tasks, chunksize=1):
                keep(row)
    else:
        for t in tasks:
            keep(_job(t))
    text = report(rows, args.demos,
                  f"Wall time {time.perf_counter() - t0:.0f} s with {args.jobs} job(s).")
    print(text)
    Path(args.out).write_text(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
